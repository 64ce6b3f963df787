//! bake.json: what was baked, from what, how, and what came out. `Manifest` is its one schema:
//! `bake` writes it, `check` reads it back to tell whether a bake is stale, and CI diffs its
//! statistics.

use std::collections::BTreeMap;
use std::path::Path;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::exr::Storage;
use super::gltf::PageRef;
use crate::backend::Stage;
use crate::bake::Baked;
use crate::error::{BakeError, Result};
use crate::gpu::AdapterSummary;
use crate::light::Light;
use crate::quality::{LightPlan, ScenePlan};
use crate::scene::SourceFile;
use crate::settings::{BakeSettings, Hardware};
use crate::source::{Numbering, SourceId};
use crate::unwrap::Atlas;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Manifest {
    pub tool: Tool,
    pub settings: BakeSettings,
    pub seed: u64,
    pub scene: SceneSummary,
    /// The scene file and every buffer and image it references, with their SHA-256.
    pub inputs: Vec<SourceFile>,
    pub atlas: Atlas,
    pub instances: Vec<InstanceSummary>,
    /// Where each stage ran.
    pub backend: BTreeMap<Stage, Hardware>,
    pub adapter: Option<AdapterSummary>,
    pub gpu_fallback: Option<String>,
    /// Why `--backend auto` baked on the CPU (no GPU, or only a software one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub backend_choice: Option<String>,
    /// The CPU lanes the gather ran on (`lanes::kind`): `avx2+fma` rounds its multiply-adds
    /// once, so its lightmaps differ from `avx`'s and `sse2`'s in the last bits.
    #[serde(default)]
    pub cpu_lanes: String,
    /// `--quality auto`'s plans; absent otherwise.
    pub auto: Option<AutoSummary>,
    /// Bounces after the first: the count, each one's flux and the bound on what was left out.
    pub bounces: Option<crate::bounce::BounceReport>,
    /// The denoiser's run; absent with `--denoise off`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub denoise: Option<crate::denoise::DenoiseReport>,
    /// Seam stitching: edges, samples, the two sides' relative difference before and after.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seams: Option<crate::seams::SeamReport>,
    pub timings_ms: BTreeMap<String, f64>,
    pub texels: TexelSummary,
    pub lights: Vec<LightSummary>,
    pub emitters: Vec<EmitterSummary>,
    pub emitter_virtual_lights: usize,
    pub channels: ChannelSummary,
    pub pages: Vec<PageSummary>,
    pub outputs: Vec<OutputFile>,
    /// The estimate `--max-memory` is held to and the peak the process measured.
    #[serde(default)]
    pub memory: Option<MemorySummary>,
    pub warnings: Vec<String>,
}

