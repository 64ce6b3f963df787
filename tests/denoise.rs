//! The lightmap denoiser: lower error against a converged reference, the mean kept, edges and
//! corners kept, no light through walls.

mod common;

use glam::Vec3;
use lightbake::bake::Baked;
use lightbake::settings::{BakeSettings, Bounces, Method, Quality};

/// The default preset on 64² pages, one bounce (the reference's), denoiser on or off.
fn preset(denoise: bool) -> BakeSettings {
    BakeSettings {
        denoise,
        ..common::with_quality(Quality::Medium, 0.05)
    }
}

fn combined(b: &Baked, s: usize) -> Vec3 {
    b.direct[s] + b.indirect[s]
}

/// Relative RMSE of the combined irradiance against the truth, estimated by two independent
/// references whose own noise, Σ|r₁ − r₂|²/4, is subtracted; and the ratio of the means.
fn error(b: &Baked, r1: &Baked, r2: &Baked) -> (f64, f64) {
    let (mut num, mut den, mut mean_b, mut mean_r) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for s in 0..b.texels.sample_count() {
        let (x, a, c) = (combined(b, s), combined(r1, s), combined(r2, s));
        let truth = 0.5 * (a + c);
        num += (x - truth).length_squared() as f64 - (a - c).length_squared() as f64 / 4.0;
        den += truth.length_squared() as f64;
        mean_b += x.dot(Vec3::ONE) as f64;
        mean_r += truth.dot(Vec3::ONE) as f64;
    }
    ((num.max(0.0) / den).sqrt(), mean_b / mean_r)
}

/// What the filter must do to one case's error.
#[derive(Clone, Copy, Debug)]
enum Expect {
    /// Noise dominates: the error falls by 2× or more.
    Halved,
    /// `rsm`'s leaks dominate, which no filter can remove: the filter adds at most 1% of it.
    Kept,
    /// Nothing left to remove: below 1% either way, and the filter moves it by under 0.1% of
    /// the irradiance.
    Converged,
}

/// On the built-in Cornell scenes, and every case must keep the mean within 1%.
/// - The default scene under `rsm` at 400 samples is converged: under 1% either way, within
///   0.1 points of each other, since there is no noise to remove.
/// - The point-lit room under `rsm` is bias-dominated (its leaks behind the boxes): the filter
///   must not raise the error by more than 1% of itself.
/// - `vpl` with 16 samples on the default scene is noise-dominated: the filter must cut the
///   error at least in half.
#[test]
fn denoising_lowers_the_error_and_keeps_the_mean() {
    let vpl = |d| BakeSettings {
        method: Method::Vpl,
        samples: 16,
        ..preset(d)
    };
    type Settings<'a> = &'a dyn Fn(bool) -> BakeSettings;
    let cases: [(&str, u32, Expect, Settings); 3] = [
        ("cornell_box_bevy/CornellBox.glb", 2048, Expect::Converged, &preset),
        ("cornell_point/CornellPoint.glb", 1024, Expect::Kept, &preset),
        ("cornell_box_bevy/CornellBox.glb", 8192, Expect::Halved, &vpl),
    ];
    for (file, paths, expect, settings) in cases {
        let scene = common::load_file(file);
        let noisy = common::bake_scene(scene.clone(), &settings(false));
        let filtered = common::bake_scene(scene.clone(), &settings(true));
        let reference = |seed| BakeSettings {
            method: Method::Reference,
            samples: paths,
            seed,
            ..preset(false)
        };
        let r1 = common::bake_scene(scene.clone(), &reference(11));
        let r2 = common::bake_scene(scene, &reference(12));
        let (e_noisy, m_noisy) = error(&noisy, &r1, &r2);
        let (e_filtered, m_filtered) = error(&filtered, &r1, &r2);
        let method = settings(false).method;
        eprintln!(
            "{file} ({method:?}): relative RMSE {e_noisy:.5} → {e_filtered:.5}; means {m_noisy:.4}, {m_filtered:.4}"
        );
        match expect {
            Expect::Halved => assert!(
                e_filtered * 2.0 <= e_noisy,
                "{file} ({method:?}): the denoiser takes the error from {e_noisy} only to {e_filtered}"
            ),
            Expect::Kept => assert!(
                e_filtered <= 1.01 * e_noisy,
                "{file} ({method:?}): the error grows from {e_noisy} to {e_filtered}"
            ),
            Expect::Converged => assert!(
                e_noisy < 0.01 && e_filtered < 0.01 && (e_filtered - e_noisy).abs() < 0.001,
                "{file} ({method:?}): the error goes from {e_noisy} to {e_filtered}"
            ),
        }
        assert!(
            (m_filtered / m_noisy - 1.0).abs() < 0.01,
            "{file} ({method:?}): the mean moves from {m_noisy} to {m_filtered}"
        );
    }
}

/// Two rooms sharing one floor chart, split by a wall: with a method that does not leak, the
/// denoiser does not carry the lit room's light into the dark one.
#[test]
fn the_denoiser_does_not_filter_through_walls() {
    let scene = common::load_builder(&lightbake::testing::two_rooms(), "rooms.glb");
    let settings = BakeSettings {
        method: Method::Vpl,
        samples: 128,
        resolution: 96,
        rsm_size: 64,
        bounces: Bounces::Fixed(1),
        ..BakeSettings::default()
    };
    let b = common::bake_scene(scene, &settings);
    assert!(b.denoised.is_some());
    let (mut lit, mut dark, mut nl, mut nd) = (0.0f64, 0.0f64, 0, 0);
    for s in 0..b.texels.sample_count() {
        let p = b.texels.position[s];
        if p.x < -0.011 {
            lit += b.indirect[s].x as f64;
            nl += 1;
        } else if p.x > 0.011 {
            dark += b.indirect[s].x as f64;
            nd += 1;
        }
    }
    let (lit, dark) = (lit / nl as f64, dark / nd as f64);
    assert!(lit > 0.0);
    assert!(dark <= 0.01 * lit, "dark room {dark} against the lit room's {lit}");
}

