//! Emissive surfaces as lights: direct irradiance against the closed-form view factor, flux
//! conservation of the virtual lights, RSM indirect against the reference, and the Cornell box
//! floor against brute-force quadrature over the emitter.

mod common;

use glam::{Vec2, Vec3};
use lightbake::BakeSettings;
use lightbake::bvh::SceneBvh;
use lightbake::rsm::plan::{Flux, virtual_lights};
use lightbake::settings::Method;
use lightbake::testing::{MeshData, SceneBuilder};
use serde_json::json;

/// A single-sided emissive square of side 2a at height h, facing down, over a floor.
fn panel_over_floor(a: f32, h: f32, radiance: f32, double_sided: bool) -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let floor = b.material("floor", Vec3::splat(0.5), false);
    let panel = b.material_json(json!({
        "name": "panel", "doubleSided": double_sided,
        "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0]},
        "emissiveFactor": [1.0, 1.0, 1.0],
        "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": radiance}},
    }));
    b.object(
        "floor",
        MeshData::grid(Vec3::ZERO, Vec3::new(0.0, 0.0, 2.0), Vec3::new(2.0, 0.0, 0.0), 8),
        floor,
    );
    // u × v = −Y: the panel faces the floor.
    b.object(
        "panel",
        MeshData::quad(Vec3::new(0.0, h, 0.0), Vec3::new(a, 0.0, 0.0), Vec3::new(0.0, 0.0, a)),
        panel,
    );
    b
}

/// src/physics.md: view factor from a point to an a×b rectangle over its corner at height H.
fn corner_factor(a: f64, b: f64, h: f64) -> f64 {
    let (x, y) = (a / h, b / h);
    (x / (1.0 + x * x).sqrt() * (y / (1.0 + x * x).sqrt()).atan()
        + y / (1.0 + y * y).sqrt() * (x / (1.0 + y * y).sqrt()).atan())
        / (2.0 * std::f64::consts::PI)
}

