//! Cost follows the scene: on two quads under a sun, where nothing stands between a reflector
//! and a receiver, no preset evaluates more RSM terms than `rsm-full`, which is exact there,
//! and none traces a shadow ray for them.

mod common;

use glam::Vec3;
use lightbake::settings::{Method, Quality};
use lightbake::testing::scenes::two_quads;
use lightbake::testing::{SynthLight, with_quality};

#[test]
fn no_preset_spends_more_than_rsm_full_where_it_is_exact() {
    for quality in [Quality::Draft, Quality::Medium, Quality::High] {
        let settings = lightbake::BakeSettings {
            resolution: 48,
            bounces: lightbake::settings::Bounces::Fixed(1),
            ..with_quality(quality, 0.05)
        };
        let b = common::bake_scene(common::load_builder(&two_quads(), "quads.glb"), &settings);
        // What `rsm-full` evaluates at most: every lit pixel for every receiving face.
        let lit: u64 = b.rsms.iter().map(|r| r.lit_pixels()).sum();
        let full = lit * b.texels.face_count();
        assert!(lit > 0);
        assert!(
            b.gather_samples <= full,
            "{quality:?}: {} terms, rsm-full at most {full}",
            b.gather_samples
        );
        // `high`'s `vpl` drops its shadow rays: the note names the estimator that ran instead.
        if settings.method == Method::Vpl {
            assert!(
                b.warnings
                    .iter()
                    .any(|w| w.contains("leak probe") && w.contains("gives what `vpl` would")),
                "{:?}",
                b.warnings
            );
        }
    }
}

/// A light below the noise floor costs next to nothing under every preset: beside the sun, a
/// point light whose largest direct irradiance is 10⁻⁵ of the sun's gets no RSM and no gather
/// (a warning line says so), while its direct light is still baked; the sun keeps its bounce.
#[test]
fn every_preset_skips_the_bounce_of_a_light_below_the_noise_floor() {
    use lightbake::source::SourceId;
    let mut b = two_quads();
    b.light(SynthLight::Point {
        position: Vec3::new(1.0, 0.5, 1.0),
        intensity: 0.002,
        color: Vec3::ONE,
        range: None,
    });
    let scene = common::load_builder(&b, "quads.glb");
    for quality in [Quality::Draft, Quality::Medium, Quality::High, Quality::Auto] {
        let settings = lightbake::BakeSettings {
            resolution: 48,
            bounces: lightbake::settings::Bounces::Fixed(1),
            ..with_quality(quality, 0.05)
        };
        let baked = common::bake_scene(scene.clone(), &settings);
        let owned = |s: SourceId| baked.rsms.iter().filter(|r| r.owner == s).count();
        assert_eq!(owned(SourceId::Punctual(1)), 0, "{quality:?}: the dim light has an RSM");
        assert!(owned(SourceId::Punctual(0)) > 0, "{quality:?}: the sun lost its RSM");
        if quality != Quality::Auto {
            assert!(
                baked.warnings.iter().any(|w| w.contains("below the noise floor")),
                "{quality:?}: {:?}",
                baked.warnings
            );
        }
        // Its direct light is baked all the same: the floor under it gets I/d² = 0.008 lx more
        // than the sun alone gives (1000 lx · cos of the sun's slant).
        let sun = 1000.0 * Vec3::new(0.3, -1.0, -0.4).normalize().y.abs();
        let peak = common::samples_of(&baked, "floor")
            .into_iter()
            .map(|s| baked.direct[s].x - sun)
            .fold(0.0f32, f32::max);
        assert!(
            (peak / 0.008 - 1.0).abs() < 0.1,
            "{quality:?}: the dim light adds {peak} lx"
        );
    }
}
