//! Every flag of every command, and how flags become the library's plain settings.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::error::{BakeError, Result};
use crate::progress::Progress;
use crate::scene::Scene;
use crate::settings::{Backend, BakeSettings, Method, Quality, SampleRadius, UvMode};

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
    /// Join the shard directories of `bake --shard I/N` into the bake an unsharded run writes.
    Merge(MergeArgs),
    /// Compare two EXR lightmaps or two bake directories (exit 0 within tolerance, 1 drift, 2 error).
    Diff(DiffArgs),
    /// Tell whether a bake is stale, from its bake.json (exit 0 up to date, 1 stale, 2 error).
    Check(CheckArgs),
    /// Render a baked glTF lit by its lightmaps to a PNG.
    Preview(PreviewArgs),
}

#[derive(Args, Debug, Clone)]
pub struct SceneArgs {
    /// glTF 2.0 scene (.gltf or .glb). Omitted: the built-in default scene.
    pub scene: Option<PathBuf>,
    /// glTF scene to bake (default: the document's default scene).
    #[arg(long)]
    pub scene_index: Option<usize>,
}

impl SceneArgs {
    /// The scene these flags name, or the built-in one.
    pub fn load(&self) -> Result<Scene> {
        crate::scene::load_scene(self.scene.as_deref(), self.scene_index)
    }
}

#[derive(Args, Debug, Clone)]
pub struct QualityArgs {
    /// Atlas page size in texels.
    #[arg(long, default_value_t = 512)]
    pub resolution: u32,
    /// Texels per metre. Omitted: the median object (by area) gets a 25th of a page, or the
    /// whole scene one page where that is denser, at most 4 million texels; pages follow.
    #[arg(long)]
    pub texel_density: Option<f32>,
    /// Empty texels around each chart (at least 1; 2 suits bilinear filtering).
    #[arg(long, default_value_t = 2)]
    pub padding: u32,
    /// Smallest chart in texels across: an object whose charts are smaller gets a higher texel
    /// density (up to 64×), and a warning names any that still are (0: off). A node's or
    /// mesh's `extras.lightbake.lightmap_scale` scales its density too.
    #[arg(long, default_value_t = 4)]
    pub min_chart_texels: u32,
    /// Lightmap UVs: generate new ones, keep the scene's TEXCOORD_1, or repack its islands.
    #[arg(long, value_enum, default_value_t = UvMode::Generate)]
    pub uv: UvMode,
    /// k×k surface samples per texel.
    #[arg(long, default_value_t = 1)]
    pub supersample: u32,
    /// Direct light and the first bounce over each sample's footprint, its 2×2 strata on the
    /// surface, as path-traced bakers average a texel (`off`: at its centre). Shadow rays cost
    /// 4×; the first bounce's rays are spread over the strata at no extra cost.
    #[arg(long, value_enum, default_value = "on")]
    pub footprint: crate::settings::Switch,
    /// Preset for the estimator and its rays or samples (the explicit flags win); `auto` picks
    /// the cheapest estimator predicted to meet --target-error and records its choices in
    /// bake.json.
    #[arg(long, value_enum, default_value_t = Quality::Medium)]
    pub quality: Quality,
    /// Relative error per texel `--quality auto` aims for.
    #[arg(long, default_value_t = 0.05)]
    pub target_error: f32,
    /// RSM gather samples per texel and RSM face, for `--method rsm|rsm-full|vpl|reference`
    /// [default from --quality: 400 at medium; the paper's count].
    #[arg(long)]
    pub samples: Option<u32>,
    /// RSM size in pixels per side, per cube face [default from --quality: 256 at medium].
    #[arg(long)]
    pub rsm_size: Option<u32>,
    /// r_max of the polar sample pattern: a fraction of the RSM width (the paper's 0.5 keeps
    /// its locality bias), or `cover`: each face's disc reaches every lit pixel, so `rsm`
    /// converges to `rsm-full`.
    #[arg(long, default_value = "cover")]
    pub sample_radius: SampleRadius,
    /// First-bounce estimator: `lightmap` traces rays that read the direct light's lightmap
    /// (exact visibility, every source at once), `rsm` samples the paper's polar pattern,
    /// `rsm-full` sums every RSM pixel (both without visibility), `vpl` adds shadow rays to
    /// flux-sampled pixels, `reference` path-traces every bounce (the ground truth) [default
    /// from --quality: lightmap].
    #[arg(long, value_enum)]
    pub method: Option<Method>,
    /// Bounces of indirect light: 1 is the first bounce alone; `auto` stops once the bounces
    /// left could add less than half --target-error of the indirect light.
    #[arg(long, default_value = "auto")]
    pub bounces: crate::settings::Bounces,
    /// Rays per texel sample for the second bounce (`lightmap`'s first takes twice as many,
    /// later ones half as many, at least 16) [default from --quality, for a bounce that is all
    /// of a texel's light: 16 draft, 64 medium, 256 high, times the square of the largest share
    /// of a texel's light the bounce carries, at least 16].
    #[arg(long)]
    pub bounce_rays: Option<u32>,
    /// Write each bounce's part of the indirect light as its own EXR layer (bounce1.R, ...).
    #[arg(long)]
    pub bounce_layers: bool,
    /// Edge-aware denoising of the indirect light (an à-trous filter over the lightmap that
    /// never crosses charts or walls).
    #[arg(long, value_enum, default_value = "on")]
    pub denoise: crate::settings::Switch,
    /// Dilate and pad for engines that filter lightmaps bicubically (a 4×4 footprint; padding at
    /// least 2).
    #[arg(long)]
    pub bicubic: bool,
    /// Stitch smooth UV seams: the texels on both sides of a cut solve a least-squares problem
    /// so that bilinear lookups agree along it (`across`: also where different meshes or
    /// instances meet).
    #[arg(long, value_enum, default_value = "on")]
    pub stitch: crate::settings::StitchMode,
    /// Budget each emissive surface by what it adds: where its bound at a texel is below the
    /// noise floor it is evaluated with probability bound/floor and weighted by the inverse
    /// (unbiased), so faint emitters cost next to nothing (`off`: every emitter at every texel).
    #[arg(long, value_enum, default_value = "on")]
    pub light_budget: crate::settings::Switch,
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
    #[command(flatten)]
    pub files: FileArgs,
    /// Refuse bakes estimated to need more than this many MiB (checked after unwrapping).
    #[arg(long)]
    pub max_memory: Option<u64>,
    /// Light only shard I of N (0 ≤ I < N, as JOB_COMPLETION_INDEX counts) and write a shard
    /// directory to -o, for `lightbake merge`.
    #[arg(long)]
    pub shard: Option<crate::shard::ShardSpec>,
    #[command(flatten)]
    pub run: RunArgs,
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Shard directories written by `bake --shard I/N`, all N of them, in any order.
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// Output directory, as for `bake`; replaced atomically when the merge succeeds.
    #[arg(short, long, default_value = "out")]
    pub out: PathBuf,
    /// The scene (default: the path the shards record).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Worker threads (default: all cores). Output does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    #[command(flatten)]
    pub run: RunArgs,
}

