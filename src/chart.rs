//! `lightbake chart`: cost against error for every indirect estimator. One converged `reference`
//! bake is the ground truth; each method then runs over a ladder of sample counts and RSM sizes
//! on the same texels, and every point records the wall time of its indirect pass (RSM render +
//! gather) and its error against the reference over covered texels:
//! relative RMSE = √(Σ|a − r|² / Σ|r|²) of the indirect and of the combined irradiance, and
//! the largest absolute indirect error in lux.

use std::path::Path;
use std::time::Instant;

use glam::Vec3;
use plotters::prelude::*;
use serde::Serialize;

use crate::bvh::{SceneBvh, World};
use crate::denoise::{Denoiser, cpu::CpuDenoiser, resolve_variance};
use crate::direct;
use crate::direct::DirectLighter;
use crate::direct::cpu::CpuDirect;
use crate::error::{BakeError, Result};
use crate::gather::Gatherer;
use crate::gather::cpu::CpuGatherer;
use crate::output::staging::Staging;
use crate::progress::Progress;
use crate::quality::schedule::gather_params;
use crate::rsm::cpu::CpuRsmRenderer;
use crate::rsm::plan::render_rsms;
use crate::scene::Scene;
use crate::settings::{BakeSettings, Bounces, Method};
use crate::texels;
use crate::unwrap;

