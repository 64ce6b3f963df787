//! Every bake setting in one struct. It is written into bake.json, so a bake can be repeated and
//! checked for staleness from the manifest alone.

use serde::{Deserialize, Serialize};

use crate::error::{BakeError, Result};

/// Where lightmap UVs come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum UvMode {
    /// Unwrap every mesh instance with uvunwrap.
    Generate,
    /// Use the scene's TEXCOORD_1 as it is.
    Keep,
    /// Take TEXCOORD_1 islands as charts and repack them at uniform texel density.
    Repack,
}

/// The indirect estimator.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The paper's polar sample pattern over the RSM, no visibility.
    Rsm,
    /// Every RSM pixel, no visibility: the value `rsm` converges to.
    RsmFull,
    /// RSM pixels as virtual point lights, importance-sampled by flux, with shadow rays.
    Vpl,
    /// Path-traced bounces (as many as --bounces asks): the ground truth.
    Reference,
    /// Cosine rays from every texel that read the direct-light lightmap where they land:
    /// bounce 1 as one more lightmap bounce, with exact visibility and every source at once.
    Lightmap,
    /// Cosine rays from every texel that read the RSMs where they land, as a shadow map: a hit
    /// on a pixel's surface gets its radiosity Φ_p/A_p. Exact visibility, the RSMs' resolution.
    RsmRays,
}

impl std::fmt::Display for Method {
    /// The flag's spelling (`rsm-full`).
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        use clap::ValueEnum;
        f.write_str(self.to_possible_value().expect("no variant is skipped").get_name())
    }
}

/// r_max of the polar pattern: a fixed fraction of the RSM width (the paper's locality), or
/// `cover`, which centres each face's disc on the receiver's projection clamped to the face
/// and grows it to the farthest lit pixel, so the estimator converges to `rsm-full` (no
/// locality bias) with its samples still densest where the receiver's near reflectors are.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum SampleRadius {
    /// r_max as a fraction of the RSM width.
    Fraction(f32),
    /// The disc reaches every lit pixel of the face.
    Cover(CoverTag),
}

/// The `"cover"` spelling of [`SampleRadius::Cover`] in bake.json.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CoverTag {
    Cover,
}

impl SampleRadius {
    pub const COVER: SampleRadius = SampleRadius::Cover(CoverTag::Cover);

    /// The fraction, or `None` for `cover`.
    pub fn fraction(self) -> Option<f32> {
        match self {
            SampleRadius::Fraction(f) => Some(f),
            SampleRadius::Cover(_) => None,
        }
    }
}

impl std::fmt::Display for SampleRadius {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SampleRadius::Fraction(r) => write!(f, "{r}"),
            SampleRadius::Cover(_) => write!(f, "cover"),
        }
    }
}

impl std::str::FromStr for SampleRadius {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        if s == "cover" {
            return Ok(SampleRadius::COVER);
        }
        s.parse::<f32>()
            .map(SampleRadius::Fraction)
            .map_err(|_| format!("{s:?} is neither a fraction of the RSM width nor `cover`"))
    }
}

/// How much model a bake spends: fixed presets, or `auto`, which plans every light.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Quality {
    /// `lightmap`, 32 first-bounce rays a texel sample: a quick look.
    Draft,
    /// `lightmap`, 128 first-bounce rays a texel sample.
    Medium,
    /// `lightmap`, 512 first-bounce rays a texel sample.
    High,
    /// The cheapest estimator predicted to meet `--target-error`: `lightmap` with rays from a
    /// pilot, the path-traced reference, or a plan per light (method from a leak probe, RSM
    /// size from the texel footprint, samples from a pilot).
    Auto,
}

impl Quality {
    /// The (method, samples, RSM size) a preset implies; `auto` starts from `medium`. The
    /// samples and RSM size are what `--method rsm|rsm-full|vpl` then use.
    pub fn preset(self) -> (Method, u32, u32) {
        match self {
            Quality::Draft => (Method::Lightmap, 64, 128),
            Quality::Medium | Quality::Auto => (Method::Lightmap, 400, 256),
            Quality::High => (Method::Lightmap, 4096, 512),
        }
    }
}

