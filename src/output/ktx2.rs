//! KTX2 lightmap pages, as Bevy and other engines upload them: each texel holds the combined
//! irradiance over π, E/π (the radiance of a white Lambertian surface under it; Bevy adds
//! `lightmap × diffuse colour` with no 1/π). One mip level, Zstandard supercompression, a DFD
//! with linear transfer built by the `ktx2` crate, which also reads the files back. Texels are
//! E5B9G9R9_UFLOAT_PACK32 (`rgb9e5`) or BC6H_UFLOAT_BLOCK (`bc6h`, from `block_compression`).

use std::path::Path;

use glam::Vec3;
use ktx2::{Format, SupercompressionScheme, TransferFunction};

use crate::error::{BakeError, Result};
use crate::post::Page;
use crate::settings::Ktx2Codec;

/// Zstandard level: lightmaps are written once and loaded often.
const ZSTD_LEVEL: i32 = 19;

/// The `KTXwriter` value.
const WRITER: &str = concat!("lightbake ", env!("CARGO_PKG_VERSION"));

/// A decoded page: E/π per texel, row 0 first.
pub struct Decoded {
    pub width: u32,
    pub height: u32,
    pub texels: Vec<Vec3>,
}

/// E/π of each texel of `page`: its combined irradiance over π, zero where nothing lies.
fn radiance(page: &Page) -> Vec<Vec3> {
    (0..page.direct.len())
        .map(|i| {
            if page.filled[i] {
                page.combined(i) / std::f32::consts::PI
            } else {
                Vec3::ZERO
            }
        })
        .collect()
}

pub fn write_page(path: &Path, page: &Page, codec: Ktx2Codec) -> Result<()> {
    let bytes = encode(page.width, page.height, &radiance(page), codec).map_err(|e| BakeError::output(path, e))?;
    std::fs::write(path, bytes).map_err(|e| BakeError::output(path, e))
}

/// The KTX2 file of a `width` × `height` image of `texels` (row 0 first).
pub fn encode(width: u32, height: u32, texels: &[Vec3], codec: Ktx2Codec) -> std::result::Result<Vec<u8>, String> {
    let (format, data) = match codec {
        Ktx2Codec::Rgb9e5 => (
            Format::E5B9G9R9_UFLOAT_PACK32,
            texels
                .iter()
                .flat_map(|&c| rgb9e5::pack(c).to_le_bytes())
                .collect::<Vec<u8>>(),
        ),
        Ktx2Codec::Bc6h => {
            if !width.is_multiple_of(4) || !height.is_multiple_of(4) {
                return Err(format!(
                    "BC6H needs a page a multiple of 4 texels on each side, not {width}×{height}"
                ));
            }
            (Format::BC6H_UFLOAT_BLOCK, bc6h(width, height, texels))
        }
    };
    let (dfd, type_size) =
        ktx2::dfd::Basic::from_format_with(format, false, Some(TransferFunction::Linear), None, None)
            .map_err(|e| format!("cannot describe {format:?}: {e:?}"))?;
    let block = ktx2::dfd::Block::Basic(dfd).to_vec();
    let mut dfd_section = ((4 + block.len()) as u32).to_le_bytes().to_vec();
    dfd_section.extend_from_slice(&block);

    // One key, `KTXwriter`: a u32 length, the key and value each NUL-terminated, padded to 4.
    let mut entry = b"KTXwriter\0".to_vec();
    entry.extend_from_slice(WRITER.as_bytes());
    entry.push(0);
    let mut kvd = (entry.len() as u32).to_le_bytes().to_vec();
    kvd.extend_from_slice(&entry);
    kvd.resize(kvd.len().next_multiple_of(4), 0);

    let compressed = zstd::bulk::compress(&data, ZSTD_LEVEL).map_err(|e| format!("cannot compress: {e}"))?;
    let dfd_offset = ktx2::Header::LENGTH + ktx2::LevelIndex::LENGTH;
    let kvd_offset = dfd_offset + dfd_section.len();
    // Supercompressed levels need no alignment.
    let level_offset = kvd_offset + kvd.len();
    let header = ktx2::Header {
        format: Some(format),
        type_size,
        pixel_width: width,
        pixel_height: height,
        pixel_depth: 0,
        layer_count: 0,
        face_count: 1,
        level_count: 1,
        supercompression_scheme: Some(SupercompressionScheme::Zstandard),
        index: ktx2::Index {
            dfd_byte_offset: dfd_offset as u32,
            dfd_byte_length: dfd_section.len() as u32,
            kvd_byte_offset: kvd_offset as u32,
            kvd_byte_length: kvd.len() as u32,
            sgd_byte_offset: 0,
            sgd_byte_length: 0,
        },
    };
    let level = ktx2::LevelIndex {
        byte_offset: level_offset as u64,
        byte_length: compressed.len() as u64,
        uncompressed_byte_length: data.len() as u64,
    };
    let mut out = header.as_bytes().to_vec();
    out.extend_from_slice(&level.as_bytes());
    out.extend_from_slice(&dfd_section);
    out.extend_from_slice(&kvd);
    out.extend_from_slice(&compressed);
    Ok(out)
}

