//! Many-light budgeting (`direct::budget`): an emitter costs a texel what it adds there. The
//! scene is DepthOfFieldExample's lighting, reduced: a 6 830 lx sun and four lava spheres of
//! radiance 20 on its floor (`testing::scenes::sun_with_faint_emitters`).

mod common;

use glam::Vec3;
use lightbake::bake::Baked;
use lightbake::testing::{load_builder, scenes};

fn bake(light_budget: bool) -> Baked {
    let scene = load_builder(&scenes::sun_with_faint_emitters(), "sun_with_faint_emitters.glb");
    let settings = lightbake::BakeSettings {
        light_budget,
        // A fixed density: the floor at 24 texels per metre, the spheres scaled to meet the
        // minimum chart size as at any fixed density (`unwrap::generate`).
        texel_density: Some(32.0),
        ..common::quick(320)
    };
    lightbake::bake::bake(scene, &settings, lightbake::progress::Progress::hidden()).unwrap()
}

/// Per direct source (the sun, then the four spheres), the terms the direct pass and the
/// emissive texels' paths evaluated.
fn terms(baked: &Baked) -> Vec<u64> {
    let cost = &baked.cost;
    cost.direct_terms
        .iter()
        .zip(&cost.vertex_terms)
        .map(|(d, v)| d + v)
        .collect()
}

/// With the budget, the four spheres together take under 5% of the terms the sun takes, counted
/// over the direct pass and the emissive texels' path vertices; without it, each takes as many
/// as the sun at least in the direct pass.
#[test]
fn faint_emitters_cost_under_five_percent_of_the_sun() {
    let budgeted = terms(&bake(true));
    let faint: u64 = budgeted[1..].iter().sum();
    assert!(
        (faint as f64) < 0.05 * budgeted[0] as f64,
        "the spheres took {faint} terms, the sun {}: {budgeted:?}",
        budgeted[0]
    );
    let every = bake(false);
    for e in 1..5 {
        assert!(
            every.cost.direct_terms[e] >= every.cost.direct_terms[0],
            "without the budget every sphere is evaluated at every face: {:?}",
            every.cost.direct_terms
        );
    }
}

/// Near each sphere (floor texels within four radii of its centre) its direct light is within
/// 5% of the all-terms bake's: the budget keeps the light where it is. Both bakes' combined
/// light agrees within 1% on the floor as a whole. (Far from a sphere its light is a few
/// roulette picks per sphere, unbiased, as `direct::budget`'s tests show, but too few for a
/// regional sum to hold 5%.)
#[test]
fn the_budget_keeps_each_emitters_light_beside_it() {
    let (budgeted, every) = (bake(true), bake(false));
    let texels = &budgeted.texels;
    let floor: Vec<usize> = (0..texels.sample_count())
        .filter(|&s| texels.geometric_normal[s].y > 0.99 && texels.position[s].y < 0.01)
        .collect();
    let centres = [(-1.5, -1.5), (1.5, -1.5), (-1.5, 1.5), (1.5, 1.5)].map(|(x, z)| Vec3::new(x, 0.08, z));
    let sum = |b: &Baked, i: usize, near: &dyn Fn(Vec3) -> bool| -> f64 {
        floor
            .iter()
            .filter(|&&s| near(texels.position[s]))
            .map(|&s| lightbake::stats::luminance(b.direct_per_light[i][s]) as f64)
            .sum()
    };
    for (e, c) in centres.iter().enumerate() {
        let near = |p: Vec3| p.distance(*c) < 4.0 * 0.08;
        let (a, b) = (sum(&budgeted, 1 + e, &near), sum(&every, 1 + e, &near));
        assert!(b > 0.0, "sphere {e} lights the floor beside it");
        assert!(
            (a / b - 1.0).abs() < 0.05,
            "sphere {e} beside it: {a:.4e} budgeted, {b:.4e} every term"
        );
    }
    let combined = |b: &Baked| -> f64 {
        floor
            .iter()
            .map(|&s| lightbake::stats::luminance(b.direct[s] + b.indirect[s]) as f64)
            .sum()
    };
    let (a, b) = (combined(&budgeted), combined(&every));
    assert!(
        (a / b - 1.0).abs() < 0.01,
        "combined light on the floor: {a:.4e} against {b:.4e}"
    );
}