/// Which processor runs the RSM, direct and gather passes. Not a bake setting: the GPU matches
/// the CPU within float tolerance, so `check` does not compare it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// The GPU when an adapter is found, else the CPU (with one line saying why).
    Auto,
    /// The GPU, or exit with code 2.
    Gpu,
    /// The CPU only.
    Cpu,
}

/// How many bounces of indirect light a bake computes: a fixed count, or `auto`, which stops
/// once what the remaining bounces could add is below half the target error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Bounces {
    Fixed(u32),
    Auto(AutoTag),
}

/// The `"auto"` spelling of [`Bounces::Auto`] in bake.json.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AutoTag {
    Auto,
}

impl Bounces {
    pub const AUTO: Bounces = Bounces::Auto(AutoTag::Auto);
    /// The most bounces `auto` computes (albedo 0.95 still leaves 8% after 50).
    pub const AUTO_MAX: u32 = 64;

    pub fn fixed(self) -> Option<u32> {
        match self {
            Bounces::Fixed(n) => Some(n),
            Bounces::Auto(_) => None,
        }
    }
}

impl std::fmt::Display for Bounces {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Bounces::Fixed(n) => write!(f, "{n}"),
            Bounces::Auto(_) => f.write_str("auto"),
        }
    }
}

impl std::str::FromStr for Bounces {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        if s.eq_ignore_ascii_case("auto") {
            return Ok(Bounces::AUTO);
        }
        s.parse::<u32>()
            .map(Bounces::Fixed)
            .map_err(|_| format!("{s:?} is not a bounce count or `auto`"))
    }
}

/// Which seams `--stitch` stitches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum StitchMode {
    Off,
    /// Seams within each mesh instance.
    On,
    /// Also seams where different meshes or instances meet.
    Across,
}

/// The lightmap files a bake writes (`--format`): EXR pages of irradiance in lux, KTX2 pages of
/// E/π for engines (Bevy), or both. PNG copies are written either way.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Formats {
    pub exr: bool,
    pub ktx2: bool,
}

impl Default for Formats {
    fn default() -> Self {
        Formats { exr: true, ktx2: false }
    }
}

impl std::str::FromStr for Formats {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let mut formats = Formats {
            exr: false,
            ktx2: false,
        };
        for name in s.split(',').map(str::trim) {
            match name.to_ascii_lowercase().as_str() {
                "exr" => formats.exr = true,
                "ktx2" => formats.ktx2 = true,
                _ => return Err(format!("{name:?} is not a lightmap format (exr, ktx2 or exr,ktx2)")),
            }
        }
        Ok(formats)
    }
}

/// How KTX2 pages store their texels (`--ktx2-codec`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Ktx2Codec {
    /// E5B9G9R9_UFLOAT_PACK32, Zstandard-compressed: 9 bits of mantissa per channel.
    #[default]
    Rgb9e5,
    /// BC6H_UFLOAT_BLOCK, Zstandard-compressed: a quarter of the memory on the GPU, lossy.
    Bc6h,
}

/// A feature turned off or on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Switch {
    Off,
    On,
}

/// Where one stage of a bake ran.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Hardware {
    Cpu,
    Gpu,
}