/// Where the bake runs; nothing here changes the result beyond the GPU's float tolerance.
#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// `auto` uses a GPU when one is found and says why when it bakes on the CPU instead; `gpu`
    /// fails (exit 2) without one; `cpu` never opens a GPU.
    #[arg(long, value_enum, default_value_t = Backend::Auto, env = "LIGHTBAKE_BACKEND")]
    pub backend: Backend,
    /// Texel samples per GPU dispatch (default: sized so each dispatch does bounded work).
    #[arg(long)]
    pub gpu_tile: Option<usize>,
    /// Keep the passes every shard shares (atlas, texels, RSMs, auto's plans) in DIR, keyed by
    /// the hash of the inputs, settings and tool version: shards and merges that share DIR
    /// compute them once.
    #[arg(long, value_name = "DIR", env = "LIGHTBAKE_CACHE")]
    pub cache: Option<PathBuf>,
}

impl RunArgs {
    pub fn options(&self, quiet: bool, max_memory: Option<u64>) -> Result<crate::bake::RunOptions> {
        if self.gpu_tile == Some(0) {
            return Err(BakeError::setting("--gpu-tile must be at least 1"));
        }
        Ok(crate::bake::RunOptions {
            progress: Progress { enabled: !quiet },
            max_memory,
            backend: self.backend,
            gpu_tile: self.gpu_tile,
            bounce_repeat: 1,
        })
    }

    /// The `--cache` directory, created if need be.
    pub fn cache(&self) -> Result<Option<crate::shard::cache::Cache>> {
        self.cache.as_deref().map(crate::shard::cache::Cache::new).transpose()
    }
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
    /// Runs of the bounce pass within each bake, the fastest reported: a steadier figure for the
    /// bounces alone on a noisy machine (each run gives the same result).
    #[arg(long, default_value_t = 1)]
    pub bounce_repeat: u32,
    #[command(flatten)]
    pub run: RunArgs,
}

impl BenchArgs {
    /// How each bake runs: quietly, with `--bounce-repeat` runs of the bounce pass.
    pub fn options(&self) -> Result<crate::bake::RunOptions> {
        if self.bounce_repeat == 0 {
            return Err(BakeError::setting("--bounce-repeat must be at least 1"));
        }
        Ok(crate::bake::RunOptions {
            bounce_repeat: self.bounce_repeat,
            ..self.run.options(true, None)?
        })
    }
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
    /// Bounce counts to chart against a multi-bounce reference (comma-separated), e.g.
    /// 1,2,3,4,6 [default: none].
    #[arg(long, value_delimiter = ',')]
    pub bounces_ladder: Vec<u32>,
    /// r_max of the polar pattern: a fraction of the RSM width, or `cover`.
    #[arg(long, default_value = "0.5")]
    pub sample_radius: SampleRadius,
    /// Seed of every random number.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Chart each sampling method a second time through the denoiser (dashed), as
    /// `--denoise on` bakes it.
    #[arg(long, value_enum, default_value = "on")]
    pub denoise: crate::settings::Switch,
}

