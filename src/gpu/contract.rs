//! The GPU contract: every struct the shaders read or write, laid out as WGSL lays it out, and
//! every code (light kind, method, projection, wrap mode) both sides use. The WGSL half of
//! each lives in shaders/common.wgsl or in the pass's own shader; `tests::layouts_match_naga`
//! parses the shaders with naga and checks every offset and size here against them, and the
//! codes and sampling purposes against common.wgsl's constants.

use crate::error::{BakeError, Result};
use crate::light::{Light, LightKind};
use crate::rsm::Projection;
use crate::scene::Wrap;
use crate::settings::Method;

/// The WGSL of each pass, as it is compiled: the shared code first.
pub const DIRECT_WGSL: &str = concat!(
    include_str!("../../shaders/common.wgsl"),
    include_str!("../../shaders/bvh.wgsl"),
    include_str!("../../shaders/direct.wgsl")
);
pub const RSM_WGSL: &str = concat!(
    include_str!("../../shaders/common.wgsl"),
    include_str!("../../shaders/rsm.wgsl")
);
pub const DENOISE_WGSL: &str = concat!(
    include_str!("../../shaders/common.wgsl"),
    include_str!("../../shaders/bvh.wgsl"),
    include_str!("../../shaders/denoise.wgsl")
);
pub const BOUNCE_WGSL: &str = concat!(
    include_str!("../../shaders/common.wgsl"),
    include_str!("../../shaders/bvh.wgsl"),
    include_str!("../../shaders/bounce.wgsl")
);
pub const GATHER_WGSL: &str = concat!(
    include_str!("../../shaders/common.wgsl"),
    include_str!("../../shaders/bvh.wgsl"),
    include_str!("../../shaders/gather.wgsl")
);

/// Invocations per workgroup of the one-dimensional compute passes (`@workgroup_size(64)` in
/// direct.wgsl, gather.wgsl, bounce.wgsl and denoise.wgsl): a texel sample each.
pub const WORKGROUP: u32 = 64;
/// Invocations per side of rsm.wgsl's `lights` workgroups (`@workgroup_size(8, 8)`): a pixel
/// each.
pub const RSM_WORKGROUP: u32 = 8;

/// `LightKind` codes (`Light.kind`).
pub const LIGHT_POINT: u32 = 0;
pub const LIGHT_SPOT: u32 = 1;
pub const LIGHT_DIRECTIONAL: u32 = 2;
pub const LIGHT_COSINE: u32 = 3;

/// `Method` codes (`GatherUniform.method`); `reference` has none, it runs on the CPU.
pub const METHOD_RSM: u32 = 0;
pub const METHOD_RSM_FULL: u32 = 1;
pub const METHOD_VPL: u32 = 2;

/// `Projection` codes (`projection` of both face structs).
pub const PROJECTION_PERSPECTIVE: u32 = 0;
pub const PROJECTION_ORTHOGRAPHIC: u32 = 1;

/// `Wrap` codes (`GpuTexture.wrap`, one byte per axis).
pub const WRAP_REPEAT: u32 = 0;
pub const WRAP_MIRRORED_REPEAT: u32 = 1;
pub const WRAP_CLAMP: u32 = 2;

pub fn method_code(method: Method) -> Result<u32> {
    match method {
        Method::Rsm => Ok(METHOD_RSM),
        Method::RsmFull => Ok(METHOD_RSM_FULL),
        Method::Vpl => Ok(METHOD_VPL),
        Method::Reference => Err(BakeError::Gpu("the reference estimator runs on the CPU only".into())),
        Method::Lightmap | Method::RsmRays => Err(BakeError::Gpu(format!(
            "`{method}` is traced by the bounce pass, not gathered"
        ))),
    }
}

/// The code and scale (tan of the half angle, or the half extent) of a projection.
pub fn projection_code(p: Projection) -> (u32, f32) {
    match p {
        Projection::Perspective { tan_half } => (PROJECTION_PERSPECTIVE, tan_half),
        Projection::Orthographic { half_extent } => (PROJECTION_ORTHOGRAPHIC, half_extent),
    }
}