/// What to chart.
#[derive(Clone, Debug)]
pub struct ChartOptions {
    /// Settings shared by every point (resolution, padding, radius, seed).
    pub base: BakeSettings,
    /// Paths per texel of the converged reference.
    pub reference_samples: u32,
    pub sample_ladder: Vec<u32>,
    pub rsm_ladder: Vec<u32>,
    /// Bounce counts to chart: `rsm` at the base settings, then the lightmap bounces, against a
    /// multi-bounce reference (Russian roulette).
    pub bounce_ladder: Vec<u32>,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ChartPoint {
    pub method: Method,
    /// Samples per texel (and RSM face); 0 where the method does not sample (`rsm-full`).
    pub samples: u32,
    /// RSM size; 0 for `reference`.
    pub rsm_size: u32,
    pub seconds: f64,
    pub rel_rmse_indirect: f64,
    pub rel_rmse_combined: f64,
    pub max_abs_error_lux: f64,
    /// RSM samples (or paths) evaluated.
    pub evaluated: u64,
    /// Bounces computed: 1 on the estimator ladder (against the one-bounce reference), N on
    /// the bounce ladder (against the multi-bounce reference).
    pub bounces: u32,
    pub bounce_ladder: bool,
    /// The same gather as two half-sample estimates, filtered by the denoiser (its cost included).
    pub denoised: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct Chart {
    pub scene: String,
    pub texels: usize,
    pub reference_samples: u32,
    pub reference_seconds: f64,
    /// The multi-bounce reference's cost, when there is a bounce ladder.
    pub multi_bounce_reference_seconds: Option<f64>,
    pub points: Vec<ChartPoint>,
}

fn errors(a: &[Vec3], r: &[Vec3], direct: &[Vec3]) -> (f64, f64, f64) {
    // Direct light is the same in both, so the combined error is the indirect one over a larger
    // denominator.
    let (mut num, mut den, mut den_c, mut max) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for ((a, r), d) in a.iter().zip(r).zip(direct) {
        num += (*a - *r).length_squared() as f64;
        den += r.length_squared() as f64;
        den_c += (*r + *d).length_squared() as f64;
        max = max.max((*a - *r).abs().max_element() as f64);
    }
    let ratio = |n: f64, d: f64| if d > 0.0 { (n / d).sqrt() } else { 0.0 };
    (ratio(num, den), ratio(num, den_c), max)
}

/// The (method, samples, RSM size) points of the ladder.
fn ladder(opts: &ChartOptions) -> Vec<(Method, u32, u32)> {
    let mut pts = Vec::new();
    for &r in &opts.rsm_ladder {
        for &n in &opts.sample_ladder {
            pts.push((Method::Rsm, n, r));
        }
        pts.push((Method::RsmFull, 0, r));
        for &n in &opts.sample_ladder {
            pts.push((Method::Vpl, n, r));
        }
        for &n in &opts.sample_ladder {
            pts.push((Method::RsmRays, n, r));
        }
    }
    for &n in &opts.sample_ladder {
        pts.push((Method::Reference, n, 0));
    }
    for &n in &opts.sample_ladder {
        pts.push((Method::Lightmap, n, 0));
    }
    pts
}

/// Bakes the reference, then every ladder point, on `scene`.
pub fn run(scene: &Scene, opts: &ChartOptions, progress: Progress) -> Result<Chart> {
    opts.base.validate()?;
    // The estimator ladder compares first bounces: the reference traces one too.
    let one = BakeSettings {
        bounces: Bounces::Fixed(1),
        ..opts.base.clone()
    };
    let opts = &ChartOptions {
        base: one,
        ..opts.clone()
    };
    if opts.sample_ladder.is_empty() || opts.rsm_ladder.is_empty() || opts.reference_samples == 0 {
        return Err(BakeError::setting(
            "the chart needs sample counts, RSM sizes and reference samples",
        ));
    }
    let bvh = SceneBvh::build(scene);
    let atlas = unwrap::unwrap(scene, &opts.base)?;
    let mut texels = texels::rasterize_with(scene, &atlas, opts.base.supersample, opts.base.footprint);
    let world = World { scene, bvh: &bvh };
    direct::seal::seal_closed_faces(world, &mut texels, opts.base.seed, 0.0);
    let lighter = CpuDirect { world };
    let mut direct_per_light = lighter.punctual(&scene.lights, &texels, &|_| {})?;
    // The chart's reference takes every term.
    let floor = direct::cpu::Floor {
        seed: opts.base.seed,
        target_error: None,
        punctual_max: 0.0,
    };
    let emitted = lighter.emitters(&texels, &floor, &|_| {});
    let mut emitter_back = vec![glam::Vec3::ZERO; texels.sample_count()];
    for e in emitted {
        for (b, v) in emitter_back.iter_mut().zip(&e.back) {
            *b += *v;
        }
        direct_per_light.push(e.values.into_iter().map(|[v]| v).collect());
    }
    let direct_samples = direct::total(&direct_per_light, texels.sample_count());
    let direct = texels.resolve(&direct_samples);
    let renderer = CpuRsmRenderer { bvh: &bvh };
    let gatherer = CpuGatherer { world };
    let reach = crate::reach::ReachRays::new(world, &texels, &atlas, opts.base.seed, crate::denoise::REACH_TEXELS);
    let bouncer = crate::bounce::cpu::CpuBouncer::new(world);
    let lit = crate::bounce::FaceIrradiance {
        irradiance: direct_samples.clone(),
        back: direct::back_faces(world, &texels, &emitter_back),
    };
    // A first bounce the bounce pass traced, `rays` a face, as a gather's output.
    let traced = |e: crate::bounce::FaceIrradiance, rays: u32| crate::gather::GatherOutput {
        irradiance: e.irradiance,
        back: e.back,
        samples: texels.face_count() * rays as u64,
    };
    let indirect = |settings: &BakeSettings| -> Result<(crate::gather::GatherOutput, f64)> {
        let start = Instant::now();
        if settings.method == Method::Lightmap {
            // The first bounce traced from the direct light's lightmap, `samples` rays a face.
            let (e, _) =
                crate::bounce::first_from_direct(&bouncer, &reach, &lit, settings.samples, settings.seed, false)?;
            return Ok((traced(e, settings.samples), start.elapsed().as_secs_f64()));
        }
        let rsms = if settings.method == Method::Reference {
            Vec::new()
        } else {
            render_rsms(&renderer, scene, &texels, settings.rsm_size)?
        };
        if settings.method == Method::RsmRays {
            // The first bounce's rays read the RSMs, `samples` rays a face.
            let rsm = crate::bounce::RsmRadiosity::new(&rsms, scene.surface_epsilon());
            let reads = crate::bounce::Radiosity::Rsm {
                rsm: &rsm,
                atlas: &atlas,
                texels: &texels,
            };
            use crate::bounce::Bouncer;
            let e = bouncer.bounce(reads, settings.samples, 1, settings.seed)?;
            return Ok((traced(e, settings.samples), start.elapsed().as_secs_f64()));
        }
        let out = gatherer.gather(&texels, &rsms, &gather_params(settings), &|_| {})?;
        let seconds = start.elapsed().as_secs_f64();
        Ok((out, seconds))
    };

    let points = ladder(opts);
    let bar = progress.bar("chart", points.len() as u64 + 1);
    let reference_settings = BakeSettings {
        method: Method::Reference,
        samples: opts.reference_samples,
        // A seed of its own, so no ladder point shares its random numbers.
        seed: opts.base.seed ^ 0x5eed_5eed,
        ..opts.base.clone()
    };
    let (reference, reference_seconds) = indirect(&reference_settings)?;
    let reference_paths = reference.samples;
    let reference = texels.resolve(&reference.irradiance);
    bar.inc(1);
    let mut out = vec![ChartPoint {
        method: Method::Reference,
        samples: opts.reference_samples,
        rsm_size: 0,
        seconds: reference_seconds,
        rel_rmse_indirect: 0.0,
        rel_rmse_combined: 0.0,
        max_abs_error_lux: 0.0,
        evaluated: reference_paths,
        bounces: 1,
        bounce_ladder: false,
        denoised: false,
    }];
    let lookup = crate::texels::lookup::LightmapLookup::new(&texels);
    let guide = crate::denoise::Guide::new(&texels, &lookup, &reach);
    let denoiser = CpuDenoiser { world };
    // The gather as two half-sample estimates, denoised: what `--denoise on` bakes.
    let filtered = |settings: &BakeSettings| -> Result<(Vec<Vec3>, u64, f64)> {
        let start = Instant::now();
        let [a, b] = crate::stats::halves(settings.samples, settings.seed).map(|(samples, seed)| {
            indirect(&BakeSettings {
                samples,
                seed,
                ..settings.clone()
            })
        });
        let (a, b) = (a?.0, b?.0);
        let (value, variance) = crate::stats::from_halves(&a.irradiance, &b.irradiance);
        let noisy = crate::denoise::Noisy {
            layers: vec![texels.resolve(&value)],
            variance: resolve_variance(&texels, &variance),
        };
        let out = denoiser.denoise(&guide, &noisy)?;
        let layer = out.layers.into_iter().next().unwrap_or_default();
        Ok((layer, a.samples + b.samples, start.elapsed().as_secs_f64()))
    };
    for (method, samples, rsm_size) in points {
        let settings = BakeSettings {
            method,
            samples: if method == Method::RsmFull { 1 } else { samples },
            rsm_size: if rsm_size == 0 { opts.base.rsm_size } else { rsm_size },
            ..opts.base.clone()
        };
        // One estimator-ladder point from its per-texel irradiance.
        let point = |e: &[Vec3], evaluated, seconds, denoised| {
            let (rel_rmse_indirect, rel_rmse_combined, max_abs_error_lux) = errors(e, &reference, &direct);
            ChartPoint {
                method,
                samples,
                rsm_size,
                seconds,
                rel_rmse_indirect,
                rel_rmse_combined,
                max_abs_error_lux,
                evaluated,
                bounces: 1,
                bounce_ladder: false,
                denoised,
            }
        };
        let (gathered, seconds) = indirect(&settings)?;
        out.push(point(
            &texels.resolve(&gathered.irradiance),
            gathered.samples,
            seconds,
            false,
        ));
        if opts.base.denoise && method != Method::RsmFull && samples >= 2 {
            let (e, evaluated, seconds) = filtered(&settings)?;
            out.push(point(&e, evaluated, seconds, true));
        }
        bar.inc(1);
    }
    // The bounce ladder: `rsm` at the base settings, then N − 1 lightmap bounces, against a
    // reference that traces every bounce.
    let mut multi_bounce_reference_seconds = None;
    if !opts.bounce_ladder.is_empty() {
        let multi = BakeSettings {
            bounces: Bounces::AUTO,
            ..reference_settings.clone()
        };
        let (r, seconds) = indirect(&multi)?;
        multi_bounce_reference_seconds = Some(seconds);
        let reference = texels.resolve(&r.irradiance);
        let first_settings = opts.base.clone();
        let (first, first_seconds) = indirect(&first_settings)?;
        for &n in &opts.bounce_ladder {
            let start = Instant::now();
            let settings = BakeSettings {
                bounces: Bounces::Fixed(n.max(1)),
                ..opts.base.clone()
            };
            let mut e = first.irradiance.clone();
            if n > 1 {
                let faces = crate::bounce::FaceIrradiance {
                    irradiance: first.irradiance.clone(),
                    back: first.back.clone(),
                };
                let bounced = crate::bounce::bounces(
                    &bouncer,
                    crate::bounce::First::Gathered(&faces),
                    &direct_samples,
                    &reach,
                    &settings,
                    &|_| {},
                )?;
                e.iter_mut().zip(&bounced.later).for_each(|(a, b)| *a += *b);
            }
            let seconds = first_seconds + start.elapsed().as_secs_f64();
            let e = texels.resolve(&e);
            let (rel_rmse_indirect, rel_rmse_combined, max_abs_error_lux) = errors(&e, &reference, &direct);
            out.push(ChartPoint {
                method: first_settings.method,
                samples: first_settings.samples,
                rsm_size: first_settings.rsm_size,
                seconds,
                rel_rmse_indirect,
                rel_rmse_combined,
                max_abs_error_lux,
                evaluated: first.samples,
                bounces: n,
                bounce_ladder: true,
                denoised: false,
            });
        }
    }
    bar.finish_and_clear();
    Ok(Chart {
        scene: scene.stem.clone(),
        texels: texels.texel_count(),
        reference_samples: opts.reference_samples,
        reference_seconds,
        multi_bounce_reference_seconds,
        points: out,
    })
}

fn method_name(m: Method) -> &'static str {
    match m {
        Method::Rsm => "rsm",
        Method::RsmFull => "rsm-full",
        Method::Vpl => "vpl",
        Method::Reference => "reference",
        Method::Lightmap => "lightmap",
        Method::RsmRays => "rsm-rays",
    }
}

fn csv(chart: &Chart) -> String {
    let mut s = String::from(
        "method,samples,rsm_size,seconds,rel_rmse_indirect,rel_rmse_combined,max_abs_error_lux,evaluated,bounces,denoised\n",
    );
    for p in &chart.points {
        s += &format!(
            "{},{},{},{:e},{:e},{:e},{:e},{},{},{}\n",
            method_name(p.method),
            p.samples,
            p.rsm_size,
            p.seconds,
            p.rel_rmse_indirect,
            p.rel_rmse_combined,
            p.max_abs_error_lux,
            p.evaluated,
            p.bounces,
            p.denoised
        );
    }
    s
}

const COLORS: [(Method, RGBColor); 6] = [
    (Method::Rsm, RGBColor(31, 119, 180)),
    (Method::RsmFull, RGBColor(255, 127, 14)),
    (Method::Vpl, RGBColor(44, 160, 44)),
    (Method::Reference, RGBColor(214, 39, 40)),
    (Method::Lightmap, RGBColor(140, 86, 75)),
    (Method::RsmRays, RGBColor(148, 103, 189)),
];

fn draw<DB: DrawingBackend>(
    chart: &Chart,
    root: DrawingArea<DB, plotters::coord::Shift>,
) -> std::result::Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let pts: Vec<&ChartPoint> = chart.points.iter().filter(|p| p.rel_rmse_indirect > 0.0).collect();
    let tmin = pts
        .iter()
        .map(|p| p.seconds)
        .fold(chart.reference_seconds, f64::min)
        .max(1e-6)
        / 1.5;
    let tmax = pts.iter().map(|p| p.seconds).fold(chart.reference_seconds, f64::max) * 1.5;
    let emin = pts.iter().map(|p| p.rel_rmse_indirect).fold(1.0, f64::min).max(1e-6) / 1.5;
    let emax = pts.iter().map(|p| p.rel_rmse_indirect).fold(1e-3, f64::max) * 1.5;
    let mut c = ChartBuilder::on(&root)
        .caption(
            format!("{}: indirect error against cost ({} texels)", chart.scene, chart.texels),
            ("sans-serif", 22),
        )
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d((tmin..tmax).log_scale(), (emin..emax).log_scale())
        .map_err(e)?;
    c.configure_mesh()
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .x_desc("seconds for RSM + gather (log)")
        .y_desc("relative RMSE of indirect vs reference (log)")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(e)?;
    // One series per (method, RSM size, denoiser), each in the legend: the method's colour,
    // darker for each larger RSM, dashed with the denoiser.
    for (method, base) in COLORS {
        let mine: Vec<&&ChartPoint> = pts.iter().filter(|p| p.method == method && !p.bounce_ladder).collect();
        let mut sizes: Vec<u32> = mine.iter().map(|p| p.rsm_size).collect();
        sizes.sort_unstable();
        sizes.dedup();
        for (k, size) in sizes.iter().enumerate() {
            let shade = 1.0 - 0.25 * k as f64;
            let color = RGBColor(
                (base.0 as f64 * shade) as u8,
                (base.1 as f64 * shade) as u8,
                (base.2 as f64 * shade) as u8,
            );
            for denoised in [false, true] {
                let line: Vec<(f64, f64)> = mine
                    .iter()
                    .filter(|p| p.rsm_size == *size && p.denoised == denoised)
                    .map(|p| (p.seconds.max(tmin), p.rel_rmse_indirect))
                    .collect();
                if line.is_empty() {
                    continue;
                }
                let mut label = method_name(method).to_string();
                if *size > 0 {
                    label += &format!(", {size}² RSM");
                }
                if denoised {
                    label += ", denoised";
                }
                let style = color.stroke_width(2);
                let series = if denoised {
                    c.draw_series(DashedLineSeries::new(line.clone(), 6, 4, style))
                        .map_err(e)?
                } else {
                    c.draw_series(LineSeries::new(line.clone(), style)).map_err(e)?
                };
                series.label(label).legend(move |(x, y)| {
                    PathElement::new(
                        vec![(x, y), (x + 20, y)],
                        color.stroke_width(if denoised { 1 } else { 2 }),
                    )
                });
                if denoised {
                    c.draw_series(line.iter().map(|&p| TriangleMarker::new(p, 5, color.filled())))
                        .map_err(e)?;
                } else {
                    c.draw_series(line.iter().map(|&p| Circle::new(p, 4, color.filled())))
                        .map_err(e)?;
                }
            }
        }
    }
    // The bounce ladder, against the multi-bounce reference.
    let bounce_pts: Vec<(f64, f64)> = pts
        .iter()
        .filter(|p| p.bounce_ladder)
        .map(|p| (p.seconds.max(tmin), p.rel_rmse_indirect))
        .collect();
    if !bounce_pts.is_empty() {
        let purple = RGBColor(148, 103, 189);
        c.draw_series(LineSeries::new(bounce_pts.clone(), purple.stroke_width(2)))
            .map_err(e)?
            .label("rsm + bounces 1, 2, … (vs multi-bounce reference)")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], purple.stroke_width(2)));
        c.draw_series(bounce_pts.iter().map(|&p| Circle::new(p, 4, purple.filled())))
            .map_err(e)?;
    }
    // The converged reference's cost: its error is zero by definition.
    let t = chart.reference_seconds;
    c.draw_series(LineSeries::new(vec![(t, emin), (t, emax)], BLACK.stroke_width(1)))
        .map_err(e)?
        .label(format!("reference, {} paths: {:.2} s", chart.reference_samples, t))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

