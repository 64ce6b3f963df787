//! `lightbake check DIR`: is a bake stale? Without baking, compares DIR/bake.json with the
//! present inputs: the SHA-256 of the scene file and of every buffer and image it references,
//! the settings a bake would use now, and the tool version. `--rebake` (in the CLI) bakes again
//! into a temporary directory and diffs the result against DIR.

use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::error::{BakeError, Result};
use crate::scene::{self, Scene};
use crate::settings::BakeSettings;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct CheckReport {
    /// Why the bake is stale; empty when up to date.
    pub changes: Vec<String>,
}

impl CheckReport {
    pub fn up_to_date(&self) -> bool {
        self.changes.is_empty()
    }
}

pub fn read_manifest(dir: &Path) -> Result<Value> {
    let path = dir.join("bake.json");
    let bytes = std::fs::read(&path).map_err(|e| BakeError::input(&path, format!("cannot read: {e}")))?;
    serde_json::from_slice(&bytes).map_err(|e| BakeError::input(&path, format!("malformed manifest: {e}")))
}

/// The scene a manifest was baked from, unless `scene` overrides it. The built-in scene is
/// recorded by its name alone.
pub fn scene_of(manifest: &Value, scene_override: Option<&Path>) -> Result<Option<PathBuf>> {
    if let Some(p) = scene_override {
        return Ok(Some(p.to_path_buf()));
    }
    let recorded = manifest["scene"]["path"].as_str().unwrap_or("");
    if recorded == crate::DEFAULT_SCENE_NAME {
        return Ok(None);
    }
    Ok(Some(PathBuf::from(recorded)))
}

pub fn load(scene_path: Option<&Path>, scene_index: Option<usize>) -> Result<Scene> {
    match scene_path {
        Some(p) => scene::load(p, scene_index),
        None => scene::load_slice(Path::new(crate::DEFAULT_SCENE_NAME), crate::DEFAULT_SCENE, scene_index),
    }
}

/// Compares the manifest with `scene` and `settings`.
pub fn check(manifest: &Value, scene: &Scene, settings: &BakeSettings) -> CheckReport {
    let mut changes = Vec::new();
    let version = manifest["tool"]["version"].as_str().unwrap_or("?");
    if version != env!("CARGO_PKG_VERSION") {
        changes.push(format!(
            "tool version: baked with {version}, this is {}",
            env!("CARGO_PKG_VERSION")
        ));
    }
    let baked: Vec<(String, String, String)> = manifest["inputs"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|i| {
            let s = |k: &str| i[k].as_str().unwrap_or("").to_string();
            (s("role"), s("path"), s("sha256"))
        })
        .collect();
    for src in &scene.sources {
        match baked.iter().find(|(role, _, _)| *role == src.role) {
            None => changes.push(format!("{} {} is new", src.role, src.path)),
            Some((_, _, hash)) if *hash != src.sha256 => changes.push(format!("{} {} changed", src.role, src.path)),
            _ => {}
        }
    }
    for (role, path, _) in &baked {
        if !scene.sources.iter().any(|s| s.role == *role) {
            changes.push(format!("{role} {path} is gone"));
        }
    }
    let now = serde_json::to_value(settings).unwrap_or(Value::Null);
    let then = &manifest["settings"];
    if let Some(fields) = now.as_object() {
        for (k, v) in fields {
            if then.get(k) != Some(v) {
                changes.push(format!(
                    "setting {k}: baked with {}, now {v}",
                    then.get(k).unwrap_or(&Value::Null)
                ));
            }
        }
    }
    CheckReport { changes }
}

/// The backend a bake ran on, from its manifest: `gpu` when any stage ran there (older
/// manifests, and CPU bakes, give `cpu`).
pub fn backend_of(manifest: &Value) -> crate::settings::Backend {
    let on_gpu = manifest["backend"]
        .as_object()
        .is_some_and(|m| m.values().any(|v| v == "gpu"));
    if on_gpu {
        crate::settings::Backend::Auto
    } else {
        crate::settings::Backend::Cpu
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::Backend;

    #[test]
    fn rebake_backend_follows_the_manifest() {
        let gpu = serde_json::json!({"backend": {"direct": "gpu", "rsm": "gpu", "gather": "cpu"}});
        let cpu = serde_json::json!({"backend": {"direct": "cpu", "rsm": "cpu", "gather": "cpu"}});
        assert_eq!(backend_of(&gpu), Backend::Auto);
        assert_eq!(backend_of(&cpu), Backend::Cpu);
        assert_eq!(backend_of(&serde_json::json!({})), Backend::Cpu);
    }
}