pub fn wrap_code(w: Wrap) -> u32 {
    match w {
        Wrap::Repeat => WRAP_REPEAT,
        Wrap::MirroredRepeat => WRAP_MIRRORED_REPEAT,
        Wrap::ClampToEdge => WRAP_CLAMP,
    }
}

/// `[x, y, z, w]` from a vector and a fourth float.
pub fn vec4(v: glam::Vec3, w: f32) -> [f32; 4] {
    [v.x, v.y, v.z, w]
}

/// `Light` (common.wgsl): a punctual light, or an emissive surface's virtual light.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuLight {
    pub position: [f32; 3],
    pub kind: u32,
    pub direction: [f32; 3],
    pub intensity: f32,
    pub color: [f32; 3],
    /// 0 when the light has no range.
    pub range: f32,
    pub cos_outer: f32,
    pub cos_inner: f32,
    pub two_sided: u32,
    pub _pad: u32,
}

impl From<&Light> for GpuLight {
    fn from(l: &Light) -> Self {
        let (kind, cos_outer, cos_inner, two_sided) = match l.kind {
            LightKind::Point => (LIGHT_POINT, 0.0, 0.0, false),
            // The same f32 cosines src/light.rs computes.
            LightKind::Spot {
                inner_cone_angle,
                outer_cone_angle,
            } => (LIGHT_SPOT, outer_cone_angle.cos(), inner_cone_angle.cos(), false),
            LightKind::Directional => (LIGHT_DIRECTIONAL, 0.0, 0.0, false),
            LightKind::Cosine { two_sided } => (LIGHT_COSINE, 0.0, 0.0, two_sided),
        };
        GpuLight {
            position: l.position.to_array(),
            kind,
            direction: l.direction.to_array(),
            intensity: l.intensity,
            color: l.color,
            range: l.range.filter(|r| *r > 0.0).unwrap_or(0.0),
            cos_outer,
            cos_inner,
            two_sided: two_sided as u32,
            _pad: 0,
        }
    }
}

/// `Sample` (common.wgsl): a texel sample, lifted off its surface; `faces` as `Texels::faces`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuSample {
    pub position: [f32; 3],
    pub faces: u32,
    pub normal: [f32; 4],
    pub geometric_normal: [f32; 4],
}

/// `Params` of shaders/direct.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct DirectUniform {
    pub light: GpuLight,
    pub first: u32,
    pub count: u32,
    pub epsilon: f32,
    /// 1: add to the values already in the output; 0: overwrite them.
    pub accumulate: u32,
    /// Points of each sample's footprint bound (`GpuTexels::footprint_points`; 0: the sample).
    pub footprint_points: u32,
    pub _pad: [u32; 3],
}

/// `Params` of shaders/gather.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GatherUniform {
    pub method: u32,
    pub first: u32,
    pub count: u32,
    pub entry_count: u32,
    pub epsilon: f32,
    pub scene_epsilon: f32,
    pub seed: u32,
    /// r_max as a fraction of the width; 0 is `cover`.
    pub radius: f32,
    /// 1: add to the values already in the output; 0: overwrite them.
    pub accumulate: u32,
    pub _pad: [u32; 3],
}

/// `PixelLight` (gather.wgsl): an RSM pixel as a small diffuse emitter.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuPixelLight {
    pub position: [f32; 3],
    pub disc: f32,
    pub normal: [f32; 4],
    pub flux_over_pi: [f32; 4],
}

/// `Face` (gather.wgsl): one RSM face as the gather reads it.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuFace {
    pub origin: [f32; 3],
    pub projection: u32,
    pub forward: [f32; 3],
    pub scale: f32,
    pub right: [f32; 3],
    pub size: u32,
    pub up: [f32; 3],
    pub first_pixel: u32,
    pub lo: [f32; 3],
    pub first_lit: u32,
    pub hi: [f32; 3],
    pub lit_count: u32,
    /// The lit pixels' rectangle x0, y0, x1, y1, for `cover`.
    pub lit_rect: [u32; 4],
}

