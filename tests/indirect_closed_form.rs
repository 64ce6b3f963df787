//! RSM indirect irradiance against the closed forms of src/physics.md: a point light over a plane,
//! a directional light over a square and over a coaxial disc. Receivers are points in space
//! (not geometry), so they do not shadow the reflector.

mod common;

use glam::Vec3;
use lightbake::bvh::SceneBvh;
use lightbake::bvh::World;
use lightbake::gather::GatherParams;
use lightbake::gather::cpu::CpuGatherer;
use lightbake::rsm::Rsm;
use lightbake::scene::Scene;
use lightbake::settings::Method;
use lightbake::testing::{MeshData, SceneBuilder, SynthLight};

fn gather(scene: &Scene, rsm: &Rsm, method: Method, samples: u32, radius: f32, x: Vec3, n: Vec3) -> f32 {
    let params = GatherParams {
        method,
        samples,
        radius: lightbake::settings::SampleRadius::Fraction(radius),
        seed: 1,
        bounces: lightbake::settings::Bounces::Fixed(1),
    };
    let bvh = SceneBvh::build(scene);
    CpuGatherer {
        world: World { scene, bvh: &bvh },
    }
    .at_points(std::slice::from_ref(rsm), &params, &[(x, n)])[0]
        .x
}

fn directional_scene(mesh: MeshData, albedo: f32) -> Scene {
    let mut b = SceneBuilder::new();
    let m = b.material("reflector", Vec3::splat(albedo), false);
    b.object("reflector", mesh, m);
    b.light(SynthLight::Directional {
        direction: Vec3::NEG_Y,
        illuminance: 1.0,
        color: Vec3::ONE,
    });
    common::load_builder(&b, "directional.glb")
}

/// With nothing between reflector and receiver, the visibility-aware methods must agree with
/// the closed form too: `vpl` over every pixel within 0.5% (as `rsm-full`), `vpl` with 20 000
/// flux-sampled VPLs within 2%, and the path-traced `reference` with 40 000 paths within 1%.
fn check_visibility_methods(scene: &Scene, rsm: &Rsm, x: Vec3, exact: f32, what: &str) {
    let all = gather(scene, rsm, Method::Vpl, u32::MAX, 0.0, x, Vec3::NEG_Y);
    assert!(
        common::rel_err(all, exact) < 0.005,
        "{what}: vpl over all pixels {all} vs {exact}"
    );
    let sampled = gather(scene, rsm, Method::Vpl, 20_000, 0.0, x, Vec3::NEG_Y);
    assert!(
        common::rel_err(sampled, exact) < 0.02,
        "{what}: vpl sampled {sampled} vs {exact}"
    );
    let reference = gather(scene, rsm, Method::Reference, 40_000, 0.0, x, Vec3::NEG_Y);
    assert!(
        common::rel_err(reference, exact) < 0.01,
        "{what}: reference {reference} vs {exact}"
    );
    eprintln!("{what}: vpl-all {all} vpl {sampled} reference {reference} exact {exact}");
}

#[test]
fn closed_form_reference_values_match_physics_md() {
    // The oracle itself against the values src/physics.md prints.
    assert!((common::point_over_plane(1.0, 1.0, 1.0, 1.5) - 0.270173).abs() < 1e-6);
    assert!((common::point_over_plane(1.0, 1.0, 1.0, 2.0) - 0.193867).abs() < 1e-6);
}

#[test]
fn point_light_over_plane_all_pixels_and_sampled() {
    let scene = common::point_plane_scene();
    let rsm = common::render_rsm(&scene, 256);
    for big_h in [1.5f32, 2.0] {
        let exact = common::point_over_plane(1.0, 1.0, 1.0, big_h as f64) as f32;
        let x = Vec3::new(0.0, big_h, 0.0);
        let full = gather(&scene, &rsm, Method::RsmFull, 1, 0.0, x, Vec3::NEG_Y);
        assert!(
            common::rel_err(full, exact) < 0.005,
            "H={big_h}: all-pixel sum {full} vs {exact}"
        );
        // r_max = 0.71 of the face width covers a whole face from its centre.
        let sampled = gather(&scene, &rsm, Method::Rsm, 40_000, 0.71, x, Vec3::NEG_Y);
        assert!(
            common::rel_err(sampled, exact) < 0.02,
            "H={big_h}: sampled {sampled} vs {exact}"
        );
        check_visibility_methods(&scene, &rsm, x, exact, &format!("point over plane, H={big_h}"));
    }
}

