//! The command line, a thin layer over the library: `args` defines every flag and turns them
//! into plain settings; the runners here call one library function per command and print its
//! result. Exit codes: 0 success (or "up to date", "within tolerance"); 1 stale or drifted; 2
//! bad input, impossible settings or usage; 3 output failure or an internal error.

mod args;

use std::path::{Path, PathBuf};

use clap::Parser;

pub use args::*;

use crate::error::Result;
use crate::output::manifest::Manifest;
use crate::progress::Progress;
use crate::settings::BakeSettings;

fn warn_all(warnings: &[String], quiet: bool) {
    if !quiet {
        for w in warnings {
            eprintln!("warning: {w}");
        }
    }
}

fn run_bake(args: &BakeArgs, quiet: bool) -> Result<()> {
    args.quality.install_threads()?;
    let settings = args.quality.settings(args.scene.scene_index, &args.files);
    settings.validate()?;
    let scene = args.scene.load()?;
    let options = args.run.options(quiet, args.max_memory.map(|mb| mb << 20))?;
    let cache = args.run.cache()?;
    let part = match args.shard {
        Some(spec) => crate::bake::Part::Shard(spec),
        None => crate::bake::Part::Whole,
    };
    let baked = match crate::bake::run(scene, &settings, &options, part, cache.as_ref())? {
        crate::bake::Outcome::Baked(baked) => baked,
        crate::bake::Outcome::Shard(shard) => {
            warn_all(&shard.warnings, quiet);
            crate::shard::file::write(&shard, &settings, &args.out)?;
            if !quiet {
                let total: f64 = shard.timings.iter().map(|(_, t)| t).sum();
                eprintln!(
                    "lit shard {} ({} texels) in {total:.2} s → {}",
                    shard.spec,
                    shard.texels.len(),
                    args.out.display()
                );
            }
            return Ok(());
        }
    };
    warn_all(&baked.warnings, quiet);
    crate::output::write(&baked, &settings, &args.out)?;
    if !quiet {
        let total: f64 = baked.timings.iter().map(|(_, t)| t).sum();
        eprintln!(
            "baked {} texels on {} page(s) of {}×{} in {:.2} s → {}",
            baked.texels.texel_count(),
            baked.atlas.page_count,
            baked.atlas.width,
            baked.atlas.height,
            total,
            args.out.display()
        );
    }
    Ok(())
}

fn run_merge(args: &MergeArgs, quiet: bool) -> Result<()> {
    install_threads(args.threads)?;
    let options = args.run.options(quiet, None)?;
    let cache = args.run.cache()?;
    let shards = crate::shard::merge::read(&args.shards, args.scene.as_deref())?;
    let (baked, settings) = crate::bake::merge(shards, &options, cache.as_ref())?;
    warn_all(&baked.warnings, quiet);
    crate::output::write(&baked, &settings, &args.out)?;
    if !quiet {
        eprintln!(
            "merged {} shards: {} texels on {} page(s) → {}",
            args.shards.len(),
            baked.texels.texel_count(),
            baked.atlas.page_count,
            args.out.display()
        );
    }
    Ok(())
}

fn run_bench(args: &BenchArgs) -> Result<()> {
    args.quality.install_threads()?;
    let settings = args.quality.settings(args.scene.scene_index, &FileArgs::default());
    let report = crate::bench::run(|| args.scene.load(), &settings, &args.options()?, args.repeat)?;
    print!("{report}");
    Ok(())
}

fn run_chart(args: &ChartArgs, quiet: bool) -> Result<()> {
    let scene = args.scene.load()?;
    let opts = crate::chart::ChartOptions {
        base: BakeSettings {
            resolution: args.resolution,
            sample_radius: args.sample_radius,
            seed: args.seed,
            scene_index: args.scene.scene_index,
            denoise: args.denoise == crate::settings::Switch::On,
            ..BakeSettings::default()
        },
        reference_samples: args.reference_samples,
        sample_ladder: args.samples_ladder.clone(),
        rsm_ladder: args.rsm_ladder.clone(),
        bounce_ladder: args.bounces_ladder.clone(),
    };
    let chart = crate::chart::run(&scene, &opts, Progress { enabled: !quiet })?;
    crate::chart::write(&chart, &args.out)?;
    if !quiet {
        eprintln!("charted {} points → {}", chart.points.len(), args.out.display());
    }
    Ok(())
}