/// `Entry` (gather.wgsl): one face (or VPL set) and one range `begin..end` of its pattern, lit
/// pixels or VPLs.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuEntry {
    pub light: u32,
    pub face: u32,
    /// The face's index within its RSM: the rotation stream is keyed by it.
    pub face_index: u32,
    pub cube: u32,
    /// N of the estimator's normalisation (pattern length, VPL samples; 0: every VPL, unweighted).
    pub samples: u32,
    pub begin: u32,
    pub end: u32,
    pub first_vpl: u32,
    pub vpl_count: u32,
    pub _pad: [u32; 3],
}

/// `Face` (rsm.wgsl): the camera of one RSM face, the tile drawn and the light.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct RsmFaceUniform {
    pub origin: [f32; 3],
    pub projection: u32,
    pub forward: [f32; 3],
    pub scale: f32,
    pub right: [f32; 3],
    pub size: f32,
    pub up: [f32; 3],
    pub depth_range: f32,
    pub tile_origin: [f32; 2],
    pub tile_size: f32,
    pub pixel_area: f32,
    pub light: GpuLight,
}

/// `Material` (rsm.wgsl).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuMaterial {
    pub base_color: [f32; 3],
    /// Index into the texture table, or −1.
    pub texture: i32,
    /// KHR_texture_transform rows.
    pub row0: [f32; 4],
    pub row1: [f32; 4],
    pub tex_coord: u32,
    pub double_sided: u32,
    pub _pad: [u32; 2],
}

/// `TextureInfo` (rsm.wgsl): one texture's place in the texel buffer.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuTexture {
    pub offset: u32,
    pub width: u32,
    pub height: u32,
    /// wrap_s | wrap_t << 8.
    pub wrap: u32,
}

/// `Params` of shaders/bounce.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct BounceUniform {
    pub first: u32,
    pub count: u32,
    pub epsilon: f32,
    pub rays: u32,
    pub bounce: u32,
    pub seed: u32,
    /// The atlas page size.
    pub width: u32,
    pub height: u32,
    /// What a hit reads: `BOUNCE_LIGHTMAP` or `BOUNCE_RSM`.
    pub source: u32,
    /// `SurfelFace`s bound under `BOUNCE_RSM`.
    pub face_count: u32,
    /// Points of each sample's footprint the first bounce's rays leave from (0: the sample).
    pub footprint_points: u32,
    pub _pad: u32,
}

/// `Params.source` of bounce.wgsl: hits read the lightmap's radiosity.
pub const BOUNCE_LIGHTMAP: u32 = 0;
/// Hits read the RSMs' surfels (`rsm-rays`' first bounce).
pub const BOUNCE_RSM: u32 = 1;

/// `SurfelFace` (bounce.wgsl): one RSM face, its surfels (`bounce::rsm::Surfel`) from `first`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuSurfelFace {
    pub origin: [f32; 3],
    pub projection: u32,
    pub forward: [f32; 3],
    pub scale: f32,
    pub right: [f32; 3],
    pub size: u32,
    pub up: [f32; 3],
    pub first: u32,
}

impl From<&crate::bounce::rsm::SurfelFace> for GpuSurfelFace {
    fn from(f: &crate::bounce::rsm::SurfelFace) -> Self {
        let (projection, scale) = projection_code(f.face.projection);
        GpuSurfelFace {
            origin: f.face.origin.to_array(),
            projection,
            forward: f.face.forward.to_array(),
            scale,
            right: f.face.right.to_array(),
            size: f.face.size,
            up: f.face.up.to_array(),
            first: f.first,
        }
    }
}

/// `Params` of shaders/denoise.wgsl: one level of the filter.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct DenoiseUniform {
    pub step: i32,
    pub prefilter: u32,
    pub layers: u32,
    pub texel_count: u32,
    pub width: u32,
    pub height: u32,
    pub epsilon: f32,
    pub _pad: u32,
}

