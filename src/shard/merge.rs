//! `lightbake merge SHARD_DIR…`: checks that the shards belong together (one tool version, one
//! set of settings, one version of the scene, one cut into N) and that together they cover
//! every texel exactly once; `bake::merge` then runs the passes after the cut over their
//! joined lighting.
//! Any shard that is missing, given twice or foreign is an error that names it, before
//! anything is written.

use std::path::{Path, PathBuf};

use super::file::{self, ShardManifest};
use super::partition::Partition;
use super::{Lit, ShardSpec};
use crate::error::{BakeError, Result};
use crate::scene::Scene;
use crate::settings::BakeSettings;

/// A checked set of shards: the scene and settings they were baked from, their cut, and their
/// lighting in shard order (`bake::merge` finishes the bake from it).
pub struct Shards {
    pub scene: Scene,
    pub settings: BakeSettings,
    pub partition: Partition,
    pub lit: Vec<Lit>,
}

/// Reads and checks the shards in `dirs`. `scene` overrides the scene path they record.
pub fn read(dirs: &[PathBuf], scene: Option<&Path>) -> Result<Shards> {
    let Some(first_dir) = dirs.first() else {
        return Err(BakeError::setting("merge needs at least one shard directory"));
    };
    let shards = dirs
        .iter()
        .map(|d| file::read(d).map(|(m, lit)| (d.as_path(), m, lit)))
        .collect::<Result<Vec<_>>>()?;
    let first = &shards[0].1;
    for (dir, m, _) in &shards {
        belongs(dir, m, first_dir, first)?;
    }
    let count = first.shard.count as usize;
    if count == 0 {
        return Err(BakeError::input(first_dir, "a shard of 0 shards"));
    }
    let mut slots: Vec<Option<(&Path, Lit)>> = (0..count).map(|_| None).collect();
    for (dir, m, lit) in shards.iter().cloned() {
        let i = m.shard.index as usize;
        if i >= count {
            return Err(BakeError::input(
                dir,
                format!("shard {} is not one of {count}", m.shard),
            ));
        }
        if let Some((other, _)) = &slots[i] {
            return Err(BakeError::input(
                dir,
                format!("shard {} is given twice (also {})", m.shard, other.display()),
            ));
        }
        if m.texels != first.partition.ranges[i] {
            return Err(BakeError::input(
                dir,
                format!(
                    "shard {} holds texels {:?}, its cut says {:?}",
                    m.shard, m.texels, first.partition.ranges[i]
                ),
            ));
        }
        slots[i] = Some((dir, lit));
    }
    if let Some(missing) = slots.iter().position(Option::is_none) {
        let spec = ShardSpec {
            index: missing as u32,
            count: count as u32,
        };
        let given: Vec<String> = shards.iter().map(|(_, m, _)| m.shard.to_string()).collect();
        return Err(BakeError::input(
            first_dir,
            format!("shard {spec} is missing (the shards given are {})", given.join(", ")),
        ));
    }
    let contiguous = first.partition.ranges.first().is_some_and(|r| r.start == 0)
        && first.partition.ranges.windows(2).all(|w| w[0].end == w[1].start);
    if !contiguous {
        return Err(BakeError::input(
            first_dir,
            "its cut leaves texels out or lights some twice",
        ));
    }

    let settings = first.settings.clone();
    let path = scene
        .map(Path::to_path_buf)
        .or_else(|| (first.scene != crate::DEFAULT_SCENE_NAME).then(|| PathBuf::from(&first.scene)));
    let scene = crate::scene::load_scene(path.as_deref(), settings.scene_index)?;
    if scene.sources != first.inputs {
        let changed: Vec<String> = scene
            .sources
            .iter()
            .filter(|s| !first.inputs.contains(s))
            .map(|s| format!("{} {}", s.role, s.path))
            .collect();
        return Err(BakeError::input(
            &scene.path,
            format!(
                "is not the scene the shards were baked from ({} changed)",
                if changed.is_empty() {
                    "its inputs".into()
                } else {
                    changed.join(", ")
                }
            ),
        ));
    }
    Ok(Shards {
        scene,
        settings,
        partition: first.partition.clone(),
        lit: slots.into_iter().map(|s| s.expect("every slot is filled").1).collect(),
    })
}

/// Whether shard `m` (in `dir`) belongs with `first` (in `first_dir`): the same tool version,
/// settings, scene and cut.
fn belongs(dir: &Path, m: &ShardManifest, first_dir: &Path, first: &ShardManifest) -> Result<()> {
    let this = env!("CARGO_PKG_VERSION");
    if m.tool.version != this {
        return Err(BakeError::input(
            dir,
            format!("baked by lightbake {}, this is {this}", m.tool.version),
        ));
    }
    let first_name = first_dir.display();
    let changes = m.settings.changes_since(&first.settings);
    if !changes.is_empty() {
        let list: Vec<String> = changes
            .iter()
            .map(|(k, there, here)| format!("{k} {here} here, {there} there"))
            .collect();
        return Err(BakeError::input(
            dir,
            format!("baked with other settings than {first_name} ({})", list.join("; ")),
        ));
    }
    if m.scene != first.scene || m.inputs != first.inputs {
        return Err(BakeError::input(
            dir,
            format!("baked from another scene, or another version of it, than {first_name}"),
        ));
    }
    if m.shard.count != first.shard.count || m.partition.ranges != first.partition.ranges {
        return Err(BakeError::input(
            dir,
            format!(
                "cut into {} shards, {first_name} into {} (or cut otherwise)",
                m.shard.count, first.shard.count
            ),
        ));
    }
    Ok(())
}
