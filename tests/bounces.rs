//! Bounces 2..N: the integrating sphere's closed form for every bounce count, energy bounds,
//! and the fast multi-bounce bake against the multi-bounce path-traced reference.

mod common;

use glam::Vec3;
use lightbake::BakeSettings;
use lightbake::bake::Baked;
use lightbake::settings::{Bounces, Method, Quality};

/// Mean and relative standard deviation of the baked indirect irradiance (red) over `samples`.
fn mean_and_spread(b: &Baked, samples: &[usize]) -> (f64, f64) {
    let n = samples.len() as f64;
    let mean = samples.iter().map(|&s| b.indirect[s].x as f64).sum::<f64>() / n;
    let var = samples
        .iter()
        .map(|&s| (b.indirect[s].x as f64 - mean).powi(2))
        .sum::<f64>()
        / n;
    (mean, var.sqrt() / mean)
}

fn sphere_settings(bounces: Bounces, target_error: f32) -> BakeSettings {
    BakeSettings {
        bounces,
        target_error,
        ..common::with_quality(Quality::Medium, target_error)
    }
}

/// Inside a closed sphere of albedo ρ every bounce is uniform: E₁ = ρΦ/A, E_k = ρ^(k−1)·E₁, and
/// all of them sum to E₁/(1 − ρ).
#[test]
fn the_integrating_sphere_meets_its_closed_form_at_every_bounce_count() {
    let rho = 0.5;
    let (scene, area) = common::integrating_sphere(rho as f32, 10.0);
    let e1 = common::integrating_sphere_e1(rho, 10.0, area);
    let all = |b: &Baked| (0..b.indirect.len()).collect::<Vec<_>>();
    for (bounces, target, exact) in [
        (Bounces::Fixed(1), 0.05, e1),
        (Bounces::Fixed(3), 0.05, e1 * (1.0 + rho + rho * rho)),
        // auto stops once ρ^k ≤ target/2: at 0.02, after 7 bounces, 0.8% short.
        (Bounces::AUTO, 0.02, e1 / (1.0 - rho)),
    ] {
        let b = common::bake_scene(scene.clone(), &sphere_settings(bounces, target));
        let (mean, spread) = mean_and_spread(&b, &all(&b));
        eprintln!("{bounces}: mean {mean:.4} exact {exact:.4} spread {spread:.4}");
        assert!((mean / exact - 1.0).abs() < 0.02, "{bounces}: {mean} against {exact}");
        // Every bounce is uniform, so the texels agree with one another.
        assert!(spread < 0.05, "{bounces}: texel-to-texel spread {spread}");
        if let Some(report) = &b.bounces {
            assert!(report.auto == bounces.fixed().is_none());
            assert!((report.mean_albedo - 0.5).abs() < 0.01, "ρ̄ {}", report.mean_albedo);
            if bounces.fixed().is_none() {
                assert_eq!(report.count, 7, "0.5^6 > 0.01 ≥ 0.5^7");
                assert!(report.tail_bound <= 0.01);
            }
        }
    }
}

/// Each bounce brings at most the largest albedo times the flux of the one before; albedo 0
/// gives no indirect light at all.
#[test]
fn bounces_lose_energy_and_black_rooms_get_none() {
    let scene = common::load_file("cornell_point/CornellPoint.glb");
    let rho_max = scene
        .materials
        .iter()
        .map(|m| m.base_color.max_element())
        .fold(0.0f32, f32::max);
    let settings = BakeSettings {
        bounces: Bounces::Fixed(6),
        ..common::quick_settings()
    };
    let b = common::bake_scene(scene, &settings);
    let report = b.bounces.clone().expect("bounces after the first");
    assert_eq!(report.count, 6);
    assert_eq!(report.flux_lm.len(), 6);
    for k in 1..report.flux_lm.len() {
        let (prev, next) = (report.flux_lm[k - 1], report.flux_lm[k]);
        assert!(next > 0.0, "bounce {} carries light", k + 1);
        // The first bounce's flux sits on the lit surfaces' own albedo.
        assert!(
            next <= rho_max * prev * 1.02,
            "bounce {}: {next} after {prev} (ρ_max {rho_max})",
            k + 1
        );
    }

    let mut black = common::load_builder(&common::point_lit_room(), "room.glb");
    for m in &mut black.materials {
        m.base_color = Vec3::ZERO;
    }
    let b = common::bake_scene(
        black,
        &BakeSettings {
            bounces: Bounces::AUTO,
            ..common::quick_settings()
        },
    );
    assert!(b.indirect.iter().all(|e| *e == Vec3::ZERO), "albedo 0 reflects nothing");
}

