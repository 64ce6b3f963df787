//! Cost follows the scene: on two quads under a sun, where nothing stands between a reflector
//! and a receiver, no preset evaluates more RSM terms than `rsm-full`, which is exact there,
//! and none traces a shadow ray for them.

mod common;

use glam::Vec3;
use lightbake::settings::{Method, Quality};
use lightbake::testing::{MeshData, SceneBuilder, SynthLight, with_quality};

/// A floor and a wall meeting at a right angle, lit by a slanted sun.
fn two_quads() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let floor = b.material("floor", Vec3::splat(0.5), false);
    let wall = b.material("wall", Vec3::splat(0.7), false);
    b.object(
        "floor",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 2.0), Vec3::new(2.0, 0.0, 0.0)),
        floor,
    );
    b.object(
        "wall",
        MeshData::quad(
            Vec3::new(0.0, 1.0, -2.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ),
        wall,
    );
    b.light(SynthLight::Directional {
        direction: Vec3::new(0.3, -1.0, -0.4).normalize(),
        illuminance: 1000.0,
        color: Vec3::ONE,
    });
    b
}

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
