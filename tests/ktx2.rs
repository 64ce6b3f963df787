//! KTX2 lightmap pages (`--format ktx2`): read back with the `ktx2` crate and decoded here from
//! the specification, they hold the EXR's combined irradiance over π.

mod common;

use std::f32::consts::PI;
use std::path::Path;

use glam::Vec3;
use lightbake::settings::{Formats, Ktx2Codec};

/// E5B9G9R9 as the Vulkan specification decodes it: each 9-bit mantissa times 2^(e − 15 − 9).
fn unpack_rgb9e5(v: u32) -> Vec3 {
    let scale = 2f32.powi((v >> 27) as i32 - 24);
    Vec3::new((v & 511) as f32, ((v >> 9) & 511) as f32, ((v >> 18) & 511) as f32) * scale
}

/// The combined light of an f32 EXR page, per texel, and its coverage.
fn exr_combined(path: &Path) -> (u32, u32, Vec<Vec3>, Vec<f32>) {
    let c = lightbake::output::exr::read_channels(path).unwrap();
    let (r, g, b) = (&c.data["R"], &c.data["G"], &c.data["B"]);
    let rgb = (0..r.len()).map(|i| Vec3::new(r[i], g[i], b[i])).collect();
    (c.width, c.height, rgb, c.data["A"].clone())
}

/// A bake of the default scene on 128² pages with EXR (f32) and KTX2 pages, written to `dir`.
fn bake(dir: &Path, resolution: u32, codec: Ktx2Codec) -> lightbake::bake::Baked {
    let settings = lightbake::BakeSettings {
        exr_float: true,
        formats: Formats { exr: true, ktx2: true },
        ktx2_codec: codec,
        ..common::quick(resolution)
    };
    let baked = common::bake_scene(common::load_file("cornell_box_bevy/CornellBox.glb"), &settings);
    lightbake::output::write(&baked, &settings, dir).unwrap();
    baked
}

/// Each RGB9E5 page passes the `ktx2` crate's validation with format 123, Zstandard, one level
/// and linear transfer; decoded, every texel is the EXR's combined light over π within
/// RGB9E5's precision: 2⁻⁹ of the texel's largest channel (2⁻²⁵ where the exponent bottoms
/// out). bake.json and the glTF name the KTX2 beside each EXR.
#[test]
fn ktx2_pages_hold_the_combined_light_over_pi() {
    let dir = tempfile::tempdir().unwrap();
    let baked = bake(dir.path(), 128, Ktx2Codec::Rgb9e5);
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("bake.json")).unwrap()).unwrap();
    let pages = manifest["pages"].as_array().unwrap();
    assert_eq!(pages.len(), baked.pages.len());
    let mut lit = 0;
    for page in pages {
        let (exr, ktx2) = (page["exr"].as_str().unwrap(), page["ktx2"].as_str().unwrap());
        assert_eq!(page["ktx2_codec"], "rgb9e5");
        assert_eq!(Path::new(exr).with_extension(""), Path::new(ktx2).with_extension(""));
        let bytes = std::fs::read(dir.path().join(ktx2)).unwrap();
        let reader = ktx2::Reader::new(&bytes[..]).expect("the ktx2 crate accepts the file");
        let header = reader.header();
        assert_eq!(header.format, Some(ktx2::Format::E5B9G9R9_UFLOAT_PACK32));
        assert_eq!(header.format.unwrap().value(), 123);
        assert_eq!(
            header.supercompression_scheme,
            Some(ktx2::SupercompressionScheme::Zstandard)
        );
        assert_eq!(header.level_count, 1);
        assert_eq!(reader.transfer_function(), Some(ktx2::TransferFunction::Linear));
        let level = reader.levels().next().unwrap();
        let data = zstd::bulk::decompress(level.data, level.uncompressed_byte_length as usize).unwrap();

        let (w, h, combined, coverage) = exr_combined(&dir.path().join(exr));
        assert_eq!((header.pixel_width, header.pixel_height), (w, h));
        assert_eq!(data.len(), 4 * combined.len());
        for (i, e) in combined.iter().enumerate() {
            let b = &data[4 * i..4 * i + 4];
            let k = unpack_rgb9e5(u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            let truth = *e / PI;
            let tol = (truth.max_element() * 2f32.powi(-9)).max(2f32.powi(-25));
            assert!(
                (k - truth).abs().max_element() <= tol,
                "{ktx2} texel {i}: {k} against E/π {truth}"
            );
            lit += (coverage[i] > 0.0 && truth.max_element() > 0.0) as usize;
        }
    }
    assert!(lit > 1000, "{lit} lit texels");

    let gltf: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("CornellBox.gltf")).unwrap()).unwrap();
    let named: Vec<&str> = gltf["images"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|i| i["extras"]["lightbake"]["ktx2"].as_str())
        .collect();
    assert_eq!(named.len(), pages.len());
    for rel in named {
        assert!(dir.path().join(rel).is_file(), "{rel}");
    }
}