impl std::fmt::Display for Hardware {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Hardware::Cpu => "cpu",
            Hardware::Gpu => "gpu",
        })
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BakeSettings {
    /// Atlas page size in texels (width; pages may be cropped in height when one page suffices).
    pub resolution: u32,
    /// Texels per metre; `None` derives the highest density that fits one page.
    pub texel_density: Option<f32>,
    /// Empty texels around each chart.
    pub padding: u32,
    /// Smallest chart, in texels across, before an object's density is raised.
    #[serde(default = "default_min_chart_texels")]
    pub min_chart_texels: u32,
    /// Where lightmap UVs come from.
    pub uv: UvMode,
    /// k for k×k samples per texel.
    pub supersample: u32,
    /// Direct light and the first bounce over each sample's footprint (its 2×2 strata) rather
    /// than at its centre; absent from older manifests, whose bakes read the centre.
    #[serde(default)]
    pub footprint: bool,
    /// Gather samples per texel, per RSM face.
    pub samples: u32,
    /// RSM size in pixels per side (per cube face for point lights).
    pub rsm_size: u32,
    /// r_max of the polar pattern: a fraction of the RSM width, or `cover`.
    pub sample_radius: SampleRadius,
    /// Indirect estimator.
    pub method: Method,
    /// Seed of every random number.
    pub seed: u64,
    /// Write f32 EXRs instead of half floats.
    pub exr_float: bool,
    /// The lightmap files written.
    #[serde(default)]
    pub formats: Formats,
    /// How KTX2 pages are encoded; BC6H pages are a multiple of 4 texels on each side.
    #[serde(default)]
    pub ktx2_codec: Ktx2Codec,
    /// glTF scene index; `None` is the document's default scene.
    pub scene_index: Option<usize>,
    /// The preset `samples`, `rsm_size` and `method` came from (explicit flags override it).
    #[serde(default = "default_quality")]
    pub quality: Quality,
    /// Relative error per texel that `auto` plans for.
    #[serde(default = "default_target_error")]
    pub target_error: f32,
    /// Bounces of indirect light: 1 is the RSM gather alone.
    #[serde(default = "default_bounces")]
    pub bounces: Bounces,
    /// Rays per texel sample for the second bounce (later ones take half as many, at least
    /// 16); `None` takes the preset's, scaled by each bounce's share of the light
    /// (`bounce::rays_for_share`).
    #[serde(default)]
    pub bounce_rays: Option<u32>,
    /// Write each bounce's part of the indirect light as its own EXR layer, `bounce<k>.R/G/B`.
    #[serde(default)]
    pub bounce_layers: bool,
    /// Filter the indirect layer with the edge-aware lightmap denoiser (`--denoise`).
    #[serde(default = "default_denoise")]
    pub denoise: bool,
    /// Dilate for engines that sample lightmaps bicubically (a 4×4 footprint, `--bicubic`).
    #[serde(default)]
    pub bicubic: bool,
    /// Stitch smooth UV seams (`--stitch`).
    #[serde(default = "default_denoise")]
    pub stitch: bool,
    /// Stitch seams between different meshes and instances too (`--stitch across`).
    #[serde(default)]
    pub stitch_across: bool,
    /// Budget emitters by what they add (`--light-budget`, `direct::budget`).
    #[serde(default = "default_denoise")]
    pub light_budget: bool,
}

fn default_denoise() -> bool {
    true
}

fn default_bounces() -> Bounces {
    Bounces::AUTO
}

fn default_min_chart_texels() -> u32 {
    4
}

fn default_quality() -> Quality {
    Quality::Medium
}

fn default_target_error() -> f32 {
    0.05
}

impl Default for BakeSettings {
    fn default() -> Self {
        BakeSettings {
            resolution: 512,
            texel_density: None,
            padding: 2,
            min_chart_texels: default_min_chart_texels(),
            uv: UvMode::Generate,
            supersample: 1,
            footprint: true,
            samples: 400,
            rsm_size: 256,
            sample_radius: SampleRadius::COVER,
            method: Method::Lightmap,
            seed: 0,
            exr_float: false,
            formats: Formats::default(),
            ktx2_codec: Ktx2Codec::Rgb9e5,
            scene_index: None,
            quality: Quality::Medium,
            target_error: default_target_error(),
            bounces: default_bounces(),
            bounce_rays: None,
            bounce_layers: false,
            denoise: true,
            bicubic: false,
            stitch: true,
            stitch_across: false,
            light_budget: true,
        }
    }
}

impl BakeSettings {
    /// What each page side must be a multiple of: 4 for BC6H's 4×4 blocks, else 1.
    pub fn page_multiple(&self) -> u32 {
        if self.formats.ktx2 && self.ktx2_codec == Ktx2Codec::Bc6h {
            4
        } else {
            1
        }
    }

    /// True when emitters are budgeted by what they add (`direct::budget`): by default, but for
    /// the reference, which evaluates every term as a ground truth.
    pub fn budgets_lights(&self) -> bool {
        self.light_budget && self.method != Method::Reference
    }

    /// The settings that differ between `then` and `self`, field by field: (name, then, now).
    pub fn changes_since(&self, then: &BakeSettings) -> Vec<(String, serde_json::Value, serde_json::Value)> {
        let now = serde_json::to_value(self).unwrap_or_default();
        let then = serde_json::to_value(then).unwrap_or_default();
        let mut changes = Vec::new();
        if let Some(fields) = now.as_object() {
            for (k, v) in fields {
                let was = then.get(k).cloned().unwrap_or_default();
                if &was != v {
                    changes.push((k.clone(), was, v.clone()));
                }
            }
        }
        changes
    }