/// BC6H blocks of `texels`, from half floats (BC6H's own precision) on `block_compression`'s
/// CPU encoder.
fn bc6h(width: u32, height: u32, texels: &[Vec3]) -> Vec<u8> {
    use block_compression::{BC6HSettings, CompressionVariant};
    let rgba: Vec<half::f16> = texels
        .iter()
        .flat_map(|c| [c.x, c.y, c.z, 1.0])
        .map(half::f16::from_f32)
        .collect();
    let variant = CompressionVariant::BC6H(BC6HSettings::basic());
    let mut blocks = vec![0u8; variant.blocks_byte_size(width, height)];
    block_compression::encode::compress_rgba16(variant, &rgba, &mut blocks, width, height, width * 4);
    blocks
}

/// The texels of BC6H blocks, `width` texels a row, one block at a time: the crate's whole-image
/// decoders overrun their output on BC6H.
fn unbc6h(width: u32, blocks: &[u8]) -> Vec<Vec3> {
    let (w, across) = (width as usize, width as usize / 4);
    // BC6H spends 16 bytes on 16 texels.
    let mut texels = vec![Vec3::ZERO; blocks.len()];
    let mut rgb = [half::f16::ZERO; 48];
    for (b, block) in blocks.chunks_exact(16).enumerate() {
        // Four rows of four RGB texels, 12 halves a row.
        block_compression::decode::decode_block_bc6h(block, &mut rgb, 12, false);
        let (bx, by) = (b % across, b / across);
        for (k, p) in rgb.chunks_exact(3).enumerate() {
            let (x, y) = (4 * bx + k % 4, 4 * by + k / 4);
            texels[y * w + x] = Vec3::new(p[0].to_f32(), p[1].to_f32(), p[2].to_f32());
        }
    }
    texels
}

/// A KTX2 page written by `encode`, validated by the `ktx2` crate and decoded.
pub fn decode(bytes: &[u8]) -> std::result::Result<Decoded, String> {
    let reader = ktx2::Reader::new(bytes).map_err(|e| format!("not a valid KTX2 file: {e:?}"))?;
    let header = reader.header();
    if header.supercompression_scheme != Some(SupercompressionScheme::Zstandard) {
        return Err(format!(
            "supercompression {:?}, not Zstandard",
            header.supercompression_scheme
        ));
    }
    let level = reader.levels().next().ok_or("no mip level")?;
    let (width, height) = (header.pixel_width, header.pixel_height.max(1));
    let data = zstd::bulk::decompress(level.data, level.uncompressed_byte_length as usize)
        .map_err(|e| format!("cannot decompress: {e}"))?;
    let n = (width * height) as usize;
    let texels = match header.format {
        Some(Format::E5B9G9R9_UFLOAT_PACK32) if data.len() == 4 * n => data
            .chunks_exact(4)
            .map(|b| rgb9e5::unpack(u32::from_le_bytes([b[0], b[1], b[2], b[3]])))
            .collect(),
        Some(Format::BC6H_UFLOAT_BLOCK) if width.is_multiple_of(4) && height.is_multiple_of(4) && data.len() == n => {
            unbc6h(width, &data)
        }
        f => {
            return Err(format!(
                "format {f:?} with {} bytes for {width}×{height} is not a lightbake page",
                data.len()
            ));
        }
    };
    Ok(Decoded { width, height, texels })
}

/// A KTX2 page read back as a `Page` (for preview, diff and check of bakes with no EXR): its
/// E/π times π as the direct channel, no indirect; filled and covered where non-zero.
pub fn read_page(path: &Path) -> Result<Page> {
    let bytes = std::fs::read(path).map_err(|e| BakeError::input(path, format!("cannot read: {e}")))?;
    let d = decode(&bytes).map_err(|e| BakeError::input(path, e))?;
    let mut page = Page::new(d.width, d.height);
    for (i, c) in d.texels.into_iter().enumerate() {
        page.direct[i] = c * std::f32::consts::PI;
        let lit = c.max_element() > 0.0;
        page.filled[i] = lit;
        page.coverage[i] = if lit { 1.0 } else { 0.0 };
    }
    Ok(page)
}

