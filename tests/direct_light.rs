//! Direct irradiance against E = I·c·cos/d² (× spot cone t², × range window) on the
//! KHR_lights_punctual test scenes, end to end: bake through the CLI, then read the written glTF
//! and EXR back, find the world positions of each texel's 2×2 strata from TEXCOORD_1 and compare
//! with their mean (the default `--footprint on`).

mod common;

use std::path::Path;

use glam::{Vec2, Vec3};
use lightbake::output::exr::read_page;

fn check_scene(rel: &str) {
    let scene = common::scene_path(rel);
    let lights = common::analytic_lights(&scene);
    assert_eq!(lights.len(), 3);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    common::bake_cli(
        Some(&scene),
        &out,
        &["--resolution", "96", "--samples", "8", "--rsm-size", "32"],
    );
    let stem = Path::new(rel).file_stem().unwrap().to_str().unwrap();
    let (_, tris) = common::read_baked_triangles(&out.join(format!("{stem}.gltf")));
    let page = read_page(&out.join(format!("lightmaps/{stem}-0.exr"))).unwrap();
    let (w, h) = (page.width as usize, page.height as usize);
    let peak = (0..w * h).map(|i| page.direct[i].max_element()).fold(0.0f32, f32::max);
    assert!(peak > 10.0, "the plane is lit (peak {peak} lux)");
    let (mut checked, mut worst) = (0, 0.0f32);
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            // Interior texels: the texel and its 8 neighbours lie on geometry.
            let interior = (0..9).all(|k| page.coverage[(y + k / 3 - 1) * w + x + k % 3 - 1] > 0.0);
            if !interior {
                continue;
            }
            // The default bake holds the mean over the texel's 2×2 strata (`--footprint`).
            let at = |uv: Vec2| {
                tris.iter().find_map(|t| {
                    let b = barycentric(uv, t.uv1)?;
                    let p = b.x * t.positions[0] + b.y * t.positions[1] + b.z * t.positions[2];
                    let n = (t.positions[1] - t.positions[0])
                        .cross(t.positions[2] - t.positions[0])
                        .normalize();
                    Some(common::analytic_irradiance(&lights, p, n))
                })
            };
            let strata: Option<Vec<Vec3>> = [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)]
                .iter()
                .map(|&(a, b)| at(Vec2::new((x as f32 + a) / w as f32, (y as f32 + b) / h as f32)))
                .collect();
            let Some(strata) = strata else {
                continue;
            };
            let p = (x, y);
            let want = strata.iter().sum::<Vec3>() / 4.0;
            let got = page.direct[y * w + x];
            for k in 0..3 {
                // Relative where the channel is lit, absolute (against the peak) where it is not.
                let err = if want[k] > 0.01 * peak {
                    (got[k] - want[k]).abs() / want[k]
                } else {
                    (got[k] - want[k]).abs() / peak
                };
                worst = worst.max(err);
                assert!(
                    err < 0.005,
                    "{rel}: texel {p:?} channel {k}: {} vs analytic {}",
                    got[k],
                    want[k]
                );
            }
            checked += 1;
        }
    }
    assert!(checked > (w * h) / 4, "{rel}: only {checked} interior texels checked");
    eprintln!("{rel}: {checked} interior texels within {:.3}%", worst * 100.0);
}

fn barycentric(p: Vec2, t: [Vec2; 3]) -> Option<Vec3> {
    let area = (t[1] - t[0]).perp_dot(t[2] - t[0]);
    if area.abs() < 1e-12 {
        return None;
    }
    let w0 = (t[1] - p).perp_dot(t[2] - p) / area;
    let w1 = (t[2] - p).perp_dot(t[0] - p) / area;
    let b = Vec3::new(w0, w1, 1.0 - w0 - w1);
    (b.min_element() >= -1e-5).then_some(b)
}

#[test]
fn point_lights_match_inverse_square_law() {
    check_scene("lights_punctual_atteneder/LightsPoint.gltf");
}