/// BC6H pages: whole 4×4 blocks on each side (a 126-texel page grows to 128, its charts keeping
/// their texels), and within the error the README states, over covered texels against the EXR
/// over π: relative RMSE under 1%; per texel, relative to its largest channel, a median under
/// 2% and a 99th percentile under 15% (a dark texel in a 4×4 block with a bright one).
#[test]
fn bc6h_pages_are_whole_blocks_within_their_stated_error() {
    let dir = tempfile::tempdir().unwrap();
    let baked = bake(dir.path(), 126, Ktx2Codec::Bc6h);
    assert_eq!(baked.atlas.width % 4, 0);
    assert_eq!(baked.atlas.height % 4, 0);
    assert!(baked.atlas.width > 126, "{}", baked.atlas.width);
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("bake.json")).unwrap()).unwrap();
    let (mut num, mut den, mut errors) = (0.0f64, 0.0f64, Vec::new());
    for page in manifest["pages"].as_array().unwrap() {
        let ktx2 = dir.path().join(page["ktx2"].as_str().unwrap());
        let bytes = std::fs::read(&ktx2).unwrap();
        let reader = ktx2::Reader::new(&bytes[..]).expect("the ktx2 crate accepts the file");
        assert_eq!(reader.header().format, Some(ktx2::Format::BC6H_UFLOAT_BLOCK));
        let decoded = lightbake::output::ktx2::decode(&bytes).unwrap();
        let (w, h, combined, coverage) = exr_combined(&dir.path().join(page["exr"].as_str().unwrap()));
        assert_eq!((decoded.width, decoded.height), (w, h));
        for i in 0..combined.len() {
            if coverage[i] <= 0.0 {
                continue;
            }
            let (k, truth) = (decoded.texels[i], combined[i] / PI);
            num += (k - truth).length_squared() as f64;
            den += truth.length_squared() as f64;
            errors.push((k - truth).abs().max_element() / truth.max_element().max(1e-6));
        }
    }
    let rmse = (num / den).sqrt();
    errors.sort_by(f32::total_cmp);
    let n = errors.len();
    let q = |f: f64| errors[((n - 1) as f64 * f) as usize];
    eprintln!(
        "BC6H over {n} covered texels: relative RMSE {rmse:.4}; per texel median {:.4}, 99% {:.4}, 99.9% {:.4}, worst {:.4}",
        q(0.5),
        q(0.99),
        q(0.999),
        q(1.0)
    );
    assert!(n > 1000);
    assert!(rmse < 0.01, "relative RMSE {rmse}");
    assert!(q(0.5) < 0.02, "median texel error {}", q(0.5));
    assert!(q(0.99) < 0.15, "99th percentile texel error {}", q(0.99));
}

/// `--format ktx2` alone writes no EXR; `diff` and `preview` read the KTX2 pages. An unknown
/// `--format` exits 2 with one line naming the flag, and writes nothing.
#[test]
fn ktx2_only_bakes_diff_and_preview_and_bad_formats_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let mut flags = vec!["--format", "ktx2"];
    flags.extend(common::QUICK.iter().filter(|&&f| f != "-q"));
    common::bake_cli(None, &out, &flags);
    let files: Vec<String> = std::fs::read_dir(out.join("lightmaps"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(files.iter().any(|f| f.ends_with(".ktx2")), "{files:?}");
    assert!(!files.iter().any(|f| f.ends_with(".exr")), "{files:?}");

    let copy = dir.path().join("copy");
    common::copy_dir(&out, &copy);
    let (code, stdout, err) = common::run(&["diff", out.to_str().unwrap(), copy.to_str().unwrap()], None, &[]);
    assert_eq!(code, 0, "{stdout}{err}");
    let png = dir.path().join("view.png");
    let (code, _, err) = common::run(
        &[
            "preview",
            out.join("CornellBox.gltf").to_str().unwrap(),
            "-o",
            png.to_str().unwrap(),
            "-q",
        ],
        None,
        &[],
    );
    assert_eq!(code, 0, "{err}");
    // The preview of the KTX2 bake lights the image: some pixel is well above black.
    let img = image::open(&png).unwrap().to_rgb8();
    assert!(img.pixels().any(|p| p.0.iter().any(|&c| c > 64)));

    let bad = dir.path().join("bad");
    let (code, _, err) = common::run(&["bake", "--format", "tiff", "-o", bad.to_str().unwrap()], None, &[]);
    common::assert_one_line_error(code, &err, "--format");
    assert!(!bad.exists());
}
