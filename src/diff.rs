//! `lightbake diff A B`: compares two EXR lightmaps, or two bake directories page by page.
//! Every channel of both files is compared, each as it is stored (`R,G,B` are read, not
//! derived from the layers): metrics are taken over the texels A covers (its `A` channel), per
//! page and per channel group (`combined` for R,G,B, then each layer prefix: `direct`,
//! `indirect`, and any later one; `A` itself as `coverage`): max abs, mean abs, RMSE, relative
//! RMSE (RMSE over the RMS of A), PSNR (against A's peak) and the share of texels over
//! tolerance. A texel is over tolerance when any channel differs by more than abs + rel·|a|.
//! Coverage that differs between A and B, a channel or a page on one side only is drift too.
//!
//! Bake directories are also compared where engines read them: the 8-bit PNG pages (decoded
//! to lux with their `intensity`; a pixel is over when it differs by more than the tolerance
//! plus half an 8-bit step), every node's TEXCOORD_1 in the patched glTF (a UV change moves
//! every texel) and every material's `MOZ_lightmap` intensity.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{BakeError, Result};
pub use crate::output::exr::Channels;
pub use crate::output::read_channels;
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
    /// Every channel group of the two files, by name (`combined`, `direct`, `indirect`,
    /// `coverage` and any other layer).
    pub groups: BTreeMap<String, GroupMetrics>,
    /// Channels present in one file only, as `name (only in PATH)`.
    pub channels_missing: Vec<String>,
    /// Channels with at least one covered texel over tolerance.
    pub channels_over: Vec<String>,
    /// Covered texels over tolerance in any group.
    pub texels_over: usize,
    pub percent_over: f64,
}

/// What else a bake directory holds that engines read, compared.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ExtraDiff {
    /// PNG pages with pixels over tolerance: (file, pixels over).
    pub png_pages_over: Vec<(String, usize)>,
    /// Nodes whose TEXCOORD_1 differ, or whose counts differ.
    pub uv_changes: Vec<String>,
    /// Materials whose `MOZ_lightmap` intensity differs.
    pub intensity_changes: Vec<String>,
}

#[derive(Clone, Debug, Serialize)]
pub struct DiffReport {
    pub tolerance: Tolerance,
    pub pages: Vec<PageDiff>,
    /// Pages present on one side only.
    pub missing: Vec<String>,
    /// PNG, lightmap UV and intensity differences (bake directories only).
    pub extra: ExtraDiff,
    pub drift: bool,
}

/// The group a channel belongs to: `R,G,B` → combined, `A` → coverage, `layer.X` → layer.
fn group_of(channel: &str) -> String {
    match channel.rsplit_once('.') {
        Some((layer, _)) => layer.to_string(),
        None if channel == "A" => "coverage".to_string(),
        None => "combined".to_string(),
    }
}

/// Metrics of one group's channels over the covered texels; also marks the texels over
/// tolerance in `over_mask`.
fn group_metrics(
    a: &[&Vec<f32>],
    b: &[&Vec<f32>],
    covered: &[usize],
    t: &Tolerance,
    over_mask: &mut [bool],
) -> GroupMetrics {
    let (mut max, mut sum_abs, mut sum_sq, mut sum_ref, mut peak, mut n_over) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64, 0);
    for (k, &i) in covered.iter().enumerate() {
        let mut texel_over = false;
        for (ca, cb) in a.iter().zip(b) {
            let (va, vb) = (ca[i], cb[i]);
            let d = (va - vb).abs() as f64;
            // NaN and ∞ that differ are differences too.
            let d = if d.is_nan() && va.to_bits() != vb.to_bits() {
                f64::INFINITY
            } else if d.is_nan() {
                0.0
            } else {
                d
            };
            max = max.max(d);
            sum_abs += d;
            sum_sq += d * d;
            sum_ref += (va as f64).powi(2);
            peak = peak.max(va.abs() as f64);
            texel_over |= d > (t.abs + t.rel * va.abs()) as f64;
        }
        n_over += texel_over as usize;
        over_mask[k] |= texel_over;
    }
    let n = (covered.len() * a.len()).max(1) as f64;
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

/// Compares two pages in memory (the layers written to the EXR).
pub fn diff_pages(name: &str, a: &Page, b: &Page, t: &Tolerance) -> Result<PageDiff> {
    diff_channels(
        name,
        &Channels::of_page(a),
        &Channels::of_page(b),
        (Path::new("A"), Path::new("B")),
        t,
    )
}

