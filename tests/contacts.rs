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
/// pixels' terms by a few percent, which this leaves out.)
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

/// With the denoiser (the default): every neighbour's weight weighs the change Ward's model
/// predicts from the texel to it (the curve of the light, and its slope where the neighbour is
/// one-sided, `denoise::predicted_change`) against the noise, so the columns at the wall keep
/// their light: within 2% of the reference from one texel out (the slope term alone fails
/// columns 1 and 2). The column at the wall, half a texel out, is held to 6%: the unfiltered
/// bake is 3% low there already (above).
#[test]
fn the_denoiser_keeps_most_of_the_light_at_a_contact() {
    for (k, ratio) in column_ratios(&fast(true)).into_iter().enumerate() {
        let bound = if k == 0 { 0.06 } else { 0.02 };
        assert!(
            (ratio - 1.0).abs() < bound,
            "column {k} ({:.1} texels from the contact): {ratio} of the reference",
            k as f32 + 0.5
        );
    }
}