/// `DenoiseTexel` (denoise.wgsl): one texel as the filter reads it.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuDenoiseTexel {
    pub position: [f32; 3],
    pub size: f32,
    pub normal: [f32; 3],
    pub chart: u32,
    pub page: u32,
    pub pixel: u32,
    pub instance: u32,
    /// R_p (`reach`).
    pub reach: f32,
}

/// `BounceTriangle` (bounce.wgsl): one scene triangle's place in the lightmap.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuBounceTriangle {
    pub uv0: [f32; 2],
    pub uv1: [f32; 2],
    pub uv2: [f32; 2],
    pub page: u32,
    pub chart: u32,
    pub double_sided: u32,
    pub _pad: u32,
}

/// `BvhTri` (bvh.wgsl): a BVH leaf's triangle.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuTriangle {
    pub v0: [f32; 4],
    pub v1: [f32; 4],
    pub v2: [f32; 4],
}

/// Entries of the traversal stack in shaders/bvh.wgsl (`BVH_STACK`).
pub const BVH_STACK: usize = 128;

/// Loop iterations an invocation may report before its work counts as cut short: llvmpipe's
/// shared loop limit (LP_MAX_TGSI_LOOP_ITERATIONS, 65 535) less a margin (see shaders/bvh.wgsl).
pub const ITERATION_LIMIT: f32 = 60_000.0;

