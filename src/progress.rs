//! Progress bars for the slow passes, hidden with `-q` or when stderr is not a terminal.

use indicatif::{ProgressBar, ProgressStyle};

#[derive(Clone, Copy, Debug)]
pub struct Progress {
    pub enabled: bool,
}

impl Progress {
    pub fn hidden() -> Self {
        Progress { enabled: false }
    }

    pub fn bar(&self, stage: &str, total: u64) -> ProgressBar {
        if !self.enabled {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::new(total);
        bar.set_style(
            ProgressStyle::with_template("{prefix:>10} [{bar:30}] {percent:>3}% {elapsed_precise} eta {eta}")
                .expect("static template")
                .progress_chars("=> "),
        );
        bar.set_prefix(stage.to_string());
        bar
    }
}