/// Exit code of a command that answers yes (0) or no (1), or fails (2 or 3).
fn finish(r: Result<bool>) -> i32 {
    match r {
        Ok(true) => 0,
        Ok(false) => 1,
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    }
}

fn run_preview(args: &PreviewArgs, quiet: bool) -> Result<()> {
    let opts = crate::preview::PreviewOptions {
        camera: args.camera.clone(),
        width: args.size.0,
        height: args.size.1,
        exposure: args.exposure,
        view: args.view,
    };
    let preview = crate::preview::render(&args.gltf, &opts)?;
    crate::preview::write(&preview, &args.out)?;
    if !quiet {
        eprintln!(
            "{}×{} preview at EV {:.2} → {}",
            preview.width,
            preview.height,
            preview.ev,
            args.out.display()
        );
    }
    Ok(())
}

/// Heatmap path for page `k` of `n`.
fn heatmap_path(base: &Path, k: usize, n: usize) -> PathBuf {
    if n == 1 {
        return base.to_path_buf();
    }
    let stem = base
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    base.with_file_name(format!("{stem}-{k}.png"))
}

fn report_diff(report: &crate::diff::DiffReport, json: bool) {
    if json {
        println!("{}", serde_json::to_string_pretty(report).unwrap_or_default());
    } else {
        print!("{}", crate::diff::format_report(report));
    }
}

/// True when within tolerance.
fn run_diff(args: &DiffArgs) -> Result<bool> {
    let (report, pages) = crate::diff::diff(&args.a, &args.b, &args.tolerance)?;
    if let Some(h) = &args.heatmap {
        for (k, (a, b)) in pages.iter().enumerate() {
            crate::diff::write_heatmap(&heatmap_path(h, k, pages.len()), a, b)?;
        }
    }
    report_diff(&report, args.json);
    Ok(!report.drift)
}

/// True when up to date (or, with --rebake, within tolerance).
fn run_check(args: &CheckArgs, quiet: bool) -> Result<bool> {
    let manifest = Manifest::read(&args.dir)?;
    let scene_path = crate::check::scene_of(&manifest, args.scene.as_deref());
    let settings = args.quality.settings(args.scene_index, &args.files);
    settings.validate()?;
    let scene = crate::scene::load_scene(scene_path.as_deref(), args.scene_index)?;
    let report = crate::check::check(&manifest, &scene, &settings);
    if report.up_to_date() {
        println!("up-to-date");
    } else {
        println!("stale");
        for c in &report.changes {
            println!("  {c}");
        }
    }
    if !args.rebake {
        return Ok(report.up_to_date());
    }
    let options = crate::bake::RunOptions {
        progress: Progress { enabled: !quiet },
        backend: args.backend.unwrap_or_else(|| crate::check::backend_of(&manifest)),
        ..Default::default()
    };
    let diff = crate::check::rebake(&args.dir, scene, &settings, &options, &args.tolerance)?;
    report_diff(&diff, false);
    Ok(!diff.drift)
}

/// Runs the CLI and returns the process exit code. A panic anywhere is a bug: it is reported as
/// one line, `error: internal error: …`, with exit code 3, instead of a backtrace.
pub fn run() -> i32 {
    std::panic::set_hook(Box::new(|_| {}));
    crate::gpu::quiet_driver_probe();
    match std::panic::catch_unwind(run_command) {
        Ok(code) => code,
        Err(payload) => {
            eprintln!("error: internal error: {}", crate::error::panic_message(&*payload));
            3
        }
    }
}

fn run_command() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) if e.use_stderr() => {
            // One line, as every other error: clap's own, with its hints but not the usage.
            let text = e.render().to_string();
            let lines: Vec<&str> = text
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with("Usage:") && !l.starts_with("For more information"))
                .collect();
            eprintln!("{}", lines.join(" "));
            return 2;
        }
        Err(e) => {
            let _ = e.print();
            return 0;
        }
    };
    let result = match &cli.command {
        Command::Bake(args) => run_bake(args, cli.quiet),
        Command::Merge(args) => run_merge(args, cli.quiet),
        Command::Bench(args) => run_bench(args),
        Command::Chart(args) => run_chart(args, cli.quiet),
        Command::Diff(args) => return finish(run_diff(args)),
        Command::Preview(args) => run_preview(args, cli.quiet),
        Command::Check(args) => return finish(run_check(args, cli.quiet)),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    }
}
