//! What every shard computes alike before lighting its texels; a cache entry holds one.

use crate::quality;
use crate::rsm::Rsm;
use crate::texels::Texels;
use crate::unwrap::Atlas;

/// What every shard computes the same way before lighting its texels, and a cache can hold:
/// the atlas, the texels, the RSMs and auto's plans (with, under auto, the direct light every
/// texel got, which the plans are made from).
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct Shared {
    #[serde(with = "whole_atlas")]
    pub atlas: Atlas,
    pub texels: Texels,
    pub rsms: Vec<Rsm>,
    pub plans: Vec<quality::LightPlan>,
    pub scene_plan: Option<quality::ScenePlan>,
    /// Under a fixed preset, the sources `quality::fixed_methods` moves to a cheaper estimator.
    #[serde(default)]
    pub methods: Vec<(crate::source::SourceId, crate::settings::Method)>,
    pub direct: Option<super::lit::DirectLight>,
    /// Emissive texel samples' paths (`gather::emitter::plan_texels`), in sample order.
    #[serde(default)]
    pub emitter_paths: Vec<crate::gather::emitter::TexelPaths>,
    pub warnings: Vec<String>,
    pub stages: Vec<(crate::backend::Stage, crate::settings::Hardware)>,
}

impl Shared {
    /// What the gathers follow: the RSMs and the plans made for them.
    pub fn planned(&self) -> quality::schedule::Planned<'_> {
        quality::schedule::Planned {
            rsms: &self.rsms,
            plans: &self.plans,
            scene_plan: self.scene_plan.as_ref(),
            methods: &self.methods,
        }
    }
}

/// The atlas with its instances and warnings, which the manifest's `Atlas` leaves out.
pub mod whole_atlas {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use crate::unwrap::{Atlas, InstanceAtlas};

    pub fn serialize<S: Serializer>(atlas: &Atlas, s: S) -> Result<S::Ok, S::Error> {
        (atlas, &atlas.instances, &atlas.warnings).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Atlas, D::Error> {
        let (mut atlas, instances, warnings) = <(Atlas, Vec<InstanceAtlas>, Vec<String>)>::deserialize(d)?;
        atlas.instances = instances;
        atlas.warnings = warnings;
        Ok(atlas)
    }
}
