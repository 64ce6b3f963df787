//! `lightbake diff A B`: compares two EXR lightmaps, or two bake directories page by page.
//! Metrics are taken over the texels A covers (its `A` channel), per page and per channel group
//! (combined, direct, indirect): max abs, mean abs, RMSE, relative RMSE (RMSE over the RMS of A),
//! PSNR (against A's peak) and the share of texels over tolerance. A texel is over tolerance
//! when any channel of any group differs by more than abs + rel·|a|. Coverage that differs
//! between A and B, or a page missing on one side, is drift too.

use std::path::{Path, PathBuf};

use glam::Vec3;
use serde::Serialize;

use crate::error::{BakeError, Result};
use crate::output::exr::read_page;
use crate::post::Page;

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Tolerance {
    pub rel: f32,
    pub abs: f32,
}

impl Default for Tolerance {
    fn default() -> Self {
        Tolerance { rel: 1e-3, abs: 1e-3 }
    }
}

impl std::str::FromStr for Tolerance {
    type Err = String;

    /// `rel=R,abs=A`, either part optional.
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let mut t = Tolerance::default();
        for part in s.split(',').filter(|p| !p.is_empty()) {
            let (k, v) = part
                .split_once('=')
                .ok_or_else(|| format!("expected key=value, got {part:?}"))?;
            let v: f32 = v.parse().map_err(|_| format!("{k}: {v:?} is not a number"))?;
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{k} must be a non-negative number"));
            }
            match k {
                "rel" => t.rel = v,
                "abs" => t.abs = v,
                _ => return Err(format!("unknown tolerance {k:?} (use rel= and abs=)")),
            }
        }
        Ok(t)
    }
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct GroupMetrics {
    pub max_abs: f64,
    pub mean_abs: f64,
    pub rmse: f64,
    pub rel_rmse: f64,
    /// +∞ for identical data.
    pub psnr_db: f64,
    pub texels_over: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct PageDiff {
    pub name: String,
    pub covered: usize,
    /// Texels covered in one file but not the other.
    pub coverage_mismatch: usize,
    pub combined: GroupMetrics,
    pub direct: GroupMetrics,
    pub indirect: GroupMetrics,
    /// Covered texels over tolerance in any group.
    pub texels_over: usize,
    pub percent_over: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct DiffReport {
    pub tolerance: Tolerance,
    pub pages: Vec<PageDiff>,
    /// Pages present on one side only.
    pub missing: Vec<String>,
    pub drift: bool,
}

fn over(a: Vec3, b: Vec3, t: &Tolerance) -> bool {
    (0..3).any(|k| (a[k] - b[k]).abs() > t.abs + t.rel * a[k].abs())
}

fn group(a: &Page, b: &Page, covered: &[usize], pick: impl Fn(&Page, usize) -> Vec3, t: &Tolerance) -> GroupMetrics {
    let (mut max, mut sum_abs, mut sum_sq, mut sum_ref, mut peak, mut n_over) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64, 0);
    for &i in covered {
        let (va, vb) = (pick(a, i), pick(b, i));
        for k in 0..3 {
            let d = (va[k] - vb[k]).abs() as f64;
            max = max.max(d);
            sum_abs += d;
            sum_sq += d * d;
            sum_ref += (va[k] as f64).powi(2);
            peak = peak.max(va[k].abs() as f64);
        }
        n_over += over(va, vb, t) as usize;
    }
    let n = (covered.len() * 3).max(1) as f64;
    let rmse = (sum_sq / n).sqrt();
    let rms = (sum_ref / n).sqrt();
    GroupMetrics {
        max_abs: max,
        mean_abs: sum_abs / n,
        rmse,
        rel_rmse: if rms > 0.0 { rmse / rms } else { 0.0 },
        psnr_db: if rmse > 0.0 {
            20.0 * (peak.max(1e-30) / rmse).log10()
        } else {
            f64::INFINITY
        },
        texels_over: n_over,
    }
}

/// Compares two pages.
pub fn diff_pages(name: &str, a: &Page, b: &Page, t: &Tolerance) -> Result<PageDiff> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(BakeError::setting(format!(
            "{name}: sizes differ ({}×{} vs {}×{})",
            a.width, a.height, b.width, b.height
        )));
    }
    let covered: Vec<usize> = (0..a.coverage.len()).filter(|&i| a.coverage[i] > 0.0).collect();
    let coverage_mismatch = (0..a.coverage.len())
        .filter(|&i| (a.coverage[i] > 0.0) != (b.coverage[i] > 0.0))
        .count();
    let combined = group(a, b, &covered, |p, i| p.combined(i), t);
    let direct = group(a, b, &covered, |p, i| p.direct[i], t);
    let indirect = group(a, b, &covered, |p, i| p.indirect[i], t);
    let texels_over = covered
        .iter()
        .filter(|&&i| {
            over(a.combined(i), b.combined(i), t)
                || over(a.direct[i], b.direct[i], t)
                || over(a.indirect[i], b.indirect[i], t)
        })
        .count();
    Ok(PageDiff {
        name: name.to_string(),
        covered: covered.len(),
        coverage_mismatch,
        combined,
        direct,
        indirect,
        texels_over,
        percent_over: 100.0 * texels_over as f64 / covered.len().max(1) as f64,
    })
}

