//! lightbake: a headless lightmap baker. glTF in; EXR lightmaps, a patched glTF and a manifest
//! out.
//!
//! # The passes
//! [`bake::run`] runs them in this order (a whole bake: [`bake::bake_with`]); each reads plain
//! data from the ones before.
//!
//! 1. [`scene`]: load the glTF (meshes under their node transforms, materials, punctual lights,
//!    emissive surfaces) and build the ray-tracing [`bvh`].
//! 2. [`unwrap`]: give every mesh instance unique lightmap UVs on atlas pages.
//! 3. [`texels`]: rasterize the atlas into texel samples (position, normals, albedo);
//!    [`direct::seal`] closes the faces no light can reach.
//! 4. [`direct`]: direct irradiance from every light, with shadow rays (under
//!    `--method reference`, each texel's own part, with 7).
//! 5. [`rsm`]: a reflective shadow map per light, for the RSM estimators ([`rsm::plan`]
//!    chooses which and how large).
//! 6. [`quality`]: the noise floor, and under `--quality auto` a plan per light and for the
//!    scene that meets the target error, made from every texel's direct light.
//! 7. [`gather`]: under the RSM estimators the first bounce from the RSMs (or the path-traced
//!    reference), and under every estimator the emissive surfaces' own texels by the
//!    one-bounce reference ([`gather::emitter`]).
//! 8. [`bounce`]: the bounces in lightmap space, each read from the one before: under
//!    `lightmap`, every preset's estimator, bounces 1..N, the first read from the direct
//!    light; under the RSM estimators bounces 2..N.
//! 9. [`denoise`]: the edge-aware lightmap filter over the indirect light and area lights'
//!    direct light (`--denoise`).
//! 10. [`post`]: lay texels onto pages and dilate them into the padding.
//! 11. [`seams`]: make both sides of every smooth UV seam agree where engines sample them.
//! 12. [`output`]: write EXR and PNG pages, the patched glTF and the [`output::manifest`].
//!
//! Passes with a GPU half ([`direct`], [`rsm`], [`gather`], [`bounce`], [`denoise`]) define one
//! trait in their `mod.rs` with `cpu` and `gpu` implementations; [`backend`] runs each through one function and falls
//! back to the CPU. The GPU device and the structs shared with the WGSL shaders live in
//! [`gpu`] ([`gpu::contract`]). [`source`] numbers the light sources.
//!
//! Passes 1–6 are what every [`shard`] of a bake shares; 4 and 7 are each texel's own, so
//! `bake --shard I/N` computes them for its texels and `merge` runs 8–12 over all of them.
//! [`encoding`] stores shards and their cache.
//!
//! Around the bake: [`preview`] renders a baked glTF, [`diff`] and [`check`] compare bakes and
//! tell CI whether one is stale, [`chart`] plots estimator cost against error, [`mod@bench`] times
//! the passes. [`cli`] is the command line, a thin layer over these functions.
//!
//! The formulas are on the [`physics`] page.

pub mod backend;
pub mod bake;
pub mod bench;
pub mod blocks;
pub mod bounce;
pub mod bvh;
pub mod chart;
pub mod check;
pub mod cli;
pub mod denoise;
pub mod diff;
pub mod direct;
pub mod encoding;
pub mod error;
pub mod gather;
pub mod gpu;
pub mod lanes;
pub mod light;
pub mod memory;
pub mod output;
pub mod post;
pub mod preview;
pub mod progress;
pub mod quality;
pub mod reach;
pub mod rsm;
pub mod sampling;
pub mod scene;
pub mod seams;
pub mod settings;
pub mod shard;
pub mod source;
pub mod stats;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
pub mod texels;
pub mod timing;
pub mod unwrap;

#[doc = include_str!("physics.md")]
pub mod physics {}

pub use error::{BakeError, Result};

/// The tool that wrote a bake or a shard, as its manifest records it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tool {
    pub name: String,
    pub version: String,
}

impl Tool {
    /// This build.
    pub fn this() -> Tool {
        Tool {
            name: env!("CARGO_PKG_NAME").into(),
            version: env!("CARGO_PKG_VERSION").into(),
        }
    }
}
pub use settings::BakeSettings;

/// The built-in default scene: Bevy's Cornell box, lit by its emissive ceiling panel
/// (scenes/cornell_box_bevy/CornellBox.glb, see its ORIGIN.md).
pub const DEFAULT_SCENE: &[u8] = include_bytes!("../scenes/cornell_box_bevy/CornellBox.glb");
pub const DEFAULT_SCENE_NAME: &str = "CornellBox.glb";