    /// The seed of the second of two half-sample estimates (the denoiser's variance).
    pub fn half_seed(seed: u64) -> u64 {
        seed ^ 0x9e37_79b9_7f4a_7c15
    }

    /// Rings of dilation around each chart: the padding, and at least what an engine's filter
    /// reads past a chart's edge texel (1 for bilinear, 2 for bicubic).
    pub fn dilation(&self) -> u32 {
        self.padding.max(if self.bicubic { 2 } else { 1 })
    }

    /// Rays per texel sample for bounce `k` where it is all of a texel's light: the preset's
    /// (draft 16, medium 64, high 256) or `--bounce-rays` for the second, twice as many for the
    /// first (`--method lightmap`), half as many for each later one, at least 16.
    pub fn rays_for_bounce(&self, k: u32) -> u32 {
        let base = self.bounce_rays.unwrap_or(match self.quality {
            Quality::Draft => 16,
            Quality::Medium | Quality::Auto => 64,
            Quality::High => 256,
        });
        if k <= 1 {
            return base.saturating_mul(2);
        }
        (base >> (k - 2).min(31)).max(16.min(base))
    }

    /// Rejects settings no bake can honour, before any work starts.
    pub fn validate(&self) -> Result<()> {
        if self.bicubic && self.padding < 2 {
            return Err(BakeError::setting(format!(
                "--bicubic reads 2 texels past a chart's edge; --padding {} leaves less room between charts (use 2 or more)",
                self.padding
            )));
        }
        if self.bounces.fixed() == Some(0) || self.bounces.fixed().is_some_and(|n| n > 1024) {
            return Err(BakeError::setting(format!(
                "--bounces {} is outside 1..=1024 (or `auto`)",
                self.bounces
            )));
        }
        if self.bounce_rays == Some(0) {
            return Err(BakeError::setting("--bounce-rays must be at least 1"));
        }
        if !(8..=16384).contains(&self.resolution) {
            return Err(BakeError::setting(format!(
                "--resolution {} is outside 8..=16384",
                self.resolution
            )));
        }
        if self.padding == 0 {
            return Err(BakeError::setting(
                "--padding 0 leaves no room for dilation; bilinear filtering needs at least 1",
            ));
        }
        if 2 * self.padding + 1 >= self.resolution {
            return Err(BakeError::setting(format!(
                "--padding {} does not fit a {}-texel page",
                self.padding, self.resolution
            )));
        }
        if let Some(d) = self.texel_density
            && !(d.is_finite() && d > 0.0)
        {
            return Err(BakeError::setting(format!(
                "--texel-density {d} must be a positive number"
            )));
        }
        if !(1..=8).contains(&self.supersample) {
            return Err(BakeError::setting(format!(
                "--supersample {} is outside 1..=8",
                self.supersample
            )));
        }
        if self.samples == 0 {
            return Err(BakeError::setting("--samples must be at least 1"));
        }
        if !(4..=8192).contains(&self.rsm_size) {
            return Err(BakeError::setting(format!(
                "--rsm-size {} is outside 4..=8192",
                self.rsm_size
            )));
        }
        if !(self.target_error.is_finite() && self.target_error > 0.0 && self.target_error <= 1.0) {
            return Err(BakeError::setting(format!(
                "--target-error {} must lie in (0, 1]: a relative error per texel",
                self.target_error
            )));
        }
        if !(self.formats.exr || self.formats.ktx2) {
            return Err(BakeError::setting(
                "--format names no lightmap format (exr, ktx2 or exr,ktx2)",
            ));
        }
        if self.uv == UvMode::Keep && !self.resolution.is_multiple_of(self.page_multiple()) {
            return Err(BakeError::setting(format!(
                "--ktx2-codec bc6h needs pages a multiple of 4 texels on each side; --uv keep holds the page at --resolution {}",
                self.resolution
            )));
        }
        if let Some(r) = self.sample_radius.fraction()
            && !(r.is_finite() && r > 0.0)
        {
            return Err(BakeError::setting(format!(
                "--sample-radius {r} must be a positive fraction of the RSM width, or `cover`"
            )));
        }
        Ok(())
    }
}
