//! The default estimator where something stands between a reflector and a receiver: a sphere
//! resting on a sunlit plane (its side sees the plane's far half only around itself) and a box
//! between a lit wall and a receiver. Held, object by object, to a converged path-traced
//! reference of the same bounces.

mod common;

use lightbake::BakeSettings;
use lightbake::bake::Baked;
use lightbake::settings::{Bounces, Method};
use lightbake::testing::{self as synth, SceneBuilder, samples_of};

/// The defaults (every bounce, the denoiser, seams), on 256-texel pages (at 128² a texel of
/// the sphere's plane is 6 cm, and the contact's bilinear reads cost the sphere 1%).
fn defaults() -> BakeSettings {
    BakeSettings {
        resolution: 256,
        ..BakeSettings::default()
    }
}

/// `bounces` bounces path-traced, 1024 paths a texel face: converged to well under 1% per
/// object.
fn reference(bounces: Bounces) -> BakeSettings {
    BakeSettings {
        method: Method::Reference,
        samples: 1024,
        bounces,
        denoise: false,
        stitch: false,
        ..defaults()
    }
}

fn bake(b: &SceneBuilder, settings: &BakeSettings) -> Baked {
    common::bake_scene(common::load_builder(b, "occluders.glb"), settings)
}

/// Mean indirect luminance of the samples of node `name`.
fn mean_indirect(b: &Baked, name: &str) -> f64 {
    let s = samples_of(b, name);
    s.iter()
        .map(|&i| lightbake::stats::luminance(b.indirect[i]) as f64)
        .sum::<f64>()
        / s.len() as f64
}

/// Each object's mean indirect light within 3% of the reference of as many bounces as the bake
/// computed (what `--bounces auto` leaves out is its own test's, tests/bounces.rs), and their
/// sum (the scene's bias, where noise averages out) within 1%.
fn assert_matches_reference(scene: &SceneBuilder, objects: &[&str], settings: &BakeSettings) {
    let baked = bake(scene, settings);
    let bounces = baked.bounces.as_ref().map_or(1, |r| r.count);
    let reference = bake(scene, &reference(Bounces::Fixed(bounces)));
    let (mut sum, mut sum_ref) = (0.0, 0.0);
    for name in objects {
        let (e, r) = (mean_indirect(&baked, name), mean_indirect(&reference, name));
        assert!(r > 0.0, "{name}: the reference has indirect light");
        eprintln!(
            "{name}: {:+.2}% of the reference ({bounces} bounces)",
            100.0 * (e / r - 1.0)
        );
        assert!(
            (e - r).abs() <= 0.03 * r,
            "{name}: indirect {e:.4} against the reference's {r:.4} ({:+.1}%)",
            100.0 * (e / r - 1.0)
        );
        sum += e * samples_of(&baked, name).len() as f64;
        sum_ref += r * samples_of(&reference, name).len() as f64;
    }
    eprintln!("all: {:+.2}%", 100.0 * (sum / sum_ref - 1.0));
    assert!(
        (sum - sum_ref).abs() <= 0.01 * sum_ref,
        "all objects: {:+.2}% against the reference",
        100.0 * (sum / sum_ref - 1.0)
    );
}

#[test]
fn the_default_lights_a_sphere_on_a_sunlit_plane_as_the_reference_does() {
    assert_matches_reference(&synth::sphere_on_plane(), &["plane", "sphere"], &defaults());
}

#[test]
fn the_default_lights_a_receiver_behind_a_box_as_the_reference_does() {
    assert_matches_reference(
        &synth::box_between_walls(),
        &["lit wall", "receiver", "box"],
        &defaults(),
    );
}

/// `rsm-rays`, whose first bounce's rays read the RSMs where they land, sees the occluders as
/// the default does.
#[test]
fn rsm_rays_light_both_scenes_as_the_reference_does() {
    let settings = BakeSettings {
        method: Method::RsmRays,
        ..defaults()
    };
    assert_matches_reference(&synth::sphere_on_plane(), &["plane", "sphere"], &settings);
    assert_matches_reference(&synth::box_between_walls(), &["lit wall", "receiver", "box"], &settings);
}

/// The box scene leaks under `rsm`, which assumes nothing stands in the way: the oracle above
/// can fail. (A sphere cannot hide its own reflectors from itself, being convex: what its scene
/// checks is the contact, and the plane's sparse light from the sphere through the denoiser.)
#[test]
fn rsm_adds_light_that_the_box_hides() {
    let scene = synth::box_between_walls();
    let rsm = BakeSettings {
        method: Method::Rsm,
        ..defaults()
    };
    let (e, r) = (
        mean_indirect(&bake(&scene, &rsm), "receiver"),
        mean_indirect(&bake(&scene, &reference(Bounces::AUTO)), "receiver"),
    );
    assert!(
        e > 1.5 * r,
        "receiver: rsm {e:.4} should leak over the reference's {r:.4}"
    );
}