/// The built-in Cornell scenes: `--quality auto` with `--bounces auto` against a multi-bounce
/// path-traced reference, per object, within the 5% auto aims for, on the point-lit room, the
/// default scene and the default scene with its panel made one-sided. The pages are 96²: at
/// 48², a sixth of the room a texel, the lightmap, not the estimator, is too coarse. The default scene's panel hangs 0.9 under its ceiling and emits from both sides; the
/// light its top sends into the gap leaves through the slit around it, which the panel's
/// upward view integrates over its grazing pixels, or the room comes out several percent low.
/// The comparison leaves out the texels within a texel of the panel's outline, whose values are
/// the gap's (`bounce::hidden_texels`).
#[test]
fn multi_bounce_bakes_agree_with_the_multi_bounce_reference() {
    // The target error auto is given, and meets.
    let bound = 0.05;
    for (file, one_sided, paths) in [
        ("cornell_point/CornellPoint.glb", false, 1024),
        ("cornell_box_bevy/CornellBox.glb", false, 1024),
        ("cornell_box_bevy/CornellBox.glb", true, 1024),
    ] {
        let mut scene = common::load_file(file);
        if one_sided {
            // The panel lights the room alone, not the gap above it too.
            for m in scene.materials.iter_mut().filter(|m| m.emissive.max_element() > 0.0) {
                m.double_sided = false;
            }
            for e in &mut scene.emitters {
                e.two_sided = false;
            }
        }
        let fast = BakeSettings {
            resolution: 96,
            bounces: Bounces::AUTO,
            ..common::with_quality(Quality::Auto, bound)
        };
        let reference = BakeSettings {
            method: Method::Reference,
            samples: paths,
            seed: 7,
            ..fast.clone()
        };
        let a = common::bake_scene(scene.clone(), &fast);
        let r = common::bake_scene(scene, &reference);
        assert_eq!(a.texels.sample_count(), r.texels.sample_count());
        let texel = 1.0 / a.atlas.texels_per_metre;
        // The emissive panel's outline, grown by a texel.
        let mut gap = lightbake::scene::Bounds::EMPTY;
        for inst in a.scene.instances.iter().filter(|i| {
            i.triangle_material
                .iter()
                .any(|&m| a.scene.materials[m as usize].emissive.max_element() > 0.0)
        }) {
            for t in 0..inst.triangles.len() {
                for p in inst.triangle_positions(t) {
                    gap.grow(p);
                }
            }
        }
        let in_gap = |p: Vec3| (p - gap.min).min_element() > -texel && (gap.max - p).min_element() > -texel;
        for inst in &a.scene.instances {
            let samples: Vec<usize> = common::samples_of(&a, &inst.node_name)
                .into_iter()
                .filter(|&s| !in_gap(a.texels.position[s]))
                .collect();
            if inst.node_name == "Light" {
                continue;
            }
            assert!(samples.len() >= 16, "{}", inst.node_name);
            let mean = |b: &Baked| {
                samples
                    .iter()
                    .map(|&s| b.indirect[s].dot(Vec3::ONE) as f64)
                    .sum::<f64>()
            };
            let (ma, mr) = (mean(&a), mean(&r));
            eprintln!(
                "{file} (one-sided panel: {one_sided}) {}: fast {ma:.1} reference {mr:.1} ({:.4})",
                inst.node_name,
                ma / mr
            );
            assert!(
                (ma / mr - 1.0).abs() < bound as f64,
                "{file} {}: {ma} against the reference's {mr}",
                inst.node_name
            );
        }
    }
}