#[test]
fn direct_from_a_small_square_matches_the_view_factor_on_axis() {
    let (a, h, l) = (0.1f32, 1.0f32, 50.0f32);
    let scene = common::load_builder(&panel_over_floor(a, h, l, false), "panel.glb");
    assert_eq!(scene.emitters.len(), 1);
    assert!((scene.emitters[0].area - 4.0 * a * a).abs() < 1e-6);
    // E = π·L·4·F(a, a, h) for a receiver under the centre.
    let exact = std::f64::consts::PI * l as f64 * 4.0 * corner_factor(a as f64, a as f64, h as f64);
    let baked = common::bake_scene(
        scene,
        &BakeSettings {
            resolution: 128,
            samples: 8,
            rsm_size: 16,
            // The estimators' own values, unfiltered.
            denoise: false,
            ..BakeSettings::default()
        },
    );
    let (s, _) = common::samples_of(&baked, "floor")
        .into_iter()
        .map(|s| {
            (
                s,
                Vec2::new(baked.texels.position[s].x, baked.texels.position[s].z).length(),
            )
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    let got = baked.direct[s].x as f64;
    assert!(
        (got / exact - 1.0).abs() < 0.01,
        "on-axis direct {got} vs view factor {exact}"
    );
    // The panel's own lightmap holds what it receives (bounce from the floor), not its emission.
    let panel_direct: f32 = common::samples_of(&baked, "panel")
        .iter()
        .map(|&s| baked.direct[s].x)
        .sum();
    assert_eq!(panel_direct, 0.0);
}

#[test]
fn a_flat_panels_view_carries_the_flux_its_floor_receives() {
    for (double_sided, sides) in [(false, 1usize), (true, 2)] {
        let (a, h, l) = (0.6f32, 0.3f32, 7.0f32);
        let scene = common::load_builder(&panel_over_floor(a, h, l, double_sided), "flux.glb");
        let baked = common::bake_scene(scene, &common::tiny_settings());
        // A 1.2 m panel 0.3 m from the floor is large for its receivers, yet one view per side
        // holds it whole: its pixels are lit by Lambert's formula, not by a point.
        let vpls = virtual_lights(&baked.scene, &baked.texels);
        assert_eq!(vpls.len(), sides);
        assert!(vpls.iter().all(|v| v.flux == Flux::Area && v.share == 1.0));
        // Φ landing on the 4 m floor: ∫ π·L·F(x, z) dA, F the point-to-rectangle factor,
        // by the midpoint rule on 2 cm cells.
        let (cells, half) = (200, 2.0f64);
        let step = 2.0 * half / cells as f64;
        let mut exact = 0.0;
        for i in 0..cells {
            for j in 0..cells {
                let (x, z) = (-half + (i as f64 + 0.5) * step, -half + (j as f64 + 0.5) * step);
                let (a, h) = (a as f64, h as f64);
                exact += lightbake::testing::closed_form::rectangle_factor(-a - x, a - x, -a - z, a - z, h);
            }
        }
        exact *= std::f64::consts::PI * l as f64 * step * step;
        let front = baked.rsms[0].landed_flux().x as f64;
        assert!(
            (front / exact - 1.0).abs() < 0.01,
            "the view lands {front} lm on the floor, Lambert's formula {exact}"
        );
        // The back of a two-sided panel faces an open sky: nothing lands.
        if double_sided {
            assert_eq!(baked.rsms[1].landed_flux(), Vec3::ZERO);
        }
    }
}

/// A panel of radiance L folded along z into two 2a × 2a halves, each tilted 30° from the
/// horizontal (a roof facing down), at height h over the floor: not flat, so no single view.
fn folded_panel_over_floor(a: f32, h: f32, radiance: f32) -> SceneBuilder {
    let mut b = panel_over_floor(0.01, 10.0, 0.0, false);
    let panel = b.material_json(json!({
        "name": "folded", "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0]},
        "emissiveFactor": [1.0, 1.0, 1.0],
        "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": radiance}},
    }));
    let (c, s) = (30f32.to_radians().cos(), 30f32.to_radians().sin());
    // Each half spans 2a along its slope and 2a along z; u × v points down and outwards.
    let half = |side: f32| {
        let u = Vec3::new(side * a * c, -a * s, 0.0);
        let centre = Vec3::new(0.0, h, 0.0) + u;
        let v = Vec3::new(0.0, 0.0, -side * a);
        MeshData::quad(centre, u, v)
    };
    let (mut m, right) = (half(1.0), half(-1.0));
    let base = m.positions.len() as u32;
    m.positions.extend(right.positions);
    m.normals.as_mut().unwrap().extend(right.normals.unwrap());
    m.indices
        .as_mut()
        .unwrap()
        .extend(right.indices.unwrap().iter().map(|i| i + base));
    b.object("folded", m, panel);
    b
}

#[test]
fn a_curved_panels_virtual_lights_conserve_the_emitted_flux() {
    let (a, l) = (0.3f32, 7.0f32);
    let scene = common::load_builder(&folded_panel_over_floor(a, 0.3, l), "folded.glb");
    let folded = scene.emitters.iter().find(|e| e.name.contains("folded")).unwrap();
    assert!(!folded.is_flat(&scene));
    assert!((folded.area - 8.0 * a * a).abs() < 1e-5, "{}", folded.area);
    let baked = common::bake_scene(scene, &common::tiny_settings());
    let vpls: Vec<_> = virtual_lights(&baked.scene, &baked.texels)
        .into_iter()
        .filter(|v| v.light.name.contains("folded"))
        .collect();
    assert!(vpls.len() >= 4, "{} virtual lights", vpls.len());
    assert!(vpls.iter().all(|v| v.flux == Flux::Point));
    let shares: f32 = vpls.iter().map(|v| v.share).sum();
    assert!((shares - 1.0).abs() < 1e-4, "virtual lights share one light's budget");
    let flux: f64 = vpls
        .iter()
        .map(|v| std::f64::consts::PI * (v.light.intensity * v.light.color[0]) as f64)
        .sum();
    let exact = std::f64::consts::PI * l as f64 * (8.0 * a * a) as f64;
    assert!(
        (flux / exact - 1.0).abs() < 1e-3,
        "virtual lights carry {flux} lm, the panel emits {exact}"
    );
}