/// Compares every channel of two EXRs' contents.
pub fn diff_channels(name: &str, a: &Channels, b: &Channels, paths: (&Path, &Path), t: &Tolerance) -> Result<PageDiff> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(BakeError::setting(format!(
            "{name}: sizes differ ({}×{} vs {}×{})",
            a.width, a.height, b.width, b.height
        )));
    }
    let n = (a.width * a.height) as usize;
    let ones = vec![1.0f32; n];
    let cov_a = a.data.get("A").unwrap_or(&ones);
    let cov_b = b.data.get("A").unwrap_or(&ones);
    let covered: Vec<usize> = (0..n).filter(|&i| cov_a[i] > 0.0).collect();
    let coverage_mismatch = (0..n).filter(|&i| (cov_a[i] > 0.0) != (cov_b[i] > 0.0)).count();
    let mut channels_missing = Vec::new();
    for (mine, other, path) in [(a, b, paths.0), (b, a, paths.1)] {
        for c in mine.data.keys().filter(|c| !other.data.contains_key(*c)) {
            channels_missing.push(format!("{c} (only in {})", path.display()));
        }
    }
    let mut names: BTreeMap<String, Vec<&String>> = BTreeMap::new();
    for c in a.data.keys().filter(|c| b.data.contains_key(*c)) {
        names.entry(group_of(c)).or_default().push(c);
    }
    let mut over_mask = vec![false; covered.len()];
    let groups: BTreeMap<String, GroupMetrics> = names
        .iter()
        .map(|(g, chans)| {
            let ca: Vec<&Vec<f32>> = chans.iter().map(|c| &a.data[*c]).collect();
            let cb: Vec<&Vec<f32>> = chans.iter().map(|c| &b.data[*c]).collect();
            (g.clone(), group_metrics(&ca, &cb, &covered, t, &mut over_mask))
        })
        .collect();
    let texels_over = over_mask.iter().filter(|o| **o).count();
    let channels_over = names
        .values()
        .flatten()
        .filter(|c| {
            let (x, y) = (&a.data[**c], &b.data[**c]);
            covered.iter().any(|&i| {
                let d = (x[i] - y[i]).abs();
                d > t.abs + t.rel * x[i].abs() || (d.is_nan() && x[i].to_bits() != y[i].to_bits())
            })
        })
        .map(|c| c.to_string())
        .collect();
    let pick = |g: &str| groups.get(g).cloned().unwrap_or_default();
    Ok(PageDiff {
        name: name.to_string(),
        covered: covered.len(),
        coverage_mismatch,
        combined: pick("combined"),
        direct: pick("direct"),
        indirect: pick("indirect"),
        groups,
        channels_missing,
        channels_over,
        texels_over,
        percent_over: 100.0 * texels_over as f64 / covered.len().max(1) as f64,
    })
}

/// Lightmap pages of a bake directory, by file name: its EXRs, else its KTX2s.
fn pages_in(dir: &Path) -> Result<Vec<(String, PathBuf)>> {
    let lm = dir.join("lightmaps");
    let entries = std::fs::read_dir(&lm).map_err(|e| BakeError::input(&lm, format!("not a bake directory: {e}")))?;
    let mut out: Vec<(String, PathBuf)> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "exr" || x == "ktx2"))
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), p))
        .collect();
    if out.iter().any(|(n, _)| n.ends_with(".exr")) {
        out.retain(|(n, _)| n.ends_with(".exr"));
    }
    out.sort();
    Ok(out)
}

