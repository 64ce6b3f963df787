//! The GPU the halves of `direct`, `rsm` and `gather` run on: the device (`device`), its
//! errors (`error`), the scene and texel samples uploaded once per bake (`scene`, `texels`),
//! every struct and code shared with the shaders (`contract`), and the dispatch helpers here.
//!
//! Only the Vulkan, Metal and DX12 backends are enabled: with GL allowed, wgpu silently picks GL
//! through EGL on machines without Vulkan. Every submission runs inside error scopes and is
//! waited for, so a validation error, an out-of-memory error or a lost device turns into a
//! `GpuError` the bake can fall back from, never into a wrong image.

pub mod contract;
mod device;
mod error;
pub mod scene;
mod texels;

pub use contract::{GpuLight, GpuSample, ITERATION_LIMIT, vec4};
pub use device::{AdapterSummary, BACKENDS, GpuContext};
pub use error::{GpuError, GpuResult};
pub use texels::{GpuTexels, TILE_QUANTUM, max_samples_per_binding, quantized, window};

/// Plain-old-data helpers for the structs the shaders read.
pub fn bytes<T: bytemuck::Pod>(v: &[T]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// `(first, count)` ranges of at most `tile` items covering `0..total`.
pub fn tiles(total: usize, tile: usize) -> impl Iterator<Item = (usize, usize)> {
    let tile = tile.max(1);
    (0..total.div_ceil(tile)).map(move |k| (k * tile, tile.min(total - k * tile)))
}

/// Workgroups of `size` invocations covering `count` items.
pub fn groups(count: usize, size: usize) -> u32 {
    count.div_ceil(size) as u32
}

/// Reads back `count` irradiance values of a compute pass (rgb, with the most loop iterations
/// any invocation into the slot made in w); `None` when some came within `ITERATION_LIMIT`.
pub fn read_irradiance(gpu: &GpuContext, buffer: &wgpu::Buffer, count: usize) -> GpuResult<Option<Vec<glam::Vec3>>> {
    let raw = gpu.read(buffer, count as u64 * 16)?;
    let v: &[[f32; 4]] = bytemuck::cast_slice(&raw);
    if v.iter().any(|p| p[3] >= ITERATION_LIMIT) {
        return Ok(None);
    }
    Ok(Some(v.iter().map(|p| glam::Vec3::new(p[0], p[1], p[2])).collect()))
}

/// Mesa's window-system loaders print "error: XDG_RUNTIME_DIR is invalid or not set" to stderr
/// when a GPU is probed on a machine with no session (CI, containers, build farms). A headless
/// baker opens no window, so where the variable is missing it gets a private directory of its
/// own, and the probe stays silent. Call before any thread starts.
pub fn quiet_driver_probe() {
    let valid = std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| std::path::Path::new(&d).is_dir());
    if valid {
        return;
    }
    let dir = std::env::temp_dir().join("lightbake-runtime");
    if std::fs::create_dir_all(&dir).is_err() {
        return;
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
    }
    // SAFETY: called first thing in `cli::run`, before any thread exists to read the environment.
    unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
}
