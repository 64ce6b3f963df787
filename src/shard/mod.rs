//! Bakes larger than one machine. `bake --shard I/N` lights one of N contiguous ranges of
//! texels ([`partition`]) and writes a shard directory ([`mod@file`]); `merge` checks that a set of
//! shards comes from one scene, one set of settings and one tool version and covers every texel
//! once, then runs the passes that need every texel and writes what an unsharded bake writes,
//! byte for byte on the CPU. What every shard computes alike (atlas, texels, RSMs, auto's plans)
//! can be shared through a [`cache`] directory.
//!
//! The cut lies after the first bounce. Direct light and the RSM gather are per texel and grow
//! with texels × lights × samples, nearly the whole bake; emitters' own texels, bounces 2..N,
//! the denoiser and the seams read other texels' light, so the merge runs them, once, over the
//! joined lighting. Bounces 2..N cost texels × rays whatever the number of lights (8% of the
//! default bake), so a merge stays a fraction of the work it joins.

pub mod cache;
pub mod file;
pub mod lit;
pub mod merge;
pub mod partition;
pub mod shared;

use std::ops::Range;

use crate::gpu::AdapterSummary;
pub use lit::{DirectLight, Lit};
use partition::Partition;
pub use shared::Shared;

/// Shard `index` of `count`, counted from 0 as Kubernetes' `JOB_COMPLETION_INDEX` and Bazel's
/// `TEST_SHARD_INDEX` are.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ShardSpec {
    pub index: u32,
    pub count: u32,
}

impl std::str::FromStr for ShardSpec {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("{s:?} is not I/N (shard I of N, 0 ≤ I < N)"))?;
        let parse = |v: &str, what: &str| {
            v.trim()
                .parse::<u32>()
                .map_err(|_| format!("{s:?}: {what} {v:?} is not a whole number"))
        };
        let (index, count) = (parse(i, "shard index")?, parse(n, "shard count")?);
        if count == 0 {
            return Err(format!("{s:?}: the shard count must be at least 1"));
        }
        if index >= count {
            return Err(format!("{s:?}: shards are numbered 0 to {}", count - 1));
        }
        Ok(ShardSpec { index, count })
    }
}

impl std::fmt::Display for ShardSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What one shard computed, before it is written.
pub struct ShardOutput {
    pub spec: ShardSpec,
    /// The scene as bake.json names it, and its input files' hashes.
    pub scene: String,
    pub inputs: Vec<crate::scene::SourceFile>,
    /// The texels it lit, and their samples, as indices of the whole bake.
    pub texels: Range<usize>,
    pub samples: Range<usize>,
    /// The cut of every shard, which the merge checks against its own.
    pub partition: Partition,
    pub lit: Lit,
    /// The shared passes' cache key, and whether they were read from the cache.
    pub cache_key: String,
    pub from_cache: bool,
    pub adapter: Option<AdapterSummary>,
    pub timings: Vec<(crate::timing::Timed, f64)>,
    pub warnings: Vec<String>,
}
