//! The light the passes before the cut give texel samples: what a shard writes and a merge
//! joins.

use glam::Vec3;

/// Per direct source, the direct irradiance of every texel sample (punctual lights, then
/// emitters), and the variance of the emitters' part (zero without the denoiser).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct DirectLight {
    #[serde(with = "crate::encoding::pod_vecs")]
    pub per_light: Vec<Vec<Vec3>>,
    #[serde(with = "crate::encoding::pod_vec")]
    pub emitter_variance: Vec<f32>,
    /// Per sample, the back faces' part of the emitters' direct light (what the bounces read at
    /// a back-face hit; `direct::back_faces` adds the punctual lights').
    #[serde(default, with = "crate::encoding::pod_vec")]
    pub emitter_back: Vec<Vec3>,
    /// Per direct source, the receiving faces at which it was evaluated (`direct::budget`).
    #[serde(default)]
    pub terms: Vec<u64>,
    /// Per direct source, the noise floor it was budgeted under in lux (0: every term).
    #[serde(default)]
    pub floors: Vec<f32>,
}

/// The light a range of texel samples got from the passes that need no other texel: direct
/// light and the first bounce, per sample. A shard writes one; a merge joins them.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Lit {
    pub direct: DirectLight,
    #[serde(with = "crate::encoding::pod_vec")]
    pub indirect: Vec<Vec3>,
    /// The back faces' part of `indirect`, for later bounces.
    #[serde(with = "crate::encoding::pod_vec")]
    pub indirect_back: Vec<Vec3>,
    /// With the denoiser, the variance of each sample's first-bounce estimate.
    #[serde(with = "crate::encoding::pod_vec")]
    pub variance: Vec<f32>,
    pub gather_samples: u64,
    /// Per direct source, the terms its direct light took at the emissive texels' path
    /// vertices.
    #[serde(default)]
    pub vertex_terms: Vec<u64>,
    /// The reference path tracer ran, so its paths hold every bounce.
    pub path_traced: bool,
    pub stages: Vec<(crate::backend::Stage, crate::settings::Hardware)>,
    pub fallbacks: Vec<String>,
}

impl Lit {
    /// The shards' lighting, one after the other.
    pub fn join(parts: Vec<Lit>) -> Lit {
        let mut parts = parts.into_iter();
        let mut all = parts.next().expect("at least one shard");
        for p in parts {
            for (a, b) in all.direct.per_light.iter_mut().zip(p.direct.per_light) {
                a.extend(b);
            }
            all.direct.emitter_variance.extend(p.direct.emitter_variance);
            all.direct.emitter_back.extend(p.direct.emitter_back);
            for (a, b) in all.direct.terms.iter_mut().zip(p.direct.terms) {
                *a += b;
            }
            all.indirect.extend(p.indirect);
            all.indirect_back.extend(p.indirect_back);
            all.variance.extend(p.variance);
            all.gather_samples += p.gather_samples;
            for (a, b) in all.vertex_terms.iter_mut().zip(p.vertex_terms) {
                *a += b;
            }
            all.path_traced |= p.path_traced;
            for s in p.stages {
                if !all.stages.contains(&s) {
                    all.stages.push(s);
                }
            }
            all.fallbacks.extend(p.fallbacks);
        }
        all
    }

    pub fn sample_count(&self) -> usize {
        self.indirect.len()
    }
}