#[test]
fn spot_lights_match_inverse_square_law_with_cone() {
    check_scene("lights_punctual_atteneder/LightsSpot.gltf");
}

/// A texel across a hard shadow edge holds its footprint's lit share, as path-traced bakers
/// average a texel: a floor under a sun straight down, half of it under a blocker whose edge
/// runs at 30° to the texel grid. The oracle is the mean over 16×16 samples of each texel
/// (`--supersample 16`, read at their centres). The 2×2 strata are within an eighth of E⊥
/// (RMS over the edge's texels) where the centre alone is off by a quarter or more, and both
/// keep the floor's mean.
#[test]
fn a_texel_on_a_shadow_edge_holds_its_footprints_lit_share() {
    use lightbake::bvh::{SceneBvh, World};
    use lightbake::direct::{DirectLighter, cpu::CpuDirect};
    use lightbake::testing::{MeshData, SceneBuilder, SynthLight, load_builder};
    use lightbake::texels::{rasterize, rasterize_with};

    let mut b = SceneBuilder::new();
    let grey = b.material("grey", Vec3::splat(0.5), false);
    b.object(
        "floor",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 0.0)),
        grey,
    );
    let (u, v) = (Vec3::new(0.866, 0.0, 0.5), Vec3::new(-0.5, 0.0, 0.866));
    b.object(
        "blocker",
        MeshData::quad(Vec3::new(0.0, 0.5, 0.0) + 1.5 * u, v * 3.0, u * 1.5),
        grey,
    );
    b.light(SynthLight::Directional {
        direction: Vec3::NEG_Y,
        illuminance: 1.0,
        color: Vec3::ONE,
    });
    let scene = load_builder(&b, "shadow_edge.glb");
    let settings = lightbake::BakeSettings {
        resolution: 96,
        ..Default::default()
    };
    let atlas = lightbake::unwrap::unwrap(&scene, &settings).unwrap();
    let bvh = SceneBvh::build(&scene);
    let direct = |texels: &lightbake::texels::Texels| {
        let lighter = CpuDirect {
            world: World {
                scene: &scene,
                bvh: &bvh,
            },
        };
        texels.resolve(&lighter.punctual(&scene.lights, texels, &|_| {}).unwrap()[0])
    };
    let footprint = rasterize_with(&scene, &atlas, 1, true);
    let floor = scene.instances.iter().position(|i| i.node_name == "floor").unwrap() as u32;
    let (oracle, strata, centre) = (
        direct(&rasterize(&scene, &atlas, 16)),
        direct(&footprint),
        direct(&rasterize(&scene, &atlas, 1)),
    );
    let on_floor: Vec<usize> = (0..footprint.texel_count())
        .filter(|&t| footprint.instance[t] == floor)
        .collect();
    let edge: Vec<usize> = on_floor
        .iter()
        .copied()
        .filter(|&t| (0.05..0.95).contains(&oracle[t].x))
        .collect();
    assert!(edge.len() >= 20, "{} texels on the edge", edge.len());
    let rms =
        |e: &[Vec3]| (edge.iter().map(|&t| (e[t].x - oracle[t].x).powi(2)).sum::<f32>() / edge.len() as f32).sqrt();
    let (strata_rms, centre_rms) = (rms(&strata), rms(&centre));
    eprintln!(
        "{} edge texels: RMS {strata_rms:.3} over the strata, {centre_rms:.3} at the centre",
        edge.len()
    );
    assert!(strata_rms <= 0.125, "the strata miss the lit share by {strata_rms}");
    assert!(
        centre_rms >= 0.25,
        "the centre alone is {centre_rms} off: the oracle cannot tell"
    );
    let mean = |e: &[Vec3]| on_floor.iter().map(|&t| e[t].x as f64).sum::<f64>() / on_floor.len() as f64;
    for (name, e) in [("strata", &strata), ("centre", &centre)] {
        let (m, o) = (mean(e), mean(&oracle));
        assert!(
            (m - o).abs() <= 0.01 * o,
            "{name}: the floor's mean {m:.4} against {o:.4}"
        );
    }
}