/// `--bounce-layers` writes each bounce as its own EXR layer, and they add up to `indirect`.
#[test]
fn bounce_layers_add_up_to_the_indirect_light() {
    let dir = tempfile::tempdir().unwrap();
    let settings = BakeSettings {
        bounces: Bounces::Fixed(3),
        bounce_layers: true,
        ..common::quick_settings()
    };
    let baked = common::bake_scene(common::load_file("cornell_point/CornellPoint.glb"), &settings);
    lightbake::output::write(&baked, &settings, dir.path()).unwrap();
    let page = lightbake::diff::read_channels(&dir.path().join("lightmaps/CornellPoint-0.exr")).unwrap();
    assert!(!page.data.contains_key("bounce4.R"));
    let covered: Vec<usize> = (0..page.data["A"].len()).filter(|&i| page.data["A"][i] > 0.0).collect();
    for c in ["R", "G", "B"] {
        let (mut worst, mut scale) = (0.0f32, 0.0f32);
        for &i in &covered {
            let layers: f32 = (1..=3).map(|k| page.data[&format!("bounce{k}.{c}")][i]).sum();
            let indirect = page.data[&format!("indirect.{c}")][i];
            worst = worst.max((layers - indirect).abs());
            scale = scale.max(indirect.abs());
        }
        // Half floats hold each layer to 1 part in 2048.
        assert!(
            worst <= 3e-3 * scale,
            "{c}: layers differ from indirect by {worst} (max {scale})"
        );
    }
}

/// `--bounces 1` is the one-bounce bake, bit for bit: a longer bake's first layer and direct
/// light are exactly its indirect and direct channels, whether the first bounce is gathered
/// (`rsm`) or traced from the lightmap (`lightmap`).
#[test]
fn one_bounce_is_the_first_layer_of_every_longer_bake() {
    for method in [Method::Rsm, Method::Lightmap] {
        one_bounce_is_the_first_layer(method);
    }
}

fn one_bounce_is_the_first_layer(method: Method) {
    let dir = tempfile::tempdir().unwrap();
    let scene = common::load_file("cornell_point/CornellPoint.glb");
    let page_of = |bounces: u32| {
        let settings = BakeSettings {
            bounces: Bounces::Fixed(bounces),
            bounce_layers: true,
            method,
            ..common::quick_settings()
        };
        let baked = common::bake_scene(scene.clone(), &settings);
        assert_eq!(baked.bounces.as_ref().map_or(1, |r| r.count), bounces);
        let out = dir.path().join(bounces.to_string());
        lightbake::output::write(&baked, &settings, &out).unwrap();
        lightbake::diff::read_channels(&out.join("lightmaps/CornellPoint-0.exr")).unwrap()
    };
    let (one, three) = (page_of(1), page_of(3));
    assert!(!one.data.contains_key("bounce1.R"), "one bounce has no layers to split");
    for c in ["R", "G", "B"] {
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(&one.data[&format!("direct.{c}")]),
            bits(&three.data[&format!("direct.{c}")])
        );
        assert_eq!(
            bits(&one.data[&format!("indirect.{c}")]),
            bits(&three.data[&format!("bounce1.{c}")])
        );
        assert!(
            three.data[&format!("indirect.{c}")]
                .iter()
                .zip(&one.data[&format!("indirect.{c}")])
                .any(|(a, b)| a > b),
            "{c}: bounces 2 and 3 add light"
        );
    }
}

/// Bounces do not depend on the scene's units: the same room in metres and kilometres.
#[test]
fn bounces_do_not_depend_on_the_scene_scale() {
    let mean = |s: f32| {
        let room = common::cornell_box(Vec3::new(0.0, 1.2, 0.3) * s, 10.0 * s * s).scaled(s);
        let settings = BakeSettings {
            bounces: Bounces::Fixed(3),
            ..common::quick_settings()
        };
        let b = common::bake_scene(common::load_builder(&room, "room.glb"), &settings);
        b.indirect.iter().map(|e| e.x as f64).sum::<f64>() / b.indirect.len() as f64
    };
    let (one, km) = (mean(1.0), mean(1000.0));
    assert!((km / one - 1.0).abs() < 0.01, "metres {one}, kilometres {km}");
}