/// Compares `a` and `b`: two EXR files, or two bake directories.
pub fn diff(a: &Path, b: &Path, t: &Tolerance) -> Result<(DiffReport, Vec<(Page, Page)>)> {
    let mut pages = Vec::new();
    let mut loaded = Vec::new();
    let mut missing = Vec::new();
    let mut extra = ExtraDiff::default();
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
                        let (ca, cb) = (read_channels(path)?, read_channels(other)?);
                        pages.push(diff_channels(name, &ca, &cb, (a, b), t)?);
                        loaded.push((ca.to_page(path)?, cb.to_page(other)?));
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
                return Err(BakeError::input(a, "holds no lightmaps/*.exr or *.ktx2"));
            }
            extra = diff_extras(a, b, t)?;
        }
        (false, false) => {
            let name = a
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let (ca, cb) = (read_channels(a)?, read_channels(b)?);
            pages.push(diff_channels(&name, &ca, &cb, (a, b), t)?);
            loaded.push((ca.to_page(a)?, cb.to_page(b)?));
        }
        _ => {
            return Err(BakeError::setting(
                "diff compares two EXR files or two bake directories, not one of each",
            ));
        }
    }
    let drift = !missing.is_empty()
        || pages
            .iter()
            .any(|p| p.texels_over > 0 || p.coverage_mismatch > 0 || !p.channels_missing.is_empty())
        || !extra.png_pages_over.is_empty()
        || !extra.uv_changes.is_empty()
        || !extra.intensity_changes.is_empty();
    Ok((
        DiffReport {
            tolerance: *t,
            pages,
            missing,
            extra,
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
    for p in &r.pages {
        if !p.channels_over.is_empty() {
            s += &format!("{}: channels over tolerance: {}\n", p.name, p.channels_over.join(", "));
        }
        for c in &p.channels_missing {
            s += &format!("{}: channel {c}\n", p.name);
        }
        for (g, m) in p
            .groups
            .iter()
            .filter(|(g, _)| !["combined", "direct", "indirect"].contains(&g.as_str()))
        {
            if m.texels_over > 0 {
                s += &format!(
                    "{}: channel group {g}: {} texels over tolerance, max abs {:.4e}\n",
                    p.name, m.texels_over, m.max_abs
                );
            }
        }
    }
    for m in &r.missing {
        s += &format!("missing page: {m}\n");
    }
    for (png, n) in &r.extra.png_pages_over {
        s += &format!("PNG page {png}: {n} pixels over tolerance\n");
    }
    for u in &r.extra.uv_changes {
        s += &format!("lightmap UVs: {u}\n");
    }
    for i in &r.extra.intensity_changes {
        s += &format!("MOZ_lightmap intensity: {i}\n");
    }
    s += if r.drift { "drift\n" } else { "within tolerance\n" };
    s
}

/// The patched glTF at the top of a bake directory, if any.
fn gltf_in(dir: &Path) -> Result<Option<PathBuf>> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| BakeError::input(dir, format!("not a bake directory: {e}")))?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "gltf"))
        .collect();
    found.sort();
    Ok(found.into_iter().next())
}

/// `MOZ_lightmap` intensity of every material that has one, by material index.
fn intensities(doc: &serde_json::Value) -> BTreeMap<usize, f64> {
    doc["materials"]
        .as_array()
        .map(|m| {
            m.iter()
                .enumerate()
                .filter_map(|(i, m)| m["extensions"]["MOZ_lightmap"]["intensity"].as_f64().map(|v| (i, v)))
                .collect()
        })
        .unwrap_or_default()
}

/// PNG pages, lightmap UVs and intensities of two bake directories.
fn diff_extras(a: &Path, b: &Path, t: &Tolerance) -> Result<ExtraDiff> {
    let mut out = ExtraDiff::default();
    let scenes = match (gltf_in(a)?, gltf_in(b)?) {
        (Some(ga), Some(gb)) => Some((crate::scene::load(&ga, None)?, crate::scene::load(&gb, None)?)),
        (None, None) => None,
        (Some(g), None) | (None, Some(g)) => {
            out.uv_changes
                .push(format!("the patched glTF {} is on one side only", g.display()));
            None
        }
    };
    if let Some((sa, sb)) = &scenes {
        diff_gltf(sa, sb, t, &mut out);
    }
    diff_pngs(a, b, scenes.as_ref(), t, &mut out)?;
    Ok(out)
}

