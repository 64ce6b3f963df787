//! Why the GPU could not do a piece of work: one line, which the bake falls back from.

/// Why the GPU could not do a piece of work.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GpuError(pub String);

impl std::fmt::Display for GpuError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

pub type GpuResult<T> = std::result::Result<T, GpuError>;

impl GpuError {
    /// `context: error`, with wgpu's multi-line reports folded into one line.
    pub fn new(context: &str, e: impl std::fmt::Display) -> Self {
        let mut parts: Vec<String> = Vec::new();
        for line in e.to_string().lines().map(str::trim).filter(|l| !l.is_empty()) {
            let line = line.trim_start_matches("= ").to_string();
            if !parts.contains(&line) {
                parts.push(line);
            }
        }
        GpuError(format!("{context}: {}", parts.join("; ")))
    }
}