#[derive(Args, Debug)]
pub struct PreviewArgs {
    /// A glTF written by `lightbake bake`.
    pub gltf: PathBuf,
    /// Output PNG.
    #[arg(short, long, default_value = "preview.png")]
    pub out: PathBuf,
    /// A glTF camera by name or index, or `auto` to frame the scene's bounds.
    #[arg(long, default_value = "auto")]
    pub camera: crate::preview::CameraChoice,
    /// Image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "960x540", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Exposure in EV (display = sRGB(clamp(value·2^EV))), or `auto` (99th percentile → white).
    #[arg(long, default_value = "auto")]
    pub exposure: crate::preview::Exposure,
    /// What to show: lit (ρ·E/π), irradiance, direct, indirect, atlas (the pages, chart outlines) or checker (texel density).
    #[arg(long, value_enum, default_value_t = crate::preview::View::Lit)]
    pub view: crate::preview::View,
}

pub(super) fn parse_size(s: &str) -> std::result::Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{s:?} is not WIDTHxHEIGHT"))?;
    let p = |v: &str| v.trim().parse::<u32>().map_err(|_| format!("{v:?} is not a size"));
    Ok((p(w)?, p(h)?))
}

#[derive(Args, Debug)]
pub struct DiffArgs {
    /// The reference: an EXR file or a bake directory.
    pub a: PathBuf,
    /// The candidate: an EXR file or a bake directory.
    pub b: PathBuf,
    /// Tolerance per channel: a texel drifts when |a − b| > abs + rel·|a|.
    #[arg(long, default_value = "rel=0.001,abs=0.001")]
    pub tolerance: crate::diff::Tolerance,
    /// Write a heatmap of the differences (one PNG per page: `NAME-<page>.png` when several).
    #[arg(long)]
    pub heatmap: Option<PathBuf>,
    /// Print the metrics as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct CheckArgs {
    /// A bake directory (holding bake.json).
    pub dir: PathBuf,
    /// The scene to check against (default: the one bake.json names).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Bake again into a temporary directory and diff the result against DIR.
    #[arg(long)]
    pub rebake: bool,
    /// Tolerance for --rebake, as for `diff`.
    #[arg(long, default_value = "rel=0.001,abs=0.001")]
    pub tolerance: crate::diff::Tolerance,
    /// glTF scene index the bake should use.
    #[arg(long)]
    pub scene_index: Option<usize>,
    /// The bake settings to check against: pass the flags the bake used.
    #[command(flatten)]
    pub quality: QualityArgs,
    /// As for `bake`.
    #[command(flatten)]
    pub files: FileArgs,
    /// Where --rebake bakes (default: the backend bake.json records, so a CPU bake is
    /// re-checked on the CPU byte for byte).
    #[arg(long, value_enum)]
    pub backend: Option<Backend>,
}

/// The lightmap files a bake writes.
#[derive(Args, Debug, Default)]
pub struct FileArgs {
    /// Lightmap files: `exr` (irradiance in lux), `ktx2` (E/π, for Bevy), or `exr,ktx2`.
    #[arg(long, default_value = "exr")]
    pub format: crate::settings::Formats,
    /// KTX2 texels: `rgb9e5` (shared exponent) or `bc6h` (block-compressed, lossy).
    #[arg(long, value_enum, default_value = "rgb9e5")]
    pub ktx2_codec: crate::settings::Ktx2Codec,
    /// Write 32-bit float EXRs instead of half floats.
    #[arg(long)]
    pub exr_float: bool,
}

impl QualityArgs {
    pub fn settings(&self, scene_index: Option<usize>, files: &FileArgs) -> BakeSettings {
        let (method, samples, rsm_size) = self.quality.preset();
        BakeSettings {
            resolution: self.resolution,
            texel_density: self.texel_density,
            padding: self.padding,
            min_chart_texels: self.min_chart_texels,
            uv: self.uv,
            supersample: self.supersample,
            footprint: self.footprint == crate::settings::Switch::On,
            samples: self.samples.unwrap_or(samples),
            rsm_size: self.rsm_size.unwrap_or(rsm_size),
            sample_radius: self.sample_radius,
            method: self.method.unwrap_or(method),
            seed: self.seed,
            exr_float: files.exr_float,
            formats: files.format,
            ktx2_codec: files.ktx2_codec,
            scene_index,
            quality: self.quality,
            target_error: self.target_error,
            bounces: self.bounces,
            bounce_rays: self.bounce_rays,
            bounce_layers: self.bounce_layers,
            denoise: self.denoise == crate::settings::Switch::On,
            bicubic: self.bicubic,
            stitch: self.stitch != crate::settings::StitchMode::Off,
            stitch_across: self.stitch == crate::settings::StitchMode::Across,
            light_budget: self.light_budget == crate::settings::Switch::On,
        }
    }

    pub fn install_threads(&self) -> Result<()> {
        install_threads(self.threads)
    }
}

/// `--threads N`: the worker pool's size.
pub fn install_threads(threads: Option<usize>) -> Result<()> {
    if let Some(n) = threads {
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