#[test]
fn rsm_indirect_from_a_panel_matches_the_reference_without_occluders() {
    // Floor and one wall under a panel: nothing stands between any two surfaces.
    let mut b = panel_over_floor(0.3, 1.2, 30.0, false);
    let m = b.material("wall", Vec3::new(0.7, 0.5, 0.3), false);
    b.object(
        "wall",
        MeshData::quad(
            Vec3::new(0.0, 1.0, -2.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ),
        m,
    );
    let scene = || common::load_builder(&b, "l.glb");
    let settings = |method, samples, rsm_size| BakeSettings {
        resolution: 48,
        samples,
        rsm_size,
        method,
        seed: 3,
        // The one-bounce reference is the oracle.
        bounces: lightbake::settings::Bounces::Fixed(1),
        // The estimators' own values, unfiltered.
        denoise: false,
        ..BakeSettings::default()
    };
    let reference = common::bake_scene(scene(), &settings(Method::Reference, 4096, 16));
    let second = common::bake_scene(
        scene(),
        &BakeSettings {
            seed: 4,
            ..settings(Method::Reference, 4096, 16)
        },
    );
    let full = common::bake_scene(scene(), &settings(Method::RsmFull, 1, 128));
    // Against the truth, estimated by two independent references whose own noise, Σ|r₁ − r₂|²/4,
    // is subtracted. The panel's own texels gather from the lightmap instead (tested below).
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (s, a) in full.indirect.iter().enumerate() {
        if lightbake::gather::emitter::on_emitter(&full.scene, &full.texels, s) {
            continue;
        }
        let (r1, r2) = (reference.indirect[s], second.indirect[s]);
        let mean = 0.5 * (r1 + r2);
        num += (*a - mean).length_squared() as f64 - (r1 - r2).length_squared() as f64 / 4.0;
        den += mean.length_squared() as f64;
    }
    let num = num.max(0.0);
    let e = (num / den).sqrt();
    assert!(den > 0.0);
    assert!(
        e < 0.03,
        "rsm-full from the panel's virtual lights vs reference: relative RMSE {e}"
    );
}

#[test]
fn cornell_box_floor_direct_matches_quadrature_over_the_emitter() {
    let scene = common::load_file("cornell_box_bevy/CornellBox.glb");
    assert_eq!(scene.emitters.len(), 1, "the light quad");
    assert!(scene.lights.is_empty());
    let baked = common::bake_scene(
        scene,
        &BakeSettings {
            resolution: 96,
            samples: 8,
            rsm_size: 16,
            // The estimators' own values, unfiltered.
            denoise: false,
            ..BakeSettings::default()
        },
    );
    let em = &baked.scene.emitters[0];
    let bvh = SceneBvh::build(&baked.scene);
    let eps = baked.scene.surface_epsilon();
    // Floor samples: the lowest y, facing up.
    let floor_y = baked.texels.position.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
    let floor: Vec<usize> = (0..baked.texels.sample_count())
        .filter(|&s| baked.texels.position[s].y < floor_y + 1.0 && baked.texels.normal[s].y > 0.99)
        .step_by(7)
        .collect();
    assert!(floor.len() > 50);
    // Independent estimator: midpoint quadrature on a 40×40 grid of every emitter triangle.
    let inst = &baked.scene.instances[em.instance as usize];
    let material = &baked.scene.materials[em.material as usize];
    let mut points = Vec::new();
    let g = 40;
    for &t in &em.triangles {
        let [a, b, c] = inst.triangle_positions(t as usize);
        let area = 0.5 * (b - a).cross(c - a).length();
        let n = (b - a).cross(c - a).normalize();
        for i in 0..g {
            for j in 0..g - i {
                // Upright sub-triangles of the g×g subdivision, at their centroids.
                let (u, v) = ((i as f32 + 1.0 / 3.0) / g as f32, (j as f32 + 1.0 / 3.0) / g as f32);
                points.push((a + u * (b - a) + v * (c - a), n, area / (g * g) as f32, u, v));
                if i + j + 1 < g {
                    let (u2, v2) = ((i as f32 + 2.0 / 3.0) / g as f32, (j as f32 + 2.0 / 3.0) / g as f32);
                    points.push((a + u2 * (b - a) + v2 * (c - a), n, area / (g * g) as f32, u2, v2));
                }
            }
        }
    }
    let radiance = material.emissive;
    let (mut sum_baked, mut sum_quad) = (0.0f64, 0.0f64);
    for &s in &floor {
        let (x, n) = (baked.texels.position[s], baked.texels.normal[s]);
        let mut e = Vec3::ZERO;
        for &(y, ny, da, _, _) in &points {
            let d = y - x;
            let r2 = d.length_squared();
            let w = d / r2.sqrt();
            let cos_x = n.dot(w);
            let cos_y = if em.two_sided { ny.dot(w).abs() } else { -ny.dot(w) };
            if cos_x > 0.0 && cos_y > 0.0 && !bvh.occluded(x, w, r2.sqrt() - 2.0 * eps) {
                e += radiance * (cos_x * cos_y * da / r2);
            }
        }
        sum_quad += e.x as f64;
        sum_baked += baked.direct[s].x as f64;
    }
    let ratio = sum_baked / sum_quad;
    assert!(
        (ratio - 1.0).abs() < 0.01,
        "floor direct: baked {sum_baked} vs quadrature {sum_quad} (ratio {ratio})"
    );
}

/// A panel a millimetre over a floor: every floor texel under it and around its edge gets the
/// closed form π·L·F (the rectangle view factor at its own height below the panel) within 1%,
/// whatever the seed. Area samples alone are heavy-tailed there (1/r² at r ≈ 1 mm); the
/// unoccluded part comes from Lambert's formula, so the samples only say what is visible.
#[test]
fn direct_light_a_millimetre_from_a_panel_matches_the_view_factor() {
    let (a, h, l) = (0.3f32, 0.001f32, 10.0f32);
    let scene = common::load_builder(&panel_over_floor(a, h, l, false), "contact.glb");
    let settings = BakeSettings {
        resolution: 128,
        samples: 8,
        rsm_size: 16,
        denoise: false,
        ..BakeSettings::default()
    };
    for seed in [0, 1, 2] {
        let baked = common::bake_scene(
            scene.clone(),
            &BakeSettings {
                seed,
                ..settings.clone()
            },
        );
        let mut checked = 0;
        for s in common::samples_of(&baked, "floor") {
            let p = baked.texels.position[s];
            if p.x.abs() > a + 0.05 || p.z.abs() > a + 0.05 {
                continue;
            }
            let (x, z, y) = (p.x as f64, p.z as f64, (h - p.y) as f64);
            let (a, l) = (a as f64, l as f64);
            let exact = std::f64::consts::PI * l * common::rectangle_factor(-a - x, a - x, -a - z, a - z, y);
            let got = baked.direct[s].x as f64;
            assert!(
                (got - exact).abs() <= 0.01 * exact + 1e-3,
                "seed {seed}, floor at ({x:.3}, {z:.3}): {got} vs {exact}"
            );
            checked += 1;
        }
        assert!(checked >= 100, "{checked} floor texels checked");
    }
}

/// An emitter's own texels receive the bounce from what they nearly touch: a 0.6 m panel of
/// radiance 10 only 5 cm over a floor of albedo 0.5. At a panel point the closed form is
/// E = ρ·∫ E_dir(p)·h²/(π·d⁴) dA over the floor, with E_dir(p) = π·L·F(p) the panel's direct
/// light at floor point p (src/physics.md's rectangle view factor), integrated here on a fine grid.
#[test]
fn an_emitters_own_texels_get_the_bounce_from_a_nearby_surface() {
    let (a, h, radiance) = (0.3f32, 0.05f32, 10.0f32);
    let scene = common::load_builder(&panel_over_floor(a, h, radiance, false), "panel_gap.glb");
    let settings = BakeSettings {
        resolution: 128,
        // The closed form is one bounce's.
        bounces: lightbake::settings::Bounces::Fixed(1),
        // The estimators' own values, unfiltered.
        denoise: false,
        ..BakeSettings::default()
    };
    let baked = common::bake_scene(scene, &settings);
    let exact_at = |x: f64, z: f64| {
        let (a, h, l) = (a as f64, h as f64, radiance as f64);
        let n = 800;
        let cell = 4.0 / n as f64;
        let mut e = 0.0;
        for j in 0..n {
            for i in 0..n {
                let (px, pz) = (-2.0 + (i as f64 + 0.5) * cell, -2.0 + (j as f64 + 0.5) * cell);
                let f = common::rectangle_factor(-a - px, a - px, -a - pz, a - pz, h);
                let d2 = (px - x).powi(2) + (pz - z).powi(2) + h * h;
                e += std::f64::consts::PI * l * f * h * h / (std::f64::consts::PI * d2 * d2) * cell * cell;
            }
        }
        0.5 * e
    };
    let panel = common::samples_of(&baked, "panel");
    let centre: Vec<usize> = panel
        .iter()
        .copied()
        .filter(|&s| Vec2::new(baked.texels.position[s].x, baked.texels.position[s].z).length() < 0.1)
        .collect();
    assert!(centre.len() >= 9, "{} panel texels near the centre", centre.len());
    let (mut got, mut want) = (0.0, 0.0);
    for &s in &centre {
        let p = baked.texels.position[s];
        got += baked.indirect[s].x as f64;
        want += exact_at(p.x as f64, p.z as f64);
    }
    eprintln!(
        "panel centre: baked {:.3} lx, closed form {:.3} lx",
        got / centre.len() as f64,
        want / centre.len() as f64
    );
    assert!((got / want - 1.0).abs() < 0.03, "baked {got}, closed form {want}");
}

/// The default scene's panel hangs a millimetre under the ceiling. Its own texels (both faces)
/// agree with a converged reference within the 5% a preset promises, at the medium preset and
/// under auto; the references are converged there too (two seeds within 1%), since the
/// ceiling's direct light next to the panel comes from Lambert's formula instead of
/// heavy-tailed 1/r² samples.
#[test]
fn the_default_panels_own_texels_match_a_converged_reference() {
    use lightbake::settings::{Method, Quality};
    let scene = common::load_file("cornell_box_bevy/CornellBox.glb");
    let target = 0.05;
    let reference = |seed| {
        common::bake_scene(
            scene.clone(),
            &BakeSettings {
                method: Method::Reference,
                samples: 4096,
                seed,
                ..common::with_quality(Quality::Medium, target)
            },
        )
    };
    let (r1, r2) = (reference(101), reference(102));
    let panel = common::samples_of(&r1, "Light");
    assert!(panel.len() >= 9, "{} panel samples", panel.len());
    let rms = |a: &[Vec3], b: &[Vec3]| {
        let (num, den) = panel.iter().fold((0.0f64, 0.0f64), |(n, d), &s| {
            (
                n + (a[s] - b[s]).length_squared() as f64,
                d + b[s].length_squared() as f64,
            )
        });
        (num / den).sqrt()
    };
    let noise = rms(&r1.indirect, &r2.indirect);
    assert!(noise < 0.01, "two references differ by {noise} on the panel");
    let truth: Vec<Vec3> = r1
        .indirect
        .iter()
        .zip(&r2.indirect)
        .map(|(a, b)| (*a + *b) * 0.5)
        .collect();
    for quality in [Quality::Medium, Quality::Auto] {
        let baked = common::bake_scene(scene.clone(), &common::with_quality(quality, target));
        let e = rms(&baked.indirect, &truth);
        eprintln!("{quality:?}: the panel's texels against the reference: relative RMSE {e:.4}");
        assert!(e <= target as f64, "{quality:?}: panel texels off by {e}");
    }
}

/// The default scene's panel hangs 0.9 mm under its ceiling and emits from both sides. Its top
/// view sees the ceiling in the gap at F ≈ 1, and just outside the rim through the slit; a
/// pixel there, seen at grazing, stands for the hundreds of mm² of ceiling its footprint
/// stretches over, so it is integrated (`rsm::area_flux`), and the share F of its light that
/// falls back on the panel is left out: otherwise the gap's light, which only the panel
/// receives, goes into every receiver's sum. Bounce 1 per box against the path-traced
/// reference, with RSM faces of 64² on 96² pages: `vpl` (visibility) within 3%, and `rsm` (no
/// visibility, 256² faces) within 12%, the leaks it has behind the boxes. Either correction
/// alone fails one of the two cases.
#[test]
fn the_light_between_a_panel_and_its_ceiling_stays_there() {
    use lightbake::settings::{Bounces, Quality};
    let scene = common::load_file("cornell_box_bevy/CornellBox.glb");
    let base = BakeSettings {
        resolution: 96,
        bounces: Bounces::Fixed(1),
        denoise: false,
        ..BakeSettings::default()
    };
    let reference = common::bake_scene(
        scene.clone(),
        &BakeSettings {
            method: Method::Reference,
            samples: 1024,
            seed: 7,
            quality: Quality::Auto,
            ..base.clone()
        },
    );
    let vpl = BakeSettings {
        method: Method::Vpl,
        samples: 4096,
        rsm_size: 64,
        ..base.clone()
    };
    for (settings, bound) in [(vpl, 0.03), (base, 0.12)] {
        let fast = common::bake_scene(scene.clone(), &settings);
        for name in ["large.box", "small.box"] {
            let samples = common::samples_of(&fast, name);
            let sum = |b: &lightbake::bake::Baked| {
                samples
                    .iter()
                    .map(|&s| b.indirect[s].dot(Vec3::ONE) as f64)
                    .sum::<f64>()
            };
            let ratio = sum(&fast) / sum(&reference);
            eprintln!("{:?} {name}: {ratio:.4} of the reference", settings.method);
            assert!(
                (ratio - 1.0).abs() < bound,
                "{:?} {name}: {ratio} of the reference",
                settings.method
            );
        }
    }
}

/// The samples follow the light: of the default scene's two panel views, the one looking down
/// into the room keeps the whole budget, and the one looking up into the 0.9 mm gap under the
/// ceiling gets N·Φ_v/Φ_max, Φ_v the light each sends to the receivers (`escaping_flux`).
#[test]
fn each_side_of_a_panel_gets_samples_by_the_light_it_sends_out() {
    let baked = common::bake_scene(
        common::load_file("cornell_box_bevy/CornellBox.glb"),
        &common::tiny_settings(),
    );
    let views: Vec<_> = baked
        .rsms
        .iter()
        .filter(|r| r.owner == lightbake::source::SourceId::Emitter(0))
        .collect();
    assert_eq!(views.len(), 2);
    let flux: Vec<f64> = views
        .iter()
        .map(|r| lightbake::rsm::area_flux::escaping_flux(&r.faces))
        .collect();
    let (down, up) = if flux[0] >= flux[1] { (0, 1) } else { (1, 0) };
    assert_eq!(views[down].share, 1.0);
    let ratio = flux[up] / flux[down];
    eprintln!("the upward view sends {ratio:.3e} of the downward view's light");
    assert!(ratio < 0.1, "the gap's view sends {ratio} of the room's");
    assert!(
        (views[up].share as f64 - ratio).abs() < 1e-6,
        "share {} against the light's ratio {ratio}",
        views[up].share
    );
}

/// The default scene's panel hangs 0.9 under the ceiling, and its upward view sees the ceiling
/// at grazing incidence near its horizon, where one pixel spans the gap and the slit-lit
/// ceiling outside the rim. What the view sends the receivers, Σ Φ_p·(1 − F_p), is the light
/// that leaves the gap: W = ∫ ρ·π·L·F·(1 − F) dA over the ceiling (F the form factor to the
/// panel), here a midpoint quadrature in bands around the panel's outline, 0.1 apart within 4
/// of it, 0.5 out to 20 and 2 out to 100. One sample a pixel would send almost none of it: a
/// grazing pixel's footprint must be integrated.
#[test]
fn a_panels_view_into_its_gap_sends_what_leaves_the_gap() {
    let scene = common::load_file("cornell_box_bevy/CornellBox.glb");
    let baked = common::bake_scene(
        scene.clone(),
        &BakeSettings {
            rsm_size: 32,
            ..common::tiny_settings()
        },
    );
    let em = &scene.emitters[0];
    let up = baked
        .rsms
        .iter()
        .filter(|r| r.owner == lightbake::source::SourceId::Emitter(0))
        .find(|r| r.faces.iter().all(|f| f.face.forward.y >= -1e-3))
        .expect("the panel's upward view");
    let sent = lightbake::rsm::area_flux::escaping_flux(&up.faces);

    let inst = &scene.instances[em.instance as usize];
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for &t in &em.triangles {
        for p in inst.triangle_positions(t as usize) {
            (lo, hi) = (lo.min(p), hi.max(p));
        }
    }
    let room = scene.bounds;
    let ceiling = room.max.y;
    let rho = scene
        .materials
        .iter()
        .find(|m| m.name.starts_with("cbox.Material"))
        .expect("the white material")
        .base_color;
    let radiance = lightbake::stats::luminance(scene.materials[em.material as usize].emissive);
    // Distance in the ceiling's plane from the panel's outline.
    let outline = |x: f32, z: f32| {
        let (dx, dz) = ((lo.x - x).max(x - hi.x), (lo.z - z).max(z - hi.z));
        if dx <= 0.0 && dz <= 0.0 {
            -dx.max(dz)
        } else {
            Vec2::new(dx.max(0.0), dz.max(0.0)).length()
        }
    };
    let mut w = 0.0f64;
    for (step, near, far) in [(0.1f32, 0.0f32, 4.0f32), (0.5, 4.0, 20.0), (2.0, 20.0, 100.0)] {
        let (nx, nz) = (
            ((hi.x - lo.x + 2.0 * far) / step).ceil() as i32,
            ((hi.z - lo.z + 2.0 * far) / step).ceil() as i32,
        );
        for a in 0..nx {
            for b in 0..nz {
                let (x, z) = (
                    lo.x - far + (a as f32 + 0.5) * step,
                    lo.z - far + (b as f32 + 0.5) * step,
                );
                let d = outline(x, z);
                if d < near || d >= far || x < room.min.x || x > room.max.x || z < room.min.z || z > room.max.z {
                    continue;
                }
                let y = Vec3::new(x, ceiling, z);
                let f = lightbake::direct::area::form_factor(&scene, em, y, Vec3::NEG_Y).unwrap() as f64;
                w += f * (1.0 - f) * (step * step) as f64;
            }
        }
    }
    let expected = lightbake::stats::luminance(rho) as f64 * std::f64::consts::PI * radiance as f64 * w;
    eprintln!("the upward view sends {sent:.0} lm, the gap lets out {expected:.0} lm");
    assert!(
        (sent / expected - 1.0).abs() < 0.05,
        "the upward view sends {sent} lm where {expected} lm leave the gap"
    );
}