/// `chart --bounces-ladder`: each bounce count against the multi-bounce reference, the error
/// falling and the cost rising with the count.
#[test]
fn the_chart_charts_bounce_counts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("chart");
    let scene = common::scene_path("cornell_point/CornellPoint.glb");
    let (code, _, err) = common::run(
        &[
            "chart",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--resolution",
            "32",
            "--reference-samples",
            "512",
            "--samples-ladder",
            "16",
            "--rsm-ladder",
            "16",
            "--bounces-ladder",
            "1,2,4",
            "-q",
        ],
        None,
        &[],
    );
    assert_eq!(code, 0, "{err}");
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("chart.json")).unwrap()).unwrap();
    assert!(json["multi_bounce_reference_seconds"].as_f64().is_some_and(|s| s > 0.0));
    let ladder: Vec<&serde_json::Value> = json["points"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["bounce_ladder"] == true)
        .collect();
    let bounces: Vec<u64> = ladder.iter().map(|p| p["bounces"].as_u64().unwrap()).collect();
    assert_eq!(bounces, [1, 2, 4]);
    let error: Vec<f64> = ladder
        .iter()
        .map(|p| p["rel_rmse_indirect"].as_f64().unwrap())
        .collect();
    let cost: Vec<f64> = ladder.iter().map(|p| p["seconds"].as_f64().unwrap()).collect();
    // One bounce misses ρ̄ ≈ 0.57 of the indirect light, two about a third, four a tenth.
    assert!(error[0] > error[1] && error[1] > error[2], "errors {error:?}");
    assert!(cost[0] < cost[2], "costs {cost:?}");
    let csv = std::fs::read_to_string(out.join("chart.csv")).unwrap();
    assert!(csv.lines().next().unwrap().ends_with(",bounces,denoised"));
}

/// Cost follows the scene: under a sun, a floor and a wall that meet at a right angle reflect
/// most of their light into the sky, so each bounce carries about a fifth of the one before,
/// far less than the albedo alone (0.5–0.7) says. `auto` measures that decay and stops after
/// its least, 4 bounces (`bounce::AUTO_MIN`), where ρ̄ would ask for 8, and what it leaves out
/// is within half the target error of a 12-bounce bake.
#[test]
fn auto_bounces_follow_the_light_an_open_scene_keeps() {
    let b = lightbake::testing::scenes::two_quads();
    let scene = common::load_builder(&b, "quads.glb");
    let target = 0.05;
    let settings = |bounces| BakeSettings {
        resolution: 48,
        bounces,
        ..common::with_quality(Quality::Medium, target)
    };
    let auto = common::bake_scene(scene.clone(), &settings(Bounces::AUTO));
    let long = common::bake_scene(scene, &settings(Bounces::Fixed(12)));
    let report = auto.bounces.as_ref().expect("auto bounces");
    let albedo_count = (1u32..)
        .find(|k| report.mean_albedo.powi(*k as i32) <= 0.5 * target)
        .unwrap();
    eprintln!(
        "ρ̄ {} (would stop after {albedo_count}), decay {}, {} bounces",
        report.mean_albedo, report.decay, report.count
    );
    assert!(
        report.decay < 0.5 * report.mean_albedo,
        "decay {} against ρ̄ {}",
        report.decay,
        report.mean_albedo
    );
    assert!(report.count < albedo_count, "{} bounces", report.count);
    assert!(report.tail_bound <= 0.5 * target);
    let total = |b: &Baked| b.indirect.iter().map(|e| e.dot(Vec3::ONE) as f64).sum::<f64>();
    let (a, l) = (total(&auto), total(&long));
    eprintln!("auto keeps {:.4} of the 12-bounce light", a / l);
    assert!(a < l, "the bounces left out add light");
    assert!(
        1.0 - a / l <= 0.5 * target as f64,
        "auto keeps {} of the 12-bounce light",
        a / l
    );
}