/// EXR pages of a bake directory, by file name.
fn pages_in(dir: &Path) -> Result<Vec<(String, PathBuf)>> {
    let lm = dir.join("lightmaps");
    let entries = std::fs::read_dir(&lm).map_err(|e| BakeError::input(&lm, format!("not a bake directory: {e}")))?;
    let mut out: Vec<(String, PathBuf)> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "exr"))
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), p))
        .collect();
    out.sort();
    Ok(out)
}

/// Compares `a` and `b`: two EXR files, or two bake directories.
pub fn diff(a: &Path, b: &Path, t: &Tolerance) -> Result<(DiffReport, Vec<(Page, Page)>)> {
    let mut pages = Vec::new();
    let mut loaded = Vec::new();
    let mut missing = Vec::new();
    for p in [a, b] {
        if !p.exists() {
            return Err(BakeError::input(p, "does not exist"));
        }
    }
    match (a.is_dir(), b.is_dir()) {
        (true, true) => {
            let (pa, pb) = (pages_in(a)?, pages_in(b)?);
            for (name, path) in &pa {
                match pb.iter().find(|(n, _)| n == name) {
                    Some((_, other)) => {
                        let (x, y) = (read_page(path)?, read_page(other)?);
                        pages.push(diff_pages(name, &x, &y, t)?);
                        loaded.push((x, y));
                    }
                    None => missing.push(format!("{name} (only in {})", a.display())),
                }
            }
            for (name, _) in &pb {
                if !pa.iter().any(|(n, _)| n == name) {
                    missing.push(format!("{name} (only in {})", b.display()));
                }
            }
            if pa.is_empty() {
                return Err(BakeError::input(a, "holds no lightmaps/*.exr"));
            }
        }
        (false, false) => {
            let (x, y) = (read_page(a)?, read_page(b)?);
            let name = a
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            pages.push(diff_pages(&name, &x, &y, t)?);
            loaded.push((x, y));
        }
        _ => {
            return Err(BakeError::setting(
                "diff compares two EXR files or two bake directories, not one of each",
            ));
        }
    }
    let drift = !missing.is_empty() || pages.iter().any(|p| p.texels_over > 0 || p.coverage_mismatch > 0);
    Ok((
        DiffReport {
            tolerance: *t,
            pages,
            missing,
            drift,
        },
        loaded,
    ))
}

/// A heatmap of |a − b| (combined, largest channel) over A's covered texels: black (equal) →
/// red → yellow (the page's largest difference); uncovered texels dark blue.
pub fn write_heatmap(path: &Path, a: &Page, b: &Page) -> Result<()> {
    let diffs: Vec<f32> = (0..a.coverage.len())
        .map(|i| (a.combined(i) - b.combined(i)).abs().max_element())
        .collect();
    let peak = (0..diffs.len())
        .filter(|&i| a.coverage[i] > 0.0)
        .map(|i| diffs[i])
        .fold(0.0f32, f32::max);
    let mut img = image::RgbImage::new(a.width, a.height);
    for (i, px) in img.pixels_mut().enumerate() {
        *px = if a.coverage[i] <= 0.0 {
            image::Rgb([10, 10, 40])
        } else {
            let t = if peak > 0.0 { diffs[i] / peak } else { 0.0 };
            let r = (2.0 * t).min(1.0);
            let g = (2.0 * t - 1.0).clamp(0.0, 1.0);
            image::Rgb([(r * 255.0) as u8, (g * 255.0) as u8, 0])
        };
    }
    img.save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| BakeError::output(path, format!("cannot write heatmap: {e}")))
}

/// A human-readable report.
pub fn format_report(r: &DiffReport) -> String {
    let mut s = format!("tolerance rel={} abs={}\n", r.tolerance.rel, r.tolerance.abs);
    for p in &r.pages {
        s += &format!(
            "{}: {} covered texels, {} over tolerance ({:.3}%), coverage mismatch {}\n",
            p.name, p.covered, p.texels_over, p.percent_over, p.coverage_mismatch
        );
        for (g, m) in [
            ("combined", &p.combined),
            ("direct", &p.direct),
            ("indirect", &p.indirect),
        ] {
            s += &format!(
                "  {g:<9} max abs {:.4e}  mean abs {:.4e}  RMSE {:.4e}  rel RMSE {:.4e}  PSNR {:.1} dB  over {}\n",
                m.max_abs, m.mean_abs, m.rmse, m.rel_rmse, m.psnr_db, m.texels_over
            );
        }
    }
    for m in &r.missing {
        s += &format!("missing page: {m}\n");
    }
    s += if r.drift { "drift\n" } else { "within tolerance\n" };
    s
}