pub use crate::Tool;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SceneSummary {
    /// The scene file, or the built-in scene's name (`DEFAULT_SCENE_NAME`).
    pub path: String,
    pub stem: String,
    pub instances: usize,
    pub triangles: usize,
    pub lights: usize,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct InstanceSummary {
    pub node: usize,
    pub name: String,
    pub page: u32,
    pub texels_per_metre: f32,
    pub smallest_chart_texels: f32,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AutoSummary {
    pub target_error: f32,
    pub scene: Option<ScenePlan>,
    pub lights: Vec<LightPlan>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TexelSummary {
    pub covered: usize,
    pub samples: usize,
    pub conflicts: u32,
    pub supersample: u32,
    pub gather_samples: u64,
    /// Page texels whose light was negative or not finite after every pass and was set to
    /// zero (`post::clamp_to_valid`); the seams' bounded solve counts its own in `seams`.
    #[serde(default)]
    pub clamped: usize,
}

/// The memory estimate, part by part, and the measured peak.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MemorySummary {
    pub estimate_bytes: u64,
    pub estimate: crate::memory::Estimate,
    /// The process's peak resident memory when the outputs were written (`None` where the
    /// OS does not say). It includes loading the scene and any GPU driver.
    pub peak_bytes: Option<u64>,
    /// Peak bytes per covered texel sample.
    pub peak_bytes_per_sample: Option<f64>,
}

/// Min, mean and max of an RGB quantity; `None` over no values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub min: [f32; 3],
    pub mean: [f64; 3],
    pub max: [f32; 3],
}

impl Stats {
    pub fn of(values: impl Iterator<Item = Vec3>) -> Option<Stats> {
        let (mut lo, mut hi, mut sum, mut n) = (
            Vec3::splat(f32::INFINITY),
            Vec3::splat(f32::NEG_INFINITY),
            [0.0f64; 3],
            0u64,
        );
        for v in values {
            lo = lo.min(v);
            hi = hi.max(v);
            for k in 0..3 {
                sum[k] += v[k] as f64;
            }
            n += 1;
        }
        (n > 0).then(|| Stats {
            min: lo.to_array(),
            mean: sum.map(|s| s / n as f64),
            max: hi.to_array(),
        })
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DirectSummary {
    pub samples_lit: usize,
    pub irradiance_lux: Option<Stats>,
    /// What the source cost (`direct::budget`): receiving faces at which the direct pass
    /// evaluated it.
    #[serde(default)]
    pub terms: u64,
    /// Terms it took at the path vertices of emissive surfaces' own texels.
    #[serde(default)]
    pub vertex_terms: u64,
    /// The noise floor below which its terms were picked by roulette, in lux (0: every term).
    #[serde(default)]
    pub floor_lux: f32,
}

impl DirectSummary {
    fn of(direct: &[Vec3], cost: &crate::bake::SourceCost, i: usize) -> Self {
        DirectSummary {
            samples_lit: direct.iter().filter(|e| e.max_element() > 0.0).count(),
            irradiance_lux: Stats::of(direct.iter().copied()),
            terms: cost.direct_terms.get(i).copied().unwrap_or(0),
            vertex_terms: cost.vertex_terms.get(i).copied().unwrap_or(0),
            floor_lux: cost.floors.get(i).copied().unwrap_or(0.0),
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RsmSummary {
    pub faces: usize,
    pub faces_with_flux: usize,
    pub size: Option<u32>,
    pub pixels_on_geometry: usize,
    pub landed_flux_lm: [f32; 3],
    pub reflected_flux_lm: [f32; 3],
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LightSummary {
    pub index: usize,
    pub light: Light,
    pub skipped: bool,
    pub direct: DirectSummary,
    pub rsm: Option<RsmSummary>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EmitterSummary {
    pub name: String,
    pub area: f32,
    pub two_sided: bool,
    pub radiance: [f32; 3],
    pub flux_lm: [f32; 3],
    pub direct: DirectSummary,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ChannelSummary {
    pub combined: Option<Stats>,
    pub direct: Option<Stats>,
    pub indirect: Option<Stats>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PageSummary {
    /// Irradiance E in lux, by channel (`--format exr`).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub exr: Option<String>,
    pub exr_storage: Storage,
    /// E/π of the combined light, Bevy's lightmap unit (`--format ktx2`).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub ktx2: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub ktx2_codec: Option<crate::settings::Ktx2Codec>,
    pub png: String,
    pub png_intensity: f32,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OutputFile {
    pub path: String,
    pub sha256: String,
}

impl Manifest {
    /// The manifest of `baked`, whose files `outputs` (path, SHA-256) and pages were written.
    pub fn build(baked: &Baked, settings: &BakeSettings, outputs: &[(String, String)], pages: &[PageRef]) -> Self {
        let numbering = Numbering::of(&baked.scene);
        let covered = || {
            baked.pages.iter().flat_map(|p| {
                (0..p.coverage.len())
                    .filter(move |&i| p.coverage[i] > 0.0)
                    .map(move |i| (p, i))
            })
        };
        let lights = baked
            .scene
            .lights
            .iter()
            .enumerate()
            .map(|(l, light)| {
                let rsm = baked.rsms.iter().find(|r| r.light == SourceId::Punctual(l));
                LightSummary {
                    index: l,
                    light: light.clone(),
                    skipped: light.is_black(),
                    direct: DirectSummary::of(&baked.direct_per_light[l], &baked.cost, l),
                    rsm: rsm.map(|r| RsmSummary {
                        faces: r.faces.len(),
                        faces_with_flux: r.faces.iter().filter(|f| f.has_flux()).count(),
                        size: r.faces.first().map(|f| f.face.size),
                        pixels_on_geometry: r
                            .faces
                            .iter()
                            .map(|f| f.pixels.iter().filter(|p| !p.is_empty()).count())
                            .sum(),
                        landed_flux_lm: r.landed_flux().to_array(),
                        reflected_flux_lm: r.reflected_flux().to_array(),
                    }),
                }
            })
            .collect();
        let emitters = baked
            .scene
            .emitters
            .iter()
            .enumerate()
            .map(|(e, em)| {
                let i = numbering.direct_index(SourceId::Emitter(e)).expect("a direct source");
                let radiance = baked.scene.materials[em.material as usize].emissive;
                EmitterSummary {
                    name: em.name.clone(),
                    area: em.area,
                    two_sided: em.two_sided,
                    radiance: radiance.to_array(),
                    flux_lm: em.flux(radiance).to_array(),
                    direct: DirectSummary::of(&baked.direct_per_light[i], &baked.cost, i),
                }
            })
            .collect();
        let atlas = &baked.atlas;
        Manifest {
            tool: Tool::this(),
            settings: settings.clone(),
            seed: settings.seed,
            scene: SceneSummary {
                path: baked.scene.path.display().to_string(),
                stem: baked.scene.stem.clone(),
                instances: baked.scene.instances.len(),
                triangles: baked.scene.triangle_count(),
                lights: baked.scene.lights.len(),
            },
            inputs: baked.scene.sources.clone(),
            atlas: atlas.clone(),
            instances: baked
                .scene
                .instances
                .iter()
                .zip(&atlas.instances)
                .enumerate()
                .map(|(i, (inst, ia))| InstanceSummary {
                    node: inst.node,
                    name: inst.node_name.clone(),
                    page: ia.page,
                    texels_per_metre: atlas.texels_per_metre * ia.density_scale,
                    smallest_chart_texels: crate::unwrap::generate::smallest_chart_texels(atlas, i),
                })
                .collect(),
            backend: baked.backends.stages.iter().copied().collect(),
            adapter: baked.backends.adapter.clone(),
            gpu_fallback: baked.backends.fallback.clone(),
            backend_choice: baked.backends.choice.clone(),
            cpu_lanes: crate::lanes::kind().to_string(),
            auto: (!baked.plans.is_empty()).then(|| AutoSummary {
                target_error: settings.target_error,
                scene: baked.scene_plan.clone(),
                lights: baked.plans.clone(),
            }),
            bounces: baked.bounces.clone(),
            denoise: baked.denoised.clone(),
            seams: baked.seams.clone(),
            timings_ms: baked
                .timings
                .iter()
                .map(|(k, v)| (k.name().to_string(), v * 1e3))
                .collect(),
            texels: TexelSummary {
                clamped: baked.clamped,
                covered: baked.texels.texel_count(),
                samples: baked.texels.sample_count(),
                conflicts: baked.texels.conflicts,
                supersample: settings.supersample,
                gather_samples: baked.gather_samples,
            },
            lights,
            emitters,
            emitter_virtual_lights: baked
                .rsms
                .iter()
                .filter(|r| matches!(r.light, SourceId::Virtual(_)))
                .count(),
            channels: ChannelSummary {
                combined: Stats::of(covered().map(|(p, i)| p.combined(i))),
                direct: Stats::of(covered().map(|(p, i)| p.direct[i])),
                indirect: Stats::of(covered().map(|(p, i)| p.indirect[i])),
            },
            pages: pages
                .iter()
                .zip(&baked.storage)
                .map(|(p, s)| PageSummary {
                    exr: p.exr.clone(),
                    exr_storage: s.clone(),
                    ktx2: p.ktx2.clone(),
                    ktx2_codec: p.ktx2.as_ref().map(|_| settings.ktx2_codec),
                    png: p.png.clone(),
                    png_intensity: p.intensity,
                })
                .collect(),
            outputs: outputs
                .iter()
                .map(|(path, sha256)| OutputFile {
                    path: path.clone(),
                    sha256: sha256.clone(),
                })
                .collect(),
            memory: Some({
                let peak = crate::memory::peak_resident();
                MemorySummary {
                    estimate_bytes: baked.memory.total(),
                    estimate: baked.memory,
                    peak_bytes: peak,
                    peak_bytes_per_sample: peak.map(|p| p as f64 / baked.texels.sample_count().max(1) as f64),
                }
            }),
            warnings: baked.warnings.clone(),
        }
    }

    /// `dir/bake.json`.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join("bake.json");
        let bytes = std::fs::read(&path).map_err(|e| BakeError::input(&path, format!("cannot read: {e}")))?;
        serde_json::from_slice(&bytes).map_err(|e| BakeError::input(&path, format!("malformed manifest: {e}")))
    }

    /// The hardware the bake ran on: the GPU when any stage ran there.
    pub fn ran_on_gpu(&self) -> bool {
        self.backend.values().any(|h| *h == Hardware::Gpu)
    }
}
