//! Closed forms that a bias of the RSM estimators would miss: the integrating sphere (a closed
//! convex room, where the paper's local disc loses about 45% of the bounce) and a sun over a
//! square reflector (where it misses the square's corners). `--quality auto` must meet its
//! `--target-error` on both, and the default preset must be within 5%.

mod common;

use lightbake::BakeSettings;
use lightbake::bake::Baked;
use lightbake::settings::{Quality, SampleRadius};

/// Relative RMSE of the baked indirect irradiance against a closed form, over `samples`.
fn rel_rmse(b: &Baked, samples: &[usize], exact: impl Fn(usize) -> f64) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for &s in samples {
        let e = exact(s);
        num += (b.indirect[s].x as f64 - e).powi(2);
        den += e * e;
    }
    (num / den).sqrt()
}

fn sphere_error(settings: &BakeSettings) -> (f64, Baked) {
    let (scene, area) = common::integrating_sphere(0.5, 10.0);
    let e1 = common::integrating_sphere_e1(0.5, 10.0, area);
    let b = common::bake_scene(scene, settings);
    let all: Vec<usize> = (0..b.indirect.len()).collect();
    (rel_rmse(&b, &all, |_| e1), b)
}

fn square_error(settings: &BakeSettings) -> (f64, Baked) {
    let side = 0.1;
    let b = common::bake_scene(common::sun_over_square(side), settings);
    let receiver = common::samples_of(&b, "receiver");
    assert!(receiver.len() >= 4, "{}", receiver.len());
    let err = rel_rmse(&b, &receiver, |s| {
        let p = b.texels.position[s];
        common::sun_over_square_e1(side as f64, p.x as f64, p.z as f64)
    });
    (err, b)
}

#[test]
fn the_closed_forms_behind_these_tests_match_physics_md() {
    // src/physics.md: ρ = 0.5, E⊥ = 1, a = H = 1 gives 0.277063 at the centre (no shadow).
    let f = common::rectangle_factor(-1.0, 1.0, -1.0, 1.0, 1.0);
    assert!((0.5 * f - 0.277063).abs() < 1e-6, "{}", 0.5 * f);
    // Off centre, the four signed corners still add up: a receiver over the square's corner
    // sees a quarter of a 4 m square.
    let corner = common::rectangle_factor(0.0, 2.0, 0.0, 2.0, 1.0);
    let whole = common::rectangle_factor(-2.0, 2.0, -2.0, 2.0, 1.0);
    assert!((4.0 * corner - whole).abs() < 1e-9);
}

#[test]
fn auto_meets_its_target_in_the_integrating_sphere_and_over_the_square() {
    for target in [0.05, 0.1] {
        let auto = common::with_quality(Quality::Auto, target);
        let (sphere, b) = sphere_error(&auto);
        eprintln!("sphere, target {target}: {sphere:.4} with {:?}", b.plans[0].candidates);
        assert!(sphere <= target as f64, "integrating sphere: {sphere} over {target}");
        let (square, b) = square_error(&auto);
        eprintln!("square, target {target}: {square:.4} with {:?}", b.plans[0].candidates);
        assert!(square <= target as f64, "square: {square} over {target}");
        // The plan names its prediction and every candidate it weighed.
        let plan = &b.plans[0];
        assert!(plan.predicted_cost_s > 0.0);
        assert_eq!(plan.candidates.len(), 3);
        assert!(b.scene_plan.as_ref().is_some_and(|p| p.reference.is_some()));
    }
}

#[test]
fn the_default_preset_is_within_five_percent_on_both() {
    let medium = common::with_quality(Quality::Medium, 0.05);
    assert_eq!(medium.sample_radius, SampleRadius::COVER);
    let (sphere, _) = sphere_error(&medium);
    let (square, _) = square_error(&medium);
    eprintln!("medium: sphere {sphere:.4}, square {square:.4}");
    assert!(sphere <= 0.05, "{sphere}");
    assert!(square <= 0.05, "{square}");
    // `rsm` with the paper's local disc (r_max = 0.5) misses both.
    let paper = BakeSettings {
        method: lightbake::settings::Method::Rsm,
        sample_radius: SampleRadius::Fraction(0.5),
        ..medium
    };
    let (sphere, _) = sphere_error(&paper);
    let (square, _) = square_error(&paper);
    eprintln!("r_max 0.5: sphere {sphere:.4}, square {square:.4}");
    assert!(sphere > 0.3, "{sphere}");
    assert!(square > 0.05, "{square}");
}
