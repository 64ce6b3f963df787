//! lightbake: a headless lightmap baker. glTF in; EXR lightmaps, a patched glTF and a manifest
//! out. The passes, in order: `scene` (load) → `unwrap` → `texels` → `direct` → `rsm` →
//! `gather` → `post` → `output`; `bake` runs them, `cli` is the command line on top.

pub mod backend;
pub mod bake;
pub mod bench;
pub mod bvh;
pub mod chart;
pub mod check;
pub mod cli;
pub mod diff;
pub mod direct;
pub mod error;
pub mod gather;
pub mod gpu;
pub mod light;
pub mod output;
pub mod post;
pub mod preview;
pub mod progress;
pub mod quality;
pub mod rsm;
pub mod sampling;
pub mod scene;
pub mod settings;
pub mod texels;
pub mod unwrap;

pub use error::{BakeError, Result};
pub use settings::BakeSettings;

/// The built-in default scene: Bevy's Cornell box, lit by its emissive ceiling panel
/// (scenes/cornell_box_bevy/CornellBox.glb, see its ORIGIN.md).
pub const DEFAULT_SCENE: &[u8] = include_bytes!("../scenes/cornell_box_bevy/CornellBox.glb");
pub const DEFAULT_SCENE_NAME: &str = "CornellBox.glb";