/// Rays follow each bounce's share of the light (`bounce::rays_for_share`): a bounce's noise
/// at a texel is cv·E_k/√N, so against the texel's whole light the preset's R_k rays, meant for
/// a bounce that is all of it, come down to R_k·s_k². Under a sun the floor and the wall get
/// most of their light directly and the bounces a fifth of it at most, so `high` traces 10 and
/// 8 rays (the floor, `bounce::MIN_RAYS`) where its schedule says 256 and 128. The bake keeps
/// the full schedule's light (indirect means within 1%), and per texel the two differ by no
/// more than the rule allows, √(Σ_k s_k²/N_k) of the light with cv ≤ 1 (relative RMSE of the
/// combined light).
#[test]
fn bounce_rays_follow_each_bounces_share_of_the_light() {
    let scene = common::load_builder(&lightbake::testing::scenes::two_quads(), "quads.glb");
    let settings = |bounce_rays| BakeSettings {
        resolution: 48,
        bounce_rays,
        bounces: Bounces::AUTO,
        denoise: false,
        ..common::with_quality(Quality::High, 0.05)
    };
    let fast = common::bake_scene(scene.clone(), &settings(None));
    let full = common::bake_scene(scene, &settings(Some(256)));
    let (report, full_report) = (fast.bounces.as_ref().unwrap(), full.bounces.as_ref().unwrap());
    eprintln!(
        "shares {:?}, rays {:?} against {:?}",
        report.share, report.rays, full_report.rays
    );
    let samples = fast.texels.sample_count();
    assert_eq!(report.rays.len(), report.share.len());
    for (k, (&rays, &share)) in report.rays.iter().zip(&report.share).enumerate() {
        let preset = full_report.rays[k];
        assert_eq!(
            rays,
            lightbake::bounce::rays_for_share(preset, share),
            "bounce {}",
            k + 2
        );
        // A bounce is at most q/(1 + q) of any texel's light.
        assert!(share > 0.0 && share <= 0.63 / 1.63, "bounce {}: share {share}", k + 2);
        assert!(rays < preset, "bounce {}: {rays} of {preset} rays", k + 2);
    }
    let combined = |b: &Baked, s: usize| (b.direct[s] + b.indirect[s]).dot(Vec3::ONE) as f64;
    let (mut num, mut den, mut mf, mut ml) = (0.0, 0.0, 0.0, 0.0);
    for s in 0..samples {
        let (a, b) = (combined(&fast, s), combined(&full, s));
        num += (a - b).powi(2);
        den += b * b;
        mf += fast.indirect[s].dot(Vec3::ONE) as f64;
        ml += full.indirect[s].dot(Vec3::ONE) as f64;
    }
    let rmse = (num / den).sqrt();
    eprintln!("relative RMSE {rmse:.4}, indirect means {:.4}", mf / ml);
    assert!(
        (mf / ml - 1.0).abs() < 0.01,
        "indirect mean {} of the full count's",
        mf / ml
    );
    let bound: f64 = report
        .share
        .iter()
        .zip(&report.rays)
        .map(|(&s, &n)| (s * s) as f64 / n as f64)
        .sum::<f64>()
        .sqrt();
    assert!(rmse < bound, "relative RMSE {rmse} against the rule's {bound}");
}

