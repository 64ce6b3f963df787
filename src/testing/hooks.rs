//! Environment hooks the tests set on the binary they run, compiled only with the `testing`
//! feature, so a release build reads none of them.

/// `LIGHTBAKE_SOFTWARE_GPU=1`: `--backend auto` takes a software adapter (lavapipe), which it
/// otherwise passes over, so the fallback paths run where only lavapipe is installed.
pub fn software_gpu_allowed() -> bool {
    std::env::var_os("LIGHTBAKE_SOFTWARE_GPU").is_some()
}

/// `LIGHTBAKE_GPU_FAULT=<label>`: every GPU submission with that label gets an invalid
/// command, so the real validation-error path runs.
pub fn gpu_fault(label: &str) -> bool {
    std::env::var("LIGHTBAKE_GPU_FAULT").is_ok_and(|f| f == label)
}
