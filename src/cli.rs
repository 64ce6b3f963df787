//! The command line: flags, exit codes and messages. Everything else lives in the library.
//!
//! Exit codes: 0 success; 2 bad input, impossible settings or usage; 3 output failure or an
//! internal error.

use std::path::{Path, PathBuf};

use clap::{Args, Parser, Subcommand};

use crate::error::{BakeError, Result};
use crate::progress::Progress;
use crate::scene::{self, Scene};
use crate::settings::{BakeSettings, Method, UvMode};

#[derive(Parser, Debug)]
#[command(
    name = "lightbake",
    version,
    about = "Headless lightmap baker: glTF in, EXR lightmaps and a patched glTF out"
)]
pub struct Cli {
    /// Silence progress bars and warnings.
    #[arg(short, long, global = true)]
    pub quiet: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Bake lightmaps for a scene (the built-in Cornell-box scene when none is given).
    Bake(BakeArgs),
    /// Time every pass of a bake and report texels/s and gather samples/s (writes nothing).
    Bench(BenchArgs),
    /// Chart cost against error for every indirect estimator, against a converged reference.
    Chart(ChartArgs),
}

#[derive(Args, Debug, Clone)]
pub struct SceneArgs {
    /// glTF 2.0 scene (.gltf or .glb). Omitted: the built-in default scene.
    pub scene: Option<PathBuf>,
    /// glTF scene to bake (default: the document's default scene).
    #[arg(long)]
    pub scene_index: Option<usize>,
}

#[derive(Args, Debug, Clone)]
pub struct QualityArgs {
    /// Atlas page size in texels.
    #[arg(long, default_value_t = 512)]
    pub resolution: u32,
    /// Texels per metre. Omitted: the highest density at which everything fits one page.
    #[arg(long)]
    pub texel_density: Option<f32>,
    /// Empty texels around each chart (at least 1; 2 suits bilinear filtering).
    #[arg(long, default_value_t = 2)]
    pub padding: u32,
    /// Lightmap UVs: generate new ones, keep the scene's TEXCOORD_1, or repack its islands.
    #[arg(long, value_enum, default_value_t = UvMode::Generate)]
    pub uv: UvMode,
    /// k×k surface samples per texel.
    #[arg(long, default_value_t = 1)]
    pub supersample: u32,
    /// Indirect gather samples per texel and RSM face (the paper's count is 400).
    #[arg(long, default_value_t = 400)]
    pub samples: u32,
    /// RSM size in pixels per side (per cube face for point lights).
    #[arg(long, default_value_t = 256)]
    pub rsm_size: u32,
    /// r_max of the polar sample pattern, as a fraction of the RSM width.
    #[arg(long, default_value_t = 0.5)]
    pub sample_radius: f32,
    /// Indirect estimator: `rsm` samples the paper's polar pattern, `rsm-full` sums every RSM pixel
    /// (both without visibility), `vpl` adds shadow rays to flux-sampled pixels, `reference`
    /// path-traces one bounce (the ground truth).
    #[arg(long, value_enum, default_value_t = Method::Rsm)]
    pub method: Method,
    /// Seed of every random number; the same seed gives the same bake.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores; RAYON_NUM_THREADS also works). Output does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
}

#[derive(Args, Debug)]
pub struct BakeArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Output directory; replaced atomically when the bake succeeds.
    #[arg(short, long, default_value = "out")]
    pub out: PathBuf,
    #[command(flatten)]
    pub quality: QualityArgs,
    /// Write 32-bit float EXRs instead of half floats.
    #[arg(long)]
    pub exr_float: bool,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    #[command(flatten)]
    pub quality: QualityArgs,
    /// Bakes to run; the fastest run of each pass is reported.
    #[arg(long, default_value_t = 3)]
    pub repeat: u32,
}

#[derive(Args, Debug)]
pub struct ChartArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Output directory for chart.csv, chart.json, chart.svg and chart.png.
    #[arg(short, long, default_value = "chart")]
    pub out: PathBuf,
    /// Atlas page size in texels.
    #[arg(long, default_value_t = 128)]
    pub resolution: u32,
    /// Paths per texel of the converged reference.
    #[arg(long, default_value_t = 4096)]
    pub reference_samples: u32,
    /// Sample counts to chart (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "16,64,256,1024")]
    pub samples_ladder: Vec<u32>,
    /// RSM sizes to chart (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "32,64,128")]
    pub rsm_ladder: Vec<u32>,
    /// r_max of the polar pattern, as a fraction of the RSM width.
    #[arg(long, default_value_t = 0.5)]
    pub sample_radius: f32,
    /// Seed of every random number.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

impl QualityArgs {
    pub fn settings(&self, scene_index: Option<usize>, exr_float: bool) -> BakeSettings {
        BakeSettings {
            resolution: self.resolution,
            texel_density: self.texel_density,
            padding: self.padding,
            uv: self.uv,
            supersample: self.supersample,
            samples: self.samples,
            rsm_size: self.rsm_size,
            sample_radius: self.sample_radius,
            method: self.method,
            seed: self.seed,
            exr_float,
            scene_index,
        }
    }

    fn install_threads(&self) -> Result<()> {
        if let Some(n) = self.threads {
            if n == 0 {
                return Err(BakeError::setting("--threads must be at least 1"));
            }
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build_global()
                .map_err(|e| BakeError::setting(format!("--threads: {e}")))?;
        }
        Ok(())
    }
}

/// Loads the scene a command names, or the built-in one.
pub fn load_scene(args: &SceneArgs) -> Result<Scene> {
    match &args.scene {
        Some(path) => scene::load(path, args.scene_index),
        None => scene::load_slice(
            Path::new(crate::DEFAULT_SCENE_NAME),
            crate::DEFAULT_SCENE,
            args.scene_index,
        ),
    }
}

fn warn_all(warnings: &[String], quiet: bool) {
    if !quiet {
        for w in warnings {
            eprintln!("warning: {w}");
        }
    }
}

fn run_bake(args: &BakeArgs, quiet: bool) -> Result<()> {
    args.quality.install_threads()?;
    let settings = args.quality.settings(args.scene.scene_index, args.exr_float);
    settings.validate()?;
    let scene = load_scene(&args.scene)?;
    let baked = crate::bake::bake(scene, &settings, Progress { enabled: !quiet })?;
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

fn run_chart(args: &ChartArgs, quiet: bool) -> Result<()> {
    let scene = load_scene(&args.scene)?;
    let opts = crate::chart::ChartOptions {
        base: BakeSettings {
            resolution: args.resolution,
            sample_radius: args.sample_radius,
            seed: args.seed,
            scene_index: args.scene.scene_index,
            ..BakeSettings::default()
        },
        reference_samples: args.reference_samples,
        sample_ladder: args.samples_ladder.clone(),
        rsm_ladder: args.rsm_ladder.clone(),
    };
    let chart = crate::chart::run(&scene, &opts, Progress { enabled: !quiet })?;
    crate::chart::write(&chart, &args.out)?;
    if !quiet {
        eprintln!("charted {} points → {}", chart.points.len(), args.out.display());
    }
    Ok(())
}

/// Runs the CLI and returns the process exit code.
pub fn run() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return code;
        }
    };
    let result = match &cli.command {
        Command::Bake(args) => run_bake(args, cli.quiet),
        Command::Bench(args) => args
            .quality
            .install_threads()
            .and_then(|_| crate::bench::run(args, cli.quiet)),
        Command::Chart(args) => run_chart(args, cli.quiet),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    }
}