/// Lightmap UVs and `MOZ_lightmap` intensities of two patched glTFs.
fn diff_gltf(sa: &crate::scene::Scene, sb: &crate::scene::Scene, t: &Tolerance, out: &mut ExtraDiff) {
    let (ga, gb) = (&sa.path, &sb.path);
    let (ia, ib) = (intensities(&sa.document), intensities(&sb.document));
    for (m, va) in &ia {
        match ib.get(m) {
            Some(vb) if (va - vb).abs() <= (t.abs as f64).max(1e-7 * va.abs()) + t.rel as f64 * va.abs() => {}
            Some(vb) => out.intensity_changes.push(format!("material {m}: {va} vs {vb}")),
            None => out
                .intensity_changes
                .push(format!("material {m}: only in {}", ga.display())),
        }
    }
    for m in ib.keys().filter(|m| !ia.contains_key(m)) {
        out.intensity_changes
            .push(format!("material {m}: only in {}", gb.display()));
    }
    if sa.instances.len() != sb.instances.len() {
        out.uv_changes.push(format!(
            "{} vs {} mesh instances",
            sa.instances.len(),
            sb.instances.len()
        ));
    }
    for (x, y) in sa.instances.iter().zip(&sb.instances) {
        let (ua, ub) = (x.uv1.as_deref().unwrap_or(&[]), y.uv1.as_deref().unwrap_or(&[]));
        if ua.len() != ub.len() {
            out.uv_changes.push(format!(
                "node {} {:?}: {} vs {} TEXCOORD_1 values",
                x.node,
                x.node_name,
                ua.len(),
                ub.len()
            ));
            continue;
        }
        // Anything beyond f32 rounding of the stored UVs moves texels.
        let moved = ua
            .iter()
            .zip(ub)
            .filter(|(p, q)| (**p - **q).abs().max_element() > 1e-7)
            .count();
        if moved > 0 {
            out.uv_changes.push(format!(
                "node {} {:?}: {moved} TEXCOORD_1 values differ",
                x.node, x.node_name
            ));
        }
    }
}

/// The 8-bit PNG pages of two bake directories, decoded to lux with their intensities (1
/// without a glTF); a pixel is over tolerance beyond half an 8-bit step.
fn diff_pngs(
    a: &Path,
    b: &Path,
    scenes: Option<&(crate::scene::Scene, crate::scene::Scene)>,
    t: &Tolerance,
    out: &mut ExtraDiff,
) -> Result<()> {
    let pngs = |dir: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir.join("lightmaps"))
            .into_iter()
            .flatten()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".png"))
            .collect();
        v.sort();
        v
    };
    let intensity_of = |s: &crate::scene::Scene, png: &str| -> f64 {
        let doc = &s.document;
        let image = doc["images"].as_array().and_then(|imgs| {
            imgs.iter()
                .position(|i| i["uri"].as_str().is_some_and(|u| u.ends_with(png)))
        });
        let texture = image.and_then(|im| {
            doc["textures"]
                .as_array()
                .and_then(|ts| ts.iter().position(|t| t["source"].as_u64() == Some(im as u64)))
        });
        doc["materials"]
            .as_array()
            .and_then(|ms| {
                ms.iter().find_map(|m| {
                    let lm = &m["extensions"]["MOZ_lightmap"];
                    (lm["index"].as_u64() == texture.map(|t| t as u64))
                        .then(|| lm["intensity"].as_f64())
                        .flatten()
                })
            })
            .unwrap_or(1.0)
    };
    let (pa, pb) = (pngs(a), pngs(b));
    for name in pa.iter().filter(|n| pb.contains(n)) {
        let load = |dir: &Path| {
            let path = dir.join("lightmaps").join(name);
            image::open(&path)
                .map(|i| i.to_rgb8())
                .map_err(|e| BakeError::input(&path, format!("cannot read PNG: {e}")))
        };
        let (ka, kb) = scenes.map_or((1.0, 1.0), |(sa, sb)| (intensity_of(sa, name), intensity_of(sb, name)));
        let (x, y) = (load(a)?, load(b)?);
        if x.dimensions() != y.dimensions() {
            out.png_pages_over
                .push((name.clone(), (x.width() * x.height()) as usize));
            continue;
        }
        let lux = |v: u8, k: f64| crate::scene::texture::srgb_to_linear(v as f32 / 255.0) as f64 * k;
        let over = x
            .pixels()
            .zip(y.pixels())
            .filter(|(p, q)| {
                (0..3).any(|c| {
                    let (va, vb) = (lux(p[c], ka), lux(q[c], kb));
                    let step = 0.5 * (lux(p[c].saturating_add(1), ka) - lux(p[c], ka));
                    (va - vb).abs() > t.abs as f64 + t.rel as f64 * va.abs() + step
                })
            })
            .count();
        if over > 0 {
            out.png_pages_over.push((name.clone(), over));
        }
    }
    for n in pa
        .iter()
        .filter(|n| !pb.contains(n))
        .chain(pb.iter().filter(|n| !pa.contains(n)))
    {
        out.png_pages_over.push((format!("{n} (on one side only)"), 0));
    }
    Ok(())
}
