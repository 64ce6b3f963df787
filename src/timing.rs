//! The passes a bake times, under the names bake.json, shard.json and `lightbake bench` print.

/// A timed pass (a lap of the bake's timer).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Timed {
    Bvh,
    GpuInit,
    Unwrap,
    Texels,
    CacheRead,
    CacheWrite,
    Direct,
    Rsm,
    Plan,
    Coarse,
    Gather,
    EmitterPilot,
    EmitterTexels,
    Reach,
    PlanFirstBounce,
    Bounce,
    Denoise,
    Seams,
    Post,
}

impl Timed {
    /// The name the manifests and `bench` print.
    pub fn name(self) -> &'static str {
        match self {
            Timed::Bvh => "bvh",
            Timed::GpuInit => "gpu-init",
            Timed::Unwrap => "unwrap",
            Timed::Texels => "texels",
            Timed::CacheRead => "cache-read",
            Timed::CacheWrite => "cache-write",
            Timed::Direct => "direct",
            Timed::Rsm => "rsm",
            Timed::Plan => "plan",
            Timed::Coarse => "coarse",
            Timed::Gather => "gather",
            Timed::EmitterPilot => "emitter-pilot",
            Timed::EmitterTexels => "emitter-texels",
            Timed::Reach => "reach",
            Timed::PlanFirstBounce => "plan-first-bounce",
            Timed::Bounce => "bounce",
            Timed::Denoise => "denoise",
            Timed::Seams => "seams",
            Timed::Post => "post",
        }
    }
}

impl std::fmt::Display for Timed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}
