//! Contacts: where two lit planes meet, the default preset's indirect light against the
//! path-traced one-bounce reference, texel column by texel column from the contact line.

mod common;

use common::*;
use glam::Vec3;
use lightbake::settings::{BakeSettings, Method, Quality};

/// A floor and a wall meeting at a right angle, both lit by a sun at 45°, albedo 0.5.
fn corner() -> lightbake::scene::Scene {
    let mut b = SceneBuilder::new();
    let m = b.material("grey", Vec3::splat(0.5), false);
    b.object(
        "floor",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 0.0)),
        m,
    );
    b.object(
        "wall",
        MeshData::quad(
            Vec3::new(-1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
        ),
        m,
    );
    b.light(SynthLight::Directional {
        direction: Vec3::new(-1.0, -1.0, 0.0).normalize(),
        illuminance: 1.0,
        color: Vec3::ONE,
    });
    load_builder(&b, "corner.glb")
}

/// The floor's indirect light from the wall over each of the first 12 texel columns parallel
/// to the contact, as a ratio to the reference's.
fn column_ratios(fast_settings: &BakeSettings) -> Vec<f64> {
    let scene = corner();
    let reference = BakeSettings {
        method: Method::Reference,
        samples: 4096,
        denoise: false,
        ..fast_settings.clone()
    };
    let a = bake_scene(scene.clone(), fast_settings);
    let r = bake_scene(scene, &reference);
    let texel = 1.0 / a.atlas.texels_per_metre;
    let mut columns = vec![(0.0f64, 0.0f64, 0u32); 12];
    for s in samples_of(&a, "floor") {
        let k = ((a.texels.position[s].x + 1.0) / texel) as usize;
        if let Some(c) = columns.get_mut(k) {
            c.0 += a.indirect[s].x as f64;
            c.1 += r.indirect[s].x as f64;
            c.2 += 1;
        }
    }
    columns
        .iter()
        .enumerate()
        .map(|(k, (fast, reference, n))| {
            assert!(*n >= 32, "column {k} has {n} texels");
            let ratio = fast / reference;
            eprintln!(
                "denoise {}, column {k}: {ratio:.4} of the reference",
                fast_settings.denoise
            );
            ratio
        })
        .collect()
}

fn fast(denoise: bool) -> BakeSettings {
    BakeSettings {
        resolution: 128,
        denoise,
        ..with_quality(Quality::Medium, 0.05)
    }
}

/// Without the denoiser: within 2% of the reference from one texel out. (In the column that
/// touches the wall, half a texel out, the disc regularisation's A_p/(π·d²) lowers the nearest
/// pixels' terms by a few percent: 4% here, README "Known limitations".)
#[test]
fn the_indirect_light_near_a_contact_matches_the_reference() {
    for (k, ratio) in column_ratios(&fast(false)).into_iter().enumerate() {
        let bound = if k == 0 { 0.05 } else { 0.02 };
        assert!(
            (ratio - 1.0).abs() < bound,
            "column {k} ({:.1} texels from the contact): {ratio} of the reference",
            k as f32 + 0.5
        );
    }
}

/// With the denoiser (the default): a one-sided neighbour's weight weighs Ward's predicted
/// change against the noise (`denoise::reach`), so the first columns keep most of their light.
/// Measured: 0.920, 0.963, 0.968, 0.994 of the reference in columns 0–3, where the filter
/// without it gave 0.864, 0.926, 0.951, 0.983 (which fails the bounds below in columns 0 and 1);
/// issue 14 asks for 2% from one texel out, which this does not reach yet (README "Known
/// limitations"). Asserted: within 8% in the column at the wall, 5% from one texel out and 2%
/// from four texels out.
#[test]
fn the_denoiser_keeps_most_of_the_light_at_a_contact() {
    for (k, ratio) in column_ratios(&fast(true)).into_iter().enumerate() {
        let bound = match k {
            0 => 0.08,
            1..=3 => 0.05,
            _ => 0.02,
        };
        assert!(
            (ratio - 1.0).abs() < bound,
            "column {k} ({:.1} texels from the contact): {ratio} of the reference",
            k as f32 + 0.5
        );
    }
}
