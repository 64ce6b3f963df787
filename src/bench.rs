//! `lightbake bench`: bakes a scene in memory several times and reports each pass's best time,
//! texels per second per pass and RSM gather samples per second. Writes nothing.

use crate::bake::{Baked, RunOptions};
use crate::error::Result;
use crate::scene::Scene;
use crate::settings::BakeSettings;
use crate::timing::Timed;

/// The best time of every pass over several bakes, and the last bake.
pub struct BenchReport {
    pub best: Vec<(Timed, f64)>,
    pub runs: u32,
    pub samples_per_texel: u32,
    /// Runs of the bounce pass within each bake (`RunOptions::bounce_repeat`).
    pub bounce_runs: u32,
    pub baked: Baked,
}

/// Bakes `repeat` times (at least once), each on a freshly loaded scene.
pub fn run(
    load: impl Fn() -> Result<Scene>,
    settings: &BakeSettings,
    options: &RunOptions,
    repeat: u32,
) -> Result<BenchReport> {
    settings.validate()?;
    let runs = repeat.max(1);
    let mut best: Vec<(Timed, f64)> = Vec::new();
    let mut last = None;
    for _ in 0..runs {
        let baked = crate::bake::bake_with(load()?, settings, options)?;
        if best.is_empty() {
            best = baked.timings.clone();
        } else {
            for (b, (_, t)) in best.iter_mut().zip(&baked.timings) {
                b.1 = b.1.min(*t);
            }
        }
        last = Some(baked);
    }
    Ok(BenchReport {
        best,
        runs,
        samples_per_texel: settings.samples,
        bounce_runs: options.bounce_repeat.max(1),
        baked: last.expect("at least one run"),
    })
}

impl std::fmt::Display for BenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let baked = &self.baked;
        let texels = baked.texels.texel_count() as f64;
        writeln!(
            f,
            "scene {}: {} triangles, {} lights; {} texels ({} samples) on {} page(s) of {}×{}; {} threads; best of {}",
            baked.scene.stem,
            baked.scene.triangle_count(),
            baked.scene.lights.len(),
            baked.texels.texel_count(),
            baked.texels.sample_count(),
            baked.atlas.page_count,
            baked.atlas.width,
            baked.atlas.height,
            rayon::current_num_threads(),
            self.runs
        )?;
        if let Some(a) = &baked.backends.adapter {
            writeln!(f, "adapter: {} ({}, {})", a.name, a.backend, a.device_type)?;
        }
        let stages: Vec<String> = baked.backends.stages.iter().map(|(s, b)| format!("{s}={b}")).collect();
        writeln!(f, "backends: {}", stages.join(" "))?;
        for w in &baked.warnings {
            writeln!(f, "note: {w}")?;
        }
        writeln!(f, "{:<8} {:>10} {:>16}", "pass", "ms", "texels/s")?;
        for (stage, t) in &self.best {
            writeln!(f, "{:<8} {:>10.2} {:>16.0}", stage, t * 1e3, texels / t.max(1e-9))?;
        }
        let gather_t = self
            .best
            .iter()
            .find(|(s, _)| *s == Timed::Gather)
            .map_or(0.0, |(_, t)| *t);
        // The lanes are the CPU gather's (`gather::lanes`).
        let on = match baked
            .backends
            .stages
            .iter()
            .find(|(s, _)| *s == crate::backend::Stage::Gather)
        {
            Some((_, crate::settings::Hardware::Gpu)) => "the GPU".to_string(),
            _ => format!("{} lanes", crate::lanes::kind()),
        };
        // `lightmap` gathers nothing: its first bounce is the bounce pass's.
        if self.best.iter().any(|(s, _)| *s == Timed::Gather) {
            writeln!(
                f,
                "gather: {} samples ({} per texel and face), {:.1} M samples/s on {on}",
                baked.gather_samples,
                self.samples_per_texel,
                baked.gather_samples as f64 / gather_t.max(1e-9) / 1e6,
            )?;
        }
        if let Some(b) = &baked.bounces {
            let rays: u64 = b
                .first_rays
                .iter()
                .chain(&b.rays)
                .map(|r| *r as u64 * baked.texels.face_count())
                .sum();
            let t = self
                .best
                .iter()
                .find(|(s, _)| *s == Timed::Bounce)
                .map_or(0.0, |(_, t)| *t);
            let of = match self.bounce_runs {
                1 => String::new(),
                n => format!(" (the fastest of {n} runs a bake)"),
            };
            writeln!(
                f,
                "bounces: {} (ρ̄ {:.3}, decay {:.3}, tail bound {:.3}), {} rays, {:.1} M rays/s{of}",
                b.count,
                b.mean_albedo,
                b.decay,
                b.tail_bound,
                rays,
                rays as f64 / t.max(1e-9) / 1e6
            )?;
        }
        Ok(())
    }
}
