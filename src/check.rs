//! `lightbake check DIR`: is a bake stale? Without baking, compares DIR/bake.json with the
//! present inputs: the SHA-256 of the scene file and of every buffer and image it references,
//! the settings a bake would use now, and the tool version. `rebake` bakes again into a
//! temporary directory and diffs the result against DIR.

use std::path::{Path, PathBuf};

use crate::bake::RunOptions;
use crate::diff::{DiffReport, Tolerance};
use crate::error::Result;
use crate::output::manifest::Manifest;
use crate::scene::Scene;
use crate::settings::{Backend, BakeSettings};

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

/// The scene a manifest was baked from, unless `scene` overrides it; `None` for the built-in
/// scene, which is recorded by its name alone.
pub fn scene_of(manifest: &Manifest, scene_override: Option<&Path>) -> Option<PathBuf> {
    if let Some(p) = scene_override {
        return Some(p.to_path_buf());
    }
    (manifest.scene.path != crate::DEFAULT_SCENE_NAME).then(|| PathBuf::from(&manifest.scene.path))
}

/// Compares the manifest with `scene` and `settings`.
pub fn check(manifest: &Manifest, scene: &Scene, settings: &BakeSettings) -> CheckReport {
    let mut changes = Vec::new();
    let version = &manifest.tool.version;
    if version != env!("CARGO_PKG_VERSION") {
        changes.push(format!(
            "tool version: baked with {version}, this is {}",
            env!("CARGO_PKG_VERSION")
        ));
    }
    for src in &scene.sources {
        match manifest.inputs.iter().find(|i| i.role == src.role) {
            None => changes.push(format!("{} {} is new", src.role, src.path)),
            Some(i) if i.sha256 != src.sha256 => changes.push(format!("{} {} changed", src.role, src.path)),
            _ => {}
        }
    }
    for i in &manifest.inputs {
        if !scene.sources.iter().any(|s| s.role == i.role) {
            changes.push(format!("{} {} is gone", i.role, i.path));
        }
    }
    changes.extend(
        settings
            .changes_since(&manifest.settings)
            .into_iter()
            .map(|(k, then, now)| format!("setting {k}: baked with {then}, now {now}")),
    );
    CheckReport { changes }
}

/// The backend a rebake uses unless told otherwise: `auto` when any stage of the bake ran on
/// the GPU, else the CPU, so a CPU bake is re-checked on the CPU byte for byte.
pub fn backend_of(manifest: &Manifest) -> Backend {
    if manifest.ran_on_gpu() {
        Backend::Auto
    } else {
        Backend::Cpu
    }
}

/// Bakes `scene` again into a temporary directory and diffs the result against `dir`.
pub fn rebake(
    dir: &Path,
    scene: Scene,
    settings: &BakeSettings,
    options: &RunOptions,
    tolerance: &Tolerance,
) -> Result<DiffReport> {
    let tmp = std::env::temp_dir().join(format!("lightbake-rebake-{}", std::process::id()));
    let baked = crate::bake::bake_with(scene, settings, options)?;
    crate::output::write(&baked, settings, &tmp)?;
    let result = crate::diff::diff(dir, &tmp, tolerance);
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(result?.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::Stage;
    use crate::settings::Hardware;
    use crate::testing;

    #[test]
    fn rebake_backend_follows_the_manifest() {
        let scene = testing::load_builder(&testing::point_lit_room(), "room.glb");
        let settings = testing::tiny_settings();
        let baked = testing::bake_scene(scene, &settings);
        let mut manifest = Manifest::build(&baked, &settings, &[], &[]);
        assert_eq!(backend_of(&manifest), Backend::Cpu, "a CPU bake");
        manifest.backend = [(Stage::Direct, Hardware::Gpu), (Stage::Gather, Hardware::Cpu)].into();
        assert_eq!(backend_of(&manifest), Backend::Auto);
        // The schema reads back what it writes.
        let text = serde_json::to_string(&manifest).unwrap();
        let back: Manifest = serde_json::from_str(&text).unwrap();
        assert_eq!(backend_of(&back), Backend::Auto);
        assert_eq!(back.inputs, manifest.inputs);
        manifest.backend.clear();
        assert_eq!(backend_of(&manifest), Backend::Cpu);
    }
}
