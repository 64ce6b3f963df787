//! A shard directory: `shard.json`, its part of bake.json (settings, input hashes, its range
//! and the whole cut, the shared passes' cache key and source, timings), and `lighting.bin`,
//! its texel samples' light ([`Lit`], CBOR-encoded, its SHA-256 in
//! shard.json). Written through a staging directory like a bake, so a failed shard leaves the
//! previous one in place.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::Lit;
use super::partition::Partition;
use super::{ShardOutput, ShardSpec};
use crate::Tool;
use crate::backend::Stage;
use crate::error::{BakeError, Result};
use crate::gpu::AdapterSummary;
use crate::scene::{SourceFile, sha256_hex};
use crate::settings::{BakeSettings, Hardware};

pub const MANIFEST: &str = "shard.json";
pub const LIGHTING: &str = "lighting.bin";

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ShardManifest {
    pub tool: Tool,
    pub settings: BakeSettings,
    /// The scene as bake.json names it (a path, or the built-in scene's name).
    pub scene: String,
    pub inputs: Vec<SourceFile>,
    pub shard: ShardSpec,
    pub texels: Range<usize>,
    pub samples: Range<usize>,
    /// This shard's estimated cost and its share of the whole.
    pub estimated_cost: f64,
    pub share: f64,
    pub partition: Partition,
    pub shared: SharedRecord,
    pub backend: BTreeMap<Stage, Hardware>,
    pub adapter: Option<AdapterSummary>,
    pub gather_samples: u64,
    pub lighting: LightingFile,
    pub timings_ms: BTreeMap<String, f64>,
    pub warnings: Vec<String>,
}

/// Where the shared passes came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SharedRecord {
    pub key: String,
    /// `computed` here, or `cache` (read from `--cache`).
    pub source: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LightingFile {
    pub file: String,
    pub bytes: u64,
    pub sha256: String,
}

/// Writes `shard` into `dir`, replacing it only on success.
pub fn write(shard: &ShardOutput, settings: &BakeSettings, dir: &Path) -> Result<()> {
    let staging = crate::output::staging::Staging::new(dir)?;
    let bytes = crate::encoding::encode(&shard.lit)?;
    let lighting = staging.path(LIGHTING);
    std::fs::write(&lighting, &bytes).map_err(|e| BakeError::output(&lighting, e))?;
    let (share, _, _) = shard.partition.shares(shard.spec);
    let manifest = ShardManifest {
        tool: Tool::this(),
        settings: settings.clone(),
        scene: shard.scene.clone(),
        inputs: shard.inputs.clone(),
        shard: shard.spec,
        texels: shard.texels.clone(),
        samples: shard.samples.clone(),
        estimated_cost: shard.partition.costs[shard.spec.index as usize],
        share,
        partition: shard.partition.clone(),
        shared: SharedRecord {
            key: shard.cache_key.clone(),
            source: if shard.from_cache { "cache" } else { "computed" }.into(),
        },
        backend: shard.lit.stages.iter().copied().collect(),
        adapter: shard.adapter.clone(),
        gather_samples: shard.lit.gather_samples,
        lighting: LightingFile {
            file: LIGHTING.into(),
            bytes: bytes.len() as u64,
            sha256: sha256_hex(&bytes),
        },
        timings_ms: shard
            .timings
            .iter()
            .map(|(k, v)| (k.name().to_string(), v * 1e3))
            .collect(),
        warnings: shard.warnings.clone(),
    };
    let json = serde_json::to_string_pretty(&manifest).map_err(|e| BakeError::Internal(e.to_string()))?;
    let path = staging.path(MANIFEST);
    std::fs::write(&path, json).map_err(|e| BakeError::output(&path, e))?;
    staging.commit()
}

/// Reads the shard directory `dir`: its manifest, and its lighting checked against the hash
/// and the sample range the manifest records.
pub fn read(dir: &Path) -> Result<(ShardManifest, Lit)> {
    let path = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        BakeError::input(
            dir,
            match e.kind() {
                std::io::ErrorKind::NotFound => format!("not a shard directory (no {MANIFEST})"),
                _ => format!("cannot read {MANIFEST}: {e}"),
            },
        )
    })?;
    let manifest: ShardManifest =
        serde_json::from_str(&text).map_err(|e| BakeError::input(&path, format!("not a shard manifest: {e}")))?;
    let lighting = dir.join(&manifest.lighting.file);
    let bytes = std::fs::read(&lighting).map_err(|e| BakeError::input(&lighting, format!("cannot read: {e}")))?;
    if sha256_hex(&bytes) != manifest.lighting.sha256 {
        return Err(BakeError::input(
            &lighting,
            format!("damaged: its SHA-256 is not the one {MANIFEST} records"),
        ));
    }
    let lit: Lit = crate::encoding::decode(&bytes).map_err(|e| BakeError::input(&lighting, format!("damaged: {e}")))?;
    if lit.sample_count() != manifest.samples.len() {
        return Err(BakeError::input(
            &lighting,
            format!(
                "holds {} samples, {MANIFEST} says {}",
                lit.sample_count(),
                manifest.samples.len()
            ),
        ));
    }
    Ok((manifest, lit))
}
