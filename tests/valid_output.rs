//! No output texel is negative or non-finite, under every estimator: an engine multiplies a
//! lightmap into colour, so either would show as a black or NaN spot.

mod common;

use lightbake::BakeSettings;
use lightbake::settings::{Bounces, Method};

#[test]
fn every_estimator_writes_only_non_negative_finite_light() {
    let scene = common::load_file("cornell_box_bevy/CornellBox.glb");
    let mut clamped = 0;
    for method in [Method::Lightmap, Method::Rsm, Method::Vpl, Method::Reference] {
        let settings = BakeSettings {
            method,
            resolution: 48,
            samples: 16,
            rsm_size: 32,
            bounces: Bounces::Fixed(2),
            ..BakeSettings::default()
        };
        let baked = common::bake_scene(scene.clone(), &settings);
        for page in &baked.pages {
            let layers = [&page.direct, &page.indirect].into_iter().chain(&page.bounce_layers);
            for layer in layers {
                assert!(
                    layer.iter().all(|v| v.is_finite() && v.min_element() >= 0.0),
                    "{method:?}: a negative or non-finite texel"
                );
            }
        }
        eprintln!("{method:?}: {} texels set to zero, {:?}", baked.clamped, baked.seams);
        clamped += baked.clamped;
    }
    // The reference's unbiased emitter estimate (E_u less the occluded samples) dips below zero
    // in a few texels here, so the final clamp is what this holds to.
    assert!(clamped > 0, "the case must reach the final clamp");
}