/// E5B9G9R9: three 9-bit mantissas over one 5-bit exponent (bias 15), as
/// EXT_texture_shared_exponent defines it; no sign, no implicit leading one.
pub mod rgb9e5 {
    use glam::Vec3;

    const MANTISSA_BITS: i32 = 9;
    const BIAS: i32 = 15;
    /// The largest value: 511/512 · 2¹⁶.
    pub const MAX: f32 = 511.0 / 512.0 * 65536.0;

    /// The nearest E5B9G9R9 of `c` (negative and NaN channels are 0, the rest clamped to MAX).
    pub fn pack(c: Vec3) -> u32 {
        let clamp = |x: f32| if x > 0.0 { x.min(MAX) } else { 0.0 };
        let (r, g, b) = (clamp(c.x), clamp(c.y), clamp(c.z));
        let max = r.max(g).max(b);
        if max == 0.0 {
            return 0;
        }
        // exp = max(−B − 1, ⌊log₂ max⌋) + 1 + B, then one more where rounding reaches 2⁹.
        let mut exp = (-BIAS - 1).max(max.log2().floor() as i32) + 1 + BIAS;
        let mut scale = 2f32.powi(exp - BIAS - MANTISSA_BITS);
        if (max / scale + 0.5).floor() as i32 == 1 << MANTISSA_BITS {
            exp += 1;
            scale *= 2.0;
        }
        // MAX keeps exp ≤ 31, the field's largest.
        let m = |x: f32| ((x / scale + 0.5).floor() as u32).min(511);
        m(r) | (m(g) << 9) | (m(b) << 18) | ((exp as u32) << 27)
    }

    /// How far `unpack(pack(c))` may lie from `c` in any channel (below MAX).
    pub fn tolerance(c: Vec3) -> f32 {
        (c.max_element() * 2f32.powi(-9)).max(2f32.powi(-25))
    }

    pub fn unpack(v: u32) -> Vec3 {
        let scale = 2f32.powi((v >> 27) as i32 - BIAS - MANTISSA_BITS);
        Vec3::new((v & 511) as f32, ((v >> 9) & 511) as f32, ((v >> 18) & 511) as f32) * scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every channel comes back within half a step of the shared exponent: 2⁻¹⁰ of the texel's
    /// largest channel rounded up to a power of two, so within 2⁻⁹ of that channel; under 2⁻¹⁵,
    /// where the exponent bottoms out, within half the smallest step, 2⁻²⁵.
    #[test]
    fn rgb9e5_round_trips_within_its_precision() {
        let mut state = 0x9e3779b97f4a7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        for _ in 0..20_000 {
            let e = (next() * 35.0 - 20.0).exp2();
            let c = Vec3::new(next(), next(), next()) * e;
            let back = rgb9e5::unpack(rgb9e5::pack(c));
            let err = (back - c).abs().max_element();
            assert!(err <= rgb9e5::tolerance(c), "{c} → {back}");
        }
        assert_eq!(rgb9e5::unpack(rgb9e5::pack(Vec3::splat(1.0))), Vec3::ONE);
        assert_eq!(rgb9e5::pack(Vec3::new(-1.0, f32::NAN, 0.0)), 0);
        assert_eq!(rgb9e5::unpack(rgb9e5::pack(Vec3::splat(1e9))), Vec3::splat(rgb9e5::MAX));
    }

    /// A page encoded and decoded: the `ktx2` crate validates the file, the header says
    /// E5B9G9R9 with Zstandard and linear transfer, and the texels come back.
    #[test]
    fn a_page_round_trips_through_the_container() {
        let texels: Vec<Vec3> = (0..12 * 8).map(|i| Vec3::new(i as f32, 0.5, 1e-3 * i as f32)).collect();
        let bytes = encode(12, 8, &texels, Ktx2Codec::Rgb9e5).unwrap();
        let reader = ktx2::Reader::new(&bytes[..]).unwrap();
        assert_eq!(reader.header().format, Some(Format::E5B9G9R9_UFLOAT_PACK32));
        assert_eq!(reader.header().level_count, 1);
        assert_eq!(reader.transfer_function(), Some(TransferFunction::Linear));
        assert_eq!(reader.writer().map(|w| w.trim_end_matches('\0')), Some(WRITER));
        let d = decode(&bytes).unwrap();
        assert_eq!((d.width, d.height), (12, 8));
        for (a, b) in texels.iter().zip(&d.texels) {
            assert!((*a - *b).abs().max_element() <= rgb9e5::tolerance(*a));
        }
        assert!(encode(10, 8, &texels[..80], Ktx2Codec::Bc6h).is_err());
    }
}