/// A texel's rays of several runs share its fans on the CPU (the denoiser's two halves), yet
/// each run's bounce is the one it gets traced alone, bit for bit: runs of 4, 4 and 3 rays,
/// so fans hold rays of two runs and the third run is a chunk of its own.
#[test]
fn runs_traced_together_are_each_run_traced_alone() {
    use lightbake::bounce::{Bouncer, TexelIrradiance, cpu::CpuBouncer};
    use lightbake::bvh::World;
    let (scene, atlas, texels, bvh) = common::sealed_texels("cornell_box_bevy/CornellBox.glb");
    let world = World {
        scene: &scene,
        bvh: &bvh,
    };
    let (field, back) = common::smooth_radiosity(&scene, &texels);
    let lit = TexelIrradiance {
        atlas: &atlas,
        texels: &texels,
        irradiance: &field,
        back: Some(&back),
    };
    let bouncer = CpuBouncer::new(world);
    let runs = [(4, 11), (4, 12), (3, 13)];
    let together = bouncer.bounce_runs(lit.into(), &runs, 2).unwrap();
    assert_eq!(together.len(), runs.len());
    for (&(rays, seed), run) in runs.iter().zip(&together) {
        let alone = bouncer.bounce(lit.into(), rays, 2, seed).unwrap();
        assert!(alone.irradiance.iter().any(|e| e.x > 0.0), "run {seed} lit nothing");
        assert_eq!(run.irradiance, alone.irradiance, "run {seed}'s irradiance");
        assert_eq!(run.back, alone.back, "run {seed}'s back faces");
    }
    // Different seeds give different estimates (the runs are not one run three times).
    assert_ne!(together[0].irradiance, together[1].irradiance);
}

/// `bench --bounce-repeat`: the bounce pass run three times in one bake gives the bake it gives
/// run once, bit for bit, and the pass keeps one timing.
#[test]
fn a_repeated_bounce_pass_gives_the_same_bake() {
    use lightbake::bake::{RunOptions, bake_with};
    let settings = BakeSettings {
        bounces: Bounces::Fixed(3),
        ..common::quick_settings()
    };
    let scene = || common::load_file("cornell_point/CornellPoint.glb");
    let once = bake_with(scene(), &settings, &RunOptions::default()).unwrap();
    let repeated = bake_with(
        scene(),
        &settings,
        &RunOptions {
            bounce_repeat: 3,
            ..RunOptions::default()
        },
    )
    .unwrap();
    assert!(once.indirect.iter().any(|e| e.x > 0.0));
    assert_eq!(once.indirect, repeated.indirect);
    let (a, b) = (once.bounces.clone().unwrap(), repeated.bounces.clone().unwrap());
    assert_eq!((a.count, a.flux_lm, a.rays), (b.count, b.flux_lm, b.rays));
    let passes = |b: &Baked| {
        b.timings
            .iter()
            .filter(|(s, _)| *s == lightbake::timing::Timed::Bounce)
            .count()
    };
    assert_eq!((passes(&once), passes(&repeated)), (1, 1));
}

/// Where the first bounce's light escapes and the second's stays, auto keeps bouncing: on Bevy's
/// chair scene the sunlit floor sends most of its light into the sky (Φ_2 ≈ 0.07·Φ_1), then
/// the cushions trade their red light (Φ_3 ≈ Φ_2). Stopping on Φ_2/Φ_1 left the red indirect
/// light 20% short of the path-traced reference; auto's red light is now within half the
/// target of a 12-bounce bake's.
#[test]
fn auto_bounces_keep_the_light_the_second_bounce_traps() {
    let scene = common::load_file("mixed_lighting_chair_bevy/MixedLightingExample.gltf");
    let target = 0.05;
    let settings = |bounces| BakeSettings {
        resolution: 128,
        bounces,
        target_error: target,
        denoise: false,
        stitch: false,
        ..BakeSettings::default()
    };
    let auto = common::bake_scene(scene.clone(), &settings(Bounces::AUTO));
    let long = common::bake_scene(scene, &settings(Bounces::Fixed(12)));
    let report = auto.bounces.as_ref().expect("auto bounces");
    let red = |b: &Baked| b.indirect.iter().map(|e| e.x as f64).sum::<f64>();
    let (a, l) = (red(&auto), red(&long));
    eprintln!(
        "{} bounces, flux {:?}: auto keeps {:.4} of the 12-bounce red light",
        report.count,
        report.flux_lm,
        a / l
    );
    assert!(report.count >= lightbake::bounce::AUTO_MIN);
    assert!((a / l - 1.0).abs() <= 0.5 * target as f64, "auto keeps {} of it", a / l);
}
