//! Cost follows the scene: on two quads under a sun, where nothing stands between a reflector
//! and a receiver, no preset with an RSM estimator (`--method rsm`, or `vpl` under high)
//! evaluates more RSM terms than `rsm-full`, which is exact there, and none traces a shadow
//! ray for them.

mod common;

use glam::Vec3;
use lightbake::settings::{Method, Quality};
use lightbake::testing::scenes::two_quads;
use lightbake::testing::{SynthLight, with_quality, with_rsm_quality};

#[test]
fn no_preset_spends_more_than_rsm_full_where_it_is_exact() {
    for quality in [Quality::Draft, Quality::Medium, Quality::High] {
        let settings = lightbake::BakeSettings {
            resolution: 48,
            bounces: lightbake::settings::Bounces::Fixed(1),
            ..with_rsm_quality(quality, 0.05)
        };
        let b = common::bake_scene(common::load_builder(&two_quads(), "quads.glb"), &settings);
        // What `rsm-full` evaluates at most: every lit pixel for every receiving face.
        let lit: u64 = b.rsms.iter().map(|r| r.lit_pixels()).sum();
        let full = lit * b.texels.face_count();
        assert!(lit > 0);
        assert!(
            b.gather_samples <= full,
            "{quality:?}: {} terms, rsm-full at most {full}",
            b.gather_samples
        );
        // `high`'s `vpl` drops its shadow rays: the note names the estimator that ran instead.
        if settings.method == Method::Vpl {
            assert!(
                b.warnings
                    .iter()
                    .any(|w| w.contains("leak probe") && w.contains("gives what `vpl` would")),
                "{:?}",
                b.warnings
            );
        }
    }
}

/// A light below the noise floor costs next to nothing under every preset with an RSM
/// estimator (`lightmap` gathers every source in the same rays): beside the sun, a
/// point light whose largest direct irradiance is 10⁻⁵ of the sun's gets no RSM and no gather
/// (a warning line says so), while its direct light is still baked; the sun keeps its bounce.
#[test]
fn every_preset_skips_the_bounce_of_a_light_below_the_noise_floor() {
    use lightbake::source::SourceId;
    let mut b = two_quads();
    b.light(SynthLight::Point {
        position: Vec3::new(1.0, 0.5, 1.0),
        intensity: 0.002,
        color: Vec3::ONE,
        range: None,
    });
    let scene = common::load_builder(&b, "quads.glb");
    for quality in [Quality::Draft, Quality::Medium, Quality::High, Quality::Auto] {
        // Auto draws RSMs for its pilots whichever estimator it picks.
        let preset = if quality == Quality::Auto {
            with_quality
        } else {
            with_rsm_quality
        };
        let settings = lightbake::BakeSettings {
            resolution: 48,
            bounces: lightbake::settings::Bounces::Fixed(1),
            ..preset(quality, 0.05)
        };
        let baked = common::bake_scene(scene.clone(), &settings);
        let owned = |s: SourceId| baked.rsms.iter().filter(|r| r.owner == s).count();
        assert_eq!(owned(SourceId::Punctual(1)), 0, "{quality:?}: the dim light has an RSM");
        assert!(owned(SourceId::Punctual(0)) > 0, "{quality:?}: the sun lost its RSM");
        if quality != Quality::Auto {
            assert!(
                baked.warnings.iter().any(|w| w.contains("below the noise floor")),
                "{quality:?}: {:?}",
                baked.warnings
            );
        }
        // Its direct light is baked all the same: the floor under it gets I/d² = 0.008 lx more
        // than the sun alone gives (1000 lx · cos of the sun's slant).
        let sun = 1000.0 * Vec3::new(0.3, -1.0, -0.4).normalize().y.abs();
        let peak = common::samples_of(&baked, "floor")
            .into_iter()
            .map(|s| baked.direct[s].x - sun)
            .fold(0.0f32, f32::max);
        assert!(
            (peak / 0.008 - 1.0).abs() < 0.1,
            "{quality:?}: the dim light adds {peak} lx"
        );
    }
}

/// Where nothing occludes and the polar pattern a preset plans is noisy, `rsm-full` with a far
/// field (`quality::coarse`) replaces it. On two quads under a sun (48² texels), `high`'s
/// 4096-sample polar pattern over a 512² RSM gives way to it: it evaluates at most twice the
/// polar pattern's terms, terms read in order that the cost model rates at a quarter to a half
/// of a polar sample, so that it predicts at most half the polar pattern's cost. Its result has
/// no noise (another seed gives the same bits) and stays within 2% (RMS over the texels) of
/// `rsm-full` over every pixel of the 512² RSM.
#[test]
fn a_far_field_replaces_the_noisy_polar_pattern_at_no_more_error() {
    use lightbake::quality::CostModel;
    use lightbake::settings::Hardware;
    let scene = common::load_builder(&two_quads(), "quads.glb");
    let at = |seed: u64| lightbake::BakeSettings {
        resolution: 48,
        seed,
        bounces: lightbake::settings::Bounces::Fixed(1),
        ..with_rsm_quality(Quality::High, 0.05)
    };
    let settings = at(0);
    let exact = common::bake_scene(
        scene.clone(),
        &lightbake::BakeSettings {
            method: Method::RsmFull,
            ..settings.clone()
        },
    );
    assert!(exact.rsms.iter().all(|r| r.faces.iter().all(|f| f.far.is_none())));
    let b = common::bake_scene(scene.clone(), &settings);
    assert!(
        b.rsms.iter().all(|r| r.faces.iter().all(|f| f.far.is_some())),
        "no far field: {:?}",
        b.warnings
    );
    let planned = settings.samples as u64 * b.texels.face_count();
    assert!(
        b.gather_samples <= 2 * planned,
        "{} terms, the polar pattern {planned}",
        b.gather_samples
    );
    let cost = CostModel::for_backend(Hardware::Cpu);
    let (_, predicted) = lightbake::quality::coarse::full_cost(&b.rsms, &b.texels, &cost);
    let polar = b.texels.sample_count() as f64 * 0.5 * settings.samples as f64 * cost.term_s;
    assert!(
        2.0 * predicted <= polar,
        "{predicted} against the polar pattern's {polar} core-s"
    );
    let again = common::bake_scene(scene.clone(), &at(7));
    assert_eq!(again.indirect, b.indirect, "the sum depends on the seed");
    let (mut d2, mut e2) = (0.0f64, 0.0f64);
    for (a, e) in b.indirect.iter().zip(&exact.indirect) {
        d2 += ((a.x - e.x) as f64).powi(2);
        e2 += (e.x as f64).powi(2);
    }
    let rms = (d2 / e2).sqrt();
    assert!(rms < 0.02, "{:.2}% from rsm-full at 512²", 100.0 * rms);
}