/// A Rust struct's layout, for the check against the shaders.
#[derive(Debug)]
pub struct StructLayout {
    pub rust: &'static str,
    /// The WGSL source and the struct's name there.
    pub wgsl: (&'static str, &'static str),
    pub size: usize,
    pub fields: Vec<(&'static str, usize)>,
}

macro_rules! layout {
    ($ty:ty, $src:expr, $name:literal, [$($field:ident),*]) => {
        StructLayout {
            rust: stringify!($ty),
            wgsl: ($src, $name),
            size: std::mem::size_of::<$ty>(),
            fields: vec![$((stringify!($field), std::mem::offset_of!($ty, $field))),*],
        }
    };
}

/// Every struct of the contract with the WGSL struct it must match.
pub fn layouts() -> Vec<StructLayout> {
    vec![
        layout!(
            GpuLight,
            DIRECT_WGSL,
            "Light",
            [
                position, kind, direction, intensity, color, range, cos_outer, cos_inner, two_sided
            ]
        ),
        layout!(
            GpuSample,
            GATHER_WGSL,
            "Sample",
            [position, faces, normal, geometric_normal]
        ),
        layout!(
            DirectUniform,
            DIRECT_WGSL,
            "Params",
            [light, first, count, epsilon, accumulate, footprint_points]
        ),
        layout!(
            GatherUniform,
            GATHER_WGSL,
            "Params",
            [
                method,
                first,
                count,
                entry_count,
                epsilon,
                scene_epsilon,
                seed,
                radius,
                accumulate
            ]
        ),
        layout!(
            GpuPixelLight,
            GATHER_WGSL,
            "PixelLight",
            [position, disc, normal, flux_over_pi]
        ),
        layout!(
            GpuFace,
            GATHER_WGSL,
            "Face",
            [
                origin,
                projection,
                forward,
                scale,
                right,
                size,
                up,
                first_pixel,
                lo,
                first_lit,
                hi,
                lit_count,
                lit_rect
            ]
        ),
        layout!(
            GpuEntry,
            GATHER_WGSL,
            "Entry",
            [light, face, face_index, cube, samples, begin, end, first_vpl, vpl_count]
        ),
        layout!(
            RsmFaceUniform,
            RSM_WGSL,
            "Face",
            [
                origin,
                projection,
                forward,
                scale,
                right,
                size,
                up,
                depth_range,
                tile_origin,
                tile_size,
                pixel_area,
                light
            ]
        ),
        layout!(
            GpuMaterial,
            RSM_WGSL,
            "Material",
            [base_color, texture, row0, row1, tex_coord, double_sided]
        ),
        layout!(GpuTexture, RSM_WGSL, "TextureInfo", [offset, width, height, wrap]),
        layout!(GpuTriangle, GATHER_WGSL, "BvhTri", [v0, v1, v2]),
        layout!(
            BounceUniform,
            BOUNCE_WGSL,
            "Params",
            [
                first,
                count,
                epsilon,
                rays,
                bounce,
                seed,
                width,
                height,
                source,
                face_count,
                footprint_points
            ]
        ),
        layout!(
            GpuSurfelFace,
            BOUNCE_WGSL,
            "SurfelFace",
            [origin, projection, forward, scale, right, size, up, first]
        ),
        layout!(
            crate::bounce::rsm::Surfel,
            BOUNCE_WGSL,
            "Surfel",
            [position, tolerance, normal, radiosity]
        ),
        layout!(
            GpuBounceTriangle,
            BOUNCE_WGSL,
            "BounceTriangle",
            [uv0, uv1, uv2, page, chart, double_sided]
        ),
        layout!(
            DenoiseUniform,
            DENOISE_WGSL,
            "Params",
            [step, prefilter, layers, texel_count, width, height, epsilon]
        ),
        layout!(
            GpuDenoiseTexel,
            DENOISE_WGSL,
            "DenoiseTexel",
            [position, size, normal, chart, page, pixel, instance, reach]
        ),
    ]
}

/// The codes common.wgsl must define, by their WGSL names.
pub fn codes() -> Vec<(&'static str, u32)> {
    use crate::sampling::purpose;
    vec![
        ("LIGHT_POINT", LIGHT_POINT),
        ("LIGHT_SPOT", LIGHT_SPOT),
        ("LIGHT_DIRECTIONAL", LIGHT_DIRECTIONAL),
        ("LIGHT_COSINE", LIGHT_COSINE),
        ("METHOD_RSM", METHOD_RSM),
        ("METHOD_RSM_FULL", METHOD_RSM_FULL),
        ("METHOD_VPL", METHOD_VPL),
        ("PROJECTION_PERSPECTIVE", PROJECTION_PERSPECTIVE),
        ("PROJECTION_ORTHOGRAPHIC", PROJECTION_ORTHOGRAPHIC),
        ("WRAP_REPEAT", WRAP_REPEAT),
        ("WRAP_MIRRORED_REPEAT", WRAP_MIRRORED_REPEAT),
        ("WRAP_CLAMP", WRAP_CLAMP),
        ("GATHER_ROTATION", purpose::GATHER_ROTATION),
        ("VPL_SELECT", purpose::VPL_SELECT),
        ("BOUNCE_ROTATION", purpose::BOUNCE_ROTATION),
        ("FACE_FRONT", crate::texels::FRONT as u32),
        ("FACE_BACK", crate::texels::BACK as u32),
        ("BVH_STACK", BVH_STACK as u32),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn module(src: &str) -> naga::Module {
        naga::front::wgsl::parse_str(src).unwrap_or_else(|e| panic!("{}", e.emit_to_string(src)))
    }

    #[test]
    fn layouts_match_naga() {
        for l in layouts() {
            let m = module(l.wgsl.0);
            let mut layouter = naga::proc::Layouter::default();
            layouter.update(m.to_ctx()).expect("layouts");
            let (handle, ty) = m
                .types
                .iter()
                .find(|(_, t)| t.name.as_deref() == Some(l.wgsl.1))
                .unwrap_or_else(|| panic!("no struct {} in the WGSL of {}", l.wgsl.1, l.rust));
            let naga::TypeInner::Struct { members, span } = &ty.inner else {
                panic!("{} is not a struct", l.wgsl.1);
            };
            assert_eq!(l.size, *span as usize, "{}: size vs WGSL {}", l.rust, l.wgsl.1);
            assert_eq!(l.size as u32, layouter[handle].size, "{}: array stride", l.rust);
            for member in members {
                let name = member.name.as_deref().unwrap_or("");
                if name.starts_with('_') {
                    continue;
                }
                let offset = l
                    .fields
                    .iter()
                    .find(|(f, _)| *f == name)
                    .unwrap_or_else(|| panic!("{}: no field for WGSL member {name}", l.rust))
                    .1;
                assert_eq!(offset, member.offset as usize, "{}.{name}: offset", l.rust);
            }
            for (f, _) in &l.fields {
                assert!(
                    members.iter().any(|m| m.name.as_deref() == Some(f)),
                    "{}.{f} has no WGSL member",
                    l.rust
                );
            }
        }
    }

    /// The literal WGSL constant `name` of `m` is set to.
    fn constant(m: &naga::Module, name: &str) -> naga::Literal {
        let (_, c) = m
            .constants
            .iter()
            .find(|(_, c)| c.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no WGSL constant {name}"));
        match m.global_expressions[c.init] {
            naga::Expression::Literal(l) => l,
            _ => panic!("{name} is not a literal"),
        }
    }

    #[test]
    fn codes_match_common_wgsl() {
        let m = module(GATHER_WGSL);
        for (name, value) in codes() {
            assert_eq!(constant(&m, name), naga::Literal::U32(value), "{name}");
        }
    }

    #[test]
    fn the_denoisers_constants_match_its_wgsl() {
        use crate::denoise::{CURVATURE, EPSILON_L, SIGMA_L, SIGMA_N};
        let m = module(DENOISE_WGSL);
        for (name, value) in [
            ("SIGMA_L", SIGMA_L),
            ("SIGMA_N", SIGMA_N),
            ("EPSILON_L", EPSILON_L),
            ("CURVATURE", CURVATURE),
        ] {
            assert_eq!(constant(&m, name), naga::Literal::F32(value), "{name}");
        }
    }

    /// The float constants the CPU and the shaders share, each defined once in Rust and written
    /// out in WGSL: the near field and its rounding (gather.wgsl) and the triangle test's
    /// barycentric slack (bvh.wgsl, in every pass that traces rays).
    #[test]
    fn the_shared_float_constants_match_their_wgsl() {
        use crate::gather::rsm::{NEAR, ROUNDING};
        let gather = module(GATHER_WGSL);
        assert_eq!(constant(&gather, "NEAR"), naga::Literal::F32(NEAR), "NEAR");
        assert_eq!(constant(&gather, "ROUNDING"), naga::Literal::F32(ROUNDING), "ROUNDING");
        for src in [DIRECT_WGSL, GATHER_WGSL, BOUNCE_WGSL, DENOISE_WGSL] {
            assert_eq!(
                constant(&module(src), "EDGE"),
                naga::Literal::F32(crate::bvh::EDGE),
                "EDGE"
            );
        }
    }

    /// Every compute entry point's workgroup is the size the dispatches count in.
    #[test]
    fn workgroup_sizes_match_the_dispatches() {
        let mut checked = 0;
        for (src, size) in [
            (DIRECT_WGSL, [WORKGROUP, 1, 1]),
            (GATHER_WGSL, [WORKGROUP, 1, 1]),
            (BOUNCE_WGSL, [WORKGROUP, 1, 1]),
            (DENOISE_WGSL, [WORKGROUP, 1, 1]),
            (RSM_WGSL, [RSM_WORKGROUP, RSM_WORKGROUP, 1]),
        ] {
            for ep in module(src)
                .entry_points
                .iter()
                .filter(|e| e.stage == naga::ShaderStage::Compute)
            {
                assert_eq!(ep.workgroup_size, size, "{}", ep.name);
                checked += 1;
            }
        }
        assert!(checked >= 5, "{checked} compute entry points");
    }

    #[test]
    fn shared_wgsl_is_defined_once_in_every_pass() {
        // The hash's values are checked on the GPU by the gather tests against the CPU's.
        for src in [DIRECT_WGSL, RSM_WGSL, GATHER_WGSL, BOUNCE_WGSL, DENOISE_WGSL] {
            assert_eq!(src.matches("fn pcg(").count(), 1);
            assert_eq!(src.matches("struct Light {").count(), 1);
        }
    }

    #[test]
    fn reference_has_no_gpu_code() {
        assert!(method_code(Method::Reference).is_err());
        assert_eq!(method_code(Method::Vpl).unwrap(), METHOD_VPL);
    }
}
