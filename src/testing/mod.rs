//! What the tests share, behind the `testing` feature (the crate's own dev-dependency turns it
//! on for `cargo test`): synthetic scenes written as real glTF, closed-form answers, small bake
//! settings, error measures and the environment hooks of `hooks`. tests/common adds the helpers that run the binary.

pub mod closed_form;
pub mod hooks;
pub mod mesh;
pub mod scenes;
pub mod writer;

pub use closed_form::*;
pub use mesh::MeshData;
pub use scenes::*;
pub use writer::{SceneBuilder, SynthLight};

use crate::BakeSettings;
use crate::bake::{Baked, bake};
use crate::progress::Progress;
use crate::scene::Scene;
use crate::settings::Bounces;

/// A synthetic scene, loaded through the glTF loader as `name`.
pub fn load_builder(b: &SceneBuilder, name: &str) -> Scene {
    crate::scene::load_slice(std::path::Path::new(name), &b.to_glb(), None).expect("synthetic scene loads")
}

/// Small, quick settings: 128² pages, the `rsm` estimator with 32 samples over 64² RSMs (the
/// RSMs and gathers these tests inspect; `lightmap`, the default, draws none). Like every
/// preset here, one bounce, no denoiser and no seam stitching: the estimators' own values,
/// held to the closed forms and the one-bounce reference.
pub fn quick_settings() -> BakeSettings {
    BakeSettings {
        method: crate::settings::Method::Rsm,
        resolution: 128,
        samples: 32,
        rsm_size: 64,
        bounces: Bounces::Fixed(1),
        denoise: false,
        stitch: false,
        ..BakeSettings::default()
    }
}

/// The smallest settings that still bake every pass: 64² pages, `rsm` with 4 samples over
/// 16² RSMs.
pub fn tiny_settings() -> BakeSettings {
    BakeSettings {
        method: crate::settings::Method::Rsm,
        resolution: 64,
        samples: 4,
        rsm_size: 16,
        bounces: Bounces::Fixed(1),
        denoise: false,
        stitch: false,
        ..BakeSettings::default()
    }
}

/// `bake` on the CPU, which must succeed.
pub fn bake_scene(scene: Scene, settings: &BakeSettings) -> Baked {
    bake(scene, settings, Progress::hidden()).expect("bake succeeds")
}

/// A preset with the RSM estimator it gathered with before `lightmap` became every preset's
/// (`rsm`, `vpl` under high): the RSM estimators' policies under each preset.
pub fn with_rsm_quality(quality: crate::settings::Quality, target_error: f32) -> BakeSettings {
    use crate::settings::{Method, Quality};
    let method = if quality == Quality::High {
        Method::Vpl
    } else {
        Method::Rsm
    };
    BakeSettings {
        method,
        ..with_quality(quality, target_error)
    }
}

/// A preset's settings on 64-texel pages with `target_error` (what `--quality` implies).
pub fn with_quality(quality: crate::settings::Quality, target_error: f32) -> BakeSettings {
    let (method, samples, rsm_size) = quality.preset();
    BakeSettings {
        resolution: 64,
        quality,
        target_error,
        method,
        samples,
        rsm_size,
        bounces: Bounces::Fixed(1),
        denoise: false,
        stitch: false,
        ..BakeSettings::default()
    }
}

/// |a − b| / |b|.
pub fn rel_err(a: f32, b: f32) -> f32 {
    (a - b).abs() / b.abs().max(1e-30)
}

/// The texel samples of the instance drawn by the node named `node_name`.
pub fn samples_of(baked: &Baked, node_name: &str) -> Vec<usize> {
    let inst = baked
        .scene
        .instances
        .iter()
        .position(|i| i.node_name == node_name)
        .expect("node exists") as u32;
    let t = &baked.texels;
    (0..t.sample_count())
        .filter(|&s| t.instance[t.sample_texel[s] as usize] == inst)
        .collect()
}

/// Uniform numbers in [0, 1), one after another, from the baker's own hash
/// (`sampling::Stream`): test data that is the same on every run.
pub fn uniforms(seed: u64) -> impl FnMut() -> f32 {
    let stream = crate::sampling::Stream::new(seed, 0, 0, 0);
    let mut i = 0;
    move || {
        i += 1;
        stream.get(i - 1, 0)
    }
}