/// A log-axis tick label without float noise (0.7000000001 → 0.7).
fn tick(v: f64) -> String {
    let s = format!("{:.4}", v);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() { "0".into() } else { s.to_string() }
}

fn register_font() {
    // The bitmap backend renders text with ab_glyph, which needs the font bytes; DejaVu Sans is
    // embedded so the chart draws the same on any machine.
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
}

/// Writes chart.csv, chart.json, chart.svg and chart.png into `dir` (atomically).
pub fn write(chart: &Chart, dir: &Path) -> Result<()> {
    register_font();
    let staging = Staging::new(dir)?;
    let write = |name: &str, bytes: &[u8]| -> Result<()> {
        let p = staging.path(name);
        std::fs::write(&p, bytes).map_err(|e| BakeError::output(&p, e))
    };
    write("chart.csv", csv(chart).as_bytes())?;
    let json = serde_json::to_vec_pretty(chart).map_err(|e| BakeError::Internal(e.to_string()))?;
    write("chart.json", &json)?;
    let svg = staging.path("chart.svg");
    draw(chart, SVGBackend::new(&svg, (960, 640)).into_drawing_area()).map_err(|e| BakeError::output(&svg, e))?;
    let png = staging.path("chart.png");
    draw(chart, BitMapBackend::new(&png, (960, 640)).into_drawing_area()).map_err(|e| BakeError::output(&png, e))?;
    staging.commit()
}