/// The 10–90% width, in texels, of a point light's shadow edge across the floor: the same with
/// the denoiser (punctual lights' direct light is not filtered, and the indirect light it
/// filters does not widen it) within a quarter texel.
#[test]
fn a_shadow_edge_keeps_its_width() {
    use common::{MeshData, SceneBuilder, SynthLight};
    let mut b = SceneBuilder::new();
    let m = b.material("grey", Vec3::splat(0.6), false);
    b.object(
        "floor",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 0.0)),
        m,
    );
    // A blocker whose shadow edge runs along z at x ≈ 0 (the light is right above x = 0).
    b.object(
        "blocker",
        MeshData::quad(
            Vec3::new(-0.5, 0.5, 0.0),
            Vec3::new(0.0, 0.0, 0.6),
            Vec3::new(0.5, 0.0, 0.0),
        ),
        m,
    );
    b.light(SynthLight::Point {
        position: Vec3::new(0.0, 1.5, 0.0),
        intensity: 5.0,
        color: Vec3::ONE,
        range: None,
    });
    let scene = common::load_builder(&b, "edge.glb");
    let width = |denoise: bool| {
        let baked = common::bake_scene(
            scene.clone(),
            &BakeSettings {
                resolution: 128,
                ..preset(denoise)
            },
        );
        let texel = 1.0 / baked.atlas.texels_per_metre;
        // The floor's combined light per texel-wide column of x, near z = 0.
        let bins = (0.8 / texel) as usize;
        let mut columns = vec![(0.0f64, 0u32); bins];
        for s in common::samples_of(&baked, "floor") {
            let p = baked.texels.position[s];
            if p.z.abs() < 0.2 && p.x.abs() < 0.4 {
                let k = (((p.x + 0.4) / texel) as usize).min(bins - 1);
                columns[k].0 += combined(&baked, s).x as f64;
                columns[k].1 += 1;
            }
        }
        let profile: Vec<f64> = columns.iter().filter(|c| c.1 > 0).map(|c| c.0 / c.1 as f64).collect();
        let (lo, hi) = (
            profile[..5].iter().sum::<f64>() / 5.0,
            profile[profile.len() - 5..].iter().sum::<f64>() / 5.0,
        );
        assert!((hi - lo).abs() > 0.5 * hi.max(lo), "a shadow edge: {lo} → {hi}");
        // Where the normalised profile first reaches f, interpolated between columns (in texels).
        let t: Vec<f64> = profile.iter().map(|v| (v - lo) / (hi - lo)).collect();
        let cross = |f: f64| {
            let k = t.iter().position(|&v| v >= f).unwrap();
            if k == 0 {
                0.0
            } else {
                (k - 1) as f64 + (f - t[k - 1]) / (t[k] - t[k - 1])
            }
        };
        cross(0.9) - cross(0.1)
    };
    let (before, after) = (width(false), width(true));
    eprintln!("shadow edge 10–90%: {before:.2} texels → {after:.2}");
    assert!((after - before).abs() <= 0.25, "edge width {before} → {after} texels");
}

/// Dilation covers what engines read: at points all over every triangle, each texel of the
/// 2×2 bilinear footprint (4×4 with `--bicubic`) holds a value.
#[test]
fn every_texel_an_engine_filter_reads_is_filled() {
    for (bicubic, reach) in [(false, 0..2), (true, -1..3)] {
        let settings = BakeSettings {
            bicubic,
            ..common::quick_settings()
        };
        let b = common::bake_scene(common::load_file("cornell_point/CornellPoint.glb"), &settings);
        let (w, h) = (b.atlas.width as i64, b.atlas.height as i64);
        let mut checked = 0;
        for ia in &b.atlas.instances {
            let page = &b.pages[ia.page as usize];
            for t in 0..ia.triangles.len() {
                for (u, v) in [
                    (0.0, 0.0),
                    (1.0, 0.0),
                    (0.0, 1.0),
                    (0.5, 0.5),
                    (0.5, 0.0),
                    (0.0, 0.5),
                    (0.33, 0.33),
                ] {
                    let uv = ia.uv_at(t, Vec3::new(1.0 - u - v, u, v));
                    let (x0, y0) = (
                        (uv.x * w as f32 - 0.5).floor() as i64,
                        (uv.y * h as f32 - 0.5).floor() as i64,
                    );
                    for dy in reach.clone() {
                        for dx in reach.clone() {
                            let (x, y) = ((x0 + dx).clamp(0, w - 1), (y0 + dy).clamp(0, h - 1));
                            let i = (y * w + x) as usize;
                            assert!(
                                page.filled[i],
                                "bicubic {bicubic}: texel ({x}, {y}) under triangle {t} is unfilled"
                            );
                            checked += 1;
                        }
                    }
                }
            }
        }
        assert!(checked > 500, "{checked} footprint texels checked");
    }
}
