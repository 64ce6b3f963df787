//! RSM checks from src/physics.md: Σ Δω over a cube is 4π, and Σ Φ/ρ is the flux that lands on
//! visible surfaces.

mod common;

use glam::Vec3;
use lightbake::scene::Scene;
use lightbake::testing::{MeshData, SceneBuilder, SynthLight};

fn closed_box(light: SynthLight) -> Scene {
    let mut b = SceneBuilder::new();
    let grey = b.material("grey", Vec3::splat(0.5), false);
    b.object(
        "room",
        MeshData::cuboid(Vec3::splat(-1.0), Vec3::new(1.5, 1.0, 1.0), true),
        grey,
    );
    b.light(light);
    common::load_builder(&b, "box.glb")
}

#[test]
fn cube_rsm_solid_angles_sum_to_four_pi_and_all_flux_lands_in_a_closed_box() {
    let i = 7.0;
    let scene = closed_box(SynthLight::Point {
        position: Vec3::new(0.2, 0.1, -0.3),
        intensity: i,
        color: Vec3::ONE,
        range: None,
    });
    let rsm = common::render_rsm(&scene, 64);
    assert_eq!(rsm.faces.len(), 6);
    let omega: f64 = rsm
        .faces
        .iter()
        .flat_map(|f| &f.pixels)
        .map(|p| p.solid_angle as f64)
        .sum();
    assert!((omega - 4.0 * std::f64::consts::PI).abs() < 1e-4, "Σ Δω = {omega}");
    // Every pixel sees a wall, and the walls reflect half of what lands.
    assert!(rsm.faces.iter().flat_map(|f| &f.pixels).all(|p| !p.is_empty()));
    let landed = rsm.landed_flux().x as f64;
    let emitted = 4.0 * std::f64::consts::PI * i as f64;
    assert!(
        (landed / emitted - 1.0).abs() < 1e-4,
        "Σ Φ/ρ = {landed}, 4πI = {emitted}"
    );
    assert!((rsm.reflected_flux().x as f64 / (0.5 * emitted) - 1.0).abs() < 1e-4);
}

#[test]
fn directional_rsm_lands_illuminance_times_area() {
    let mut b = SceneBuilder::new();
    let m = b.material("m", Vec3::splat(0.3), false);
    b.object(
        "square",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 0.0)),
        m,
    );
    b.light(SynthLight::Directional {
        direction: Vec3::NEG_Y,
        illuminance: 2.5,
        color: Vec3::ONE,
    });
    let scene = common::load_builder(&b, "square.glb");
    let rsm = common::render_rsm(&scene, 256);
    // The fitted view is 0.01% wider than the square; every pixel centre lands on it.
    let landed = rsm.landed_flux().x;
    assert!(common::rel_err(landed, 2.5 * 4.0) < 1e-3, "Σ Φ/ρ = {landed}");
}

#[test]
fn spot_rsm_lands_the_cone_integral() {
    let (inner, outer, i) = (0.2f32, 0.5f32, 3.0f32);
    let mut b = SceneBuilder::new();
    let m = b.material("m", Vec3::splat(0.8), false);
    b.object(
        "floor",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 4.0), Vec3::new(4.0, 0.0, 0.0)),
        m,
    );
    b.light(SynthLight::Spot {
        position: Vec3::new(0.0, 1.0, 0.0),
        direction: Vec3::NEG_Y,
        intensity: i,
        color: Vec3::ONE,
        inner,
        outer,
        range: None,
    });
    let scene = common::load_builder(&b, "spot.glb");
    let rsm = common::render_rsm(&scene, 256);
    // Independent quadrature of I·∫ t(θ)² dω over the cone (Simpson, 20000 intervals).
    let (co, ci) = (outer.cos() as f64, inner.cos() as f64);
    let f = |th: f64| {
        let t = ((th.cos() - co) / (ci - co)).clamp(0.0, 1.0);
        t * t * th.sin()
    };
    let n = 20_000;
    let h = outer as f64 / n as f64;
    let mut s = f(0.0) + f(outer as f64);
    for k in 1..n {
        s += if k % 2 == 1 { 4.0 } else { 2.0 } * f(k as f64 * h);
    }
    let expected = i as f64 * std::f64::consts::TAU * s * h / 3.0;
    let landed = rsm.landed_flux().x as f64;
    assert!(
        (landed / expected - 1.0).abs() < 2e-3,
        "Σ Φ/ρ = {landed}, cone flux {expected}"
    );
}

#[test]
fn back_faces_of_single_sided_surfaces_reflect_nothing() {
    let mut b = SceneBuilder::new();
    let m = b.material("m", Vec3::splat(0.8), false);
    // The plane faces down, away from the light above it.
    b.object(
        "ceiling",
        MeshData::quad(Vec3::ZERO, Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 1.0)),
        m,
    );
    b.light(SynthLight::Directional {
        direction: Vec3::NEG_Y,
        illuminance: 1.0,
        color: Vec3::ONE,
    });
    let scene = common::load_builder(&b, "back.glb");
    let rsm = common::render_rsm(&scene, 32);
    assert!(
        rsm.faces[0].pixels.iter().all(|p| !p.is_empty()),
        "the plane still occludes"
    );
    assert_eq!(rsm.reflected_flux(), Vec3::ZERO);
}