#[test]
fn directional_light_over_square() {
    let scene = directional_scene(
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 0.0)),
        0.5,
    );
    let rsm = common::render_rsm(&scene, 256);
    let exact = 0.277063;
    let x = Vec3::new(0.0, 1.0, 0.0);
    let full = gather(&scene, &rsm, Method::RsmFull, 1, 0.0, x, Vec3::NEG_Y);
    assert!(common::rel_err(full, exact) < 0.005, "all-pixel sum {full} vs {exact}");
    let sampled = gather(&scene, &rsm, Method::Rsm, 40_000, 0.75, x, Vec3::NEG_Y);
    assert!(common::rel_err(sampled, exact) < 0.02, "sampled {sampled} vs {exact}");
    check_visibility_methods(&scene, &rsm, x, exact, "directional over square");
}

#[test]
fn coaxial_disc_polar_estimator_gives_0_800() {
    // Uniform disc of radius 2 at height 1 below the receiver, ρ = E⊥ = 1: E₁ = R²/(R² + H²) = 0.8.
    let scene = directional_scene(MeshData::disc(2.0, 0.0, 512, true), 1.0);
    let rsm = common::render_rsm(&scene, 512);
    let x = Vec3::new(0.0, 1.0, 0.0);
    let full = gather(&scene, &rsm, Method::RsmFull, 1, 0.0, x, Vec3::NEG_Y);
    assert!((full - 0.8).abs() < 0.004, "all-pixel sum {full}");
    // The orthographic RSM spans the disc's diameter, so r_max = 0.5 of its width is the disc.
    let polar = gather(&scene, &rsm, Method::Rsm, 100_000, 0.5, x, Vec3::NEG_Y);
    assert!(
        (polar - 0.800).abs() < 0.0016,
        "polar estimator {polar}, expected 0.800"
    );
    check_visibility_methods(&scene, &rsm, x, 0.8, "coaxial disc");
}

#[test]
fn near_field_disc_bias_is_small_away_from_contact_and_bounded_at_contact() {
    let scene = common::point_plane_scene();
    let rsm = common::render_rsm(&scene, 256);
    let mut unclamped = rsm.clone();
    for f in &mut unclamped.faces {
        for p in &mut f.pixels {
            p.footprint = 0.0;
        }
    }
    let x = Vec3::new(0.0, 1.5, 0.0);
    let a = gather(&scene, &rsm, Method::RsmFull, 1, 0.0, x, Vec3::NEG_Y);
    let b = gather(&scene, &unclamped, Method::RsmFull, 1, 0.0, x, Vec3::NEG_Y);
    assert!(common::rel_err(a, b) < 1e-4, "disc bias at H = 1.5: {a} vs {b}");
    // Receivers 0.5 mm above the reflector (pixels are 8 mm wide there) and right on a pixel's
    // centre, where the point form blows up: the pixels' areas integrated exactly near the
    // receiver give the reflector's radiosity there, B = ρ·I·h/(r² + h²)^(3/2) ≈ 1.
    let pixel = rsm
        .faces
        .iter()
        .flat_map(|f| &f.pixels)
        .find(|p| p.flux.max_element() > 0.0 && p.position.length() < 0.01);
    let centre = pixel.expect("a lit pixel under the light").position;
    for contact in [Vec3::new(0.0, 0.0005, 0.0013), centre + Vec3::new(0.0, 1e-6, 0.0)] {
        let e = gather(&scene, &rsm, Method::RsmFull, 1, 0.0, contact, Vec3::NEG_Y);
        let r2 = contact.x * contact.x + contact.z * contact.z;
        let b = 1.0 / (r2 + 1.0).powf(1.5);
        assert!(
            common::rel_err(e, b) < 0.02,
            "contact at {contact}: {e} against B = {b}"
        );
    }
    let on_centre = centre + Vec3::new(0.0, 1e-6, 0.0);
    let point = gather(&scene, &unclamped, Method::RsmFull, 1, 0.0, on_centre, Vec3::NEG_Y);
    assert!(point > 1e3, "the point form blows up on a pixel's centre: {point}");
}
