//! Light sources and how a scene numbers them.
//!
//! Three kinds of source light a bake: the scene's punctual lights (`KHR_lights_punctual`),
//! its emissive surfaces (`scene::emitter`), and the virtual point lights each emissive
//! surface is split into for the RSM passes. Direct light and `--quality auto` plans are kept
//! per *direct source* (punctual lights, then emissive surfaces); RSMs exist per punctual light
//! and per virtual light. Every source also has a `key`, its place in one flat numbering
//! (punctual lights, emissive surfaces, virtual lights), which seeds its random streams.

use serde::{Deserialize, Serialize};

use crate::scene::Scene;

/// One light source of a scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "index")]
pub enum SourceId {
    /// `Scene::lights[i]`.
    Punctual(usize),
    /// `Scene::emitters[i]`, an emissive surface.
    Emitter(usize),
    /// The i-th virtual point light over all emissive surfaces (`rsm::plan::virtual_lights`).
    Virtual(usize),
}

/// How many punctual lights and emissive surfaces a scene has: enough to number its sources.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Numbering {
    pub lights: usize,
    pub emitters: usize,
}

impl SourceId {
    /// The name a message gives a punctual light or emissive surface.
    pub fn name(self, scene: &Scene) -> String {
        match self {
            SourceId::Punctual(l) if scene.lights[l].name.is_empty() => format!("light {l}"),
            SourceId::Punctual(l) => scene.lights[l].name.clone(),
            SourceId::Emitter(e) => format!("emitter {}", scene.emitters[e].name),
            SourceId::Virtual(v) => format!("virtual light {v}"),
        }
    }
}

impl Numbering {
    pub fn of(scene: &Scene) -> Self {
        Numbering {
            lights: scene.lights.len(),
            emitters: scene.emitters.len(),
        }
    }

    /// Punctual lights, then emissive surfaces: the sources with direct light of their own.
    pub fn direct_sources(self) -> impl Iterator<Item = SourceId> {
        (0..self.lights)
            .map(SourceId::Punctual)
            .chain((0..self.emitters).map(SourceId::Emitter))
    }

    pub fn direct_count(self) -> usize {
        self.lights + self.emitters
    }

    /// The place of a direct source in `direct_sources` (per-source lists such as the direct
    /// light and auto's plans are in that order); `None` for a virtual light.
    pub fn direct_index(self, id: SourceId) -> Option<usize> {
        match id {
            SourceId::Punctual(l) => Some(l),
            SourceId::Emitter(e) => Some(self.lights + e),
            SourceId::Virtual(_) => None,
        }
    }

    /// The direct source at place `i` of `direct_sources`.
    pub fn direct_source(self, i: usize) -> SourceId {
        if i < self.lights {
            SourceId::Punctual(i)
        } else {
            SourceId::Emitter(i - self.lights)
        }
    }

    /// The flat number that keys a source's random streams.
    pub fn key(self, id: SourceId) -> u32 {
        let flat = match id {
            SourceId::Punctual(l) => l,
            SourceId::Emitter(e) => self.lights + e,
            SourceId::Virtual(v) => self.lights + self.emitters + v,
        };
        flat as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbering_is_punctual_then_emitters_then_virtual_lights() {
        let n = Numbering { lights: 2, emitters: 3 };
        let direct: Vec<SourceId> = n.direct_sources().collect();
        assert_eq!(direct.len(), n.direct_count());
        for (i, id) in direct.iter().enumerate() {
            assert_eq!(n.direct_index(*id), Some(i));
            assert_eq!(n.direct_source(i), *id);
            assert_eq!(n.key(*id), i as u32);
        }
        assert_eq!(n.key(SourceId::Virtual(0)), 5);
        assert_eq!(n.direct_index(SourceId::Virtual(4)), None);
    }
}
