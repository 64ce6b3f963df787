//! The flux of a flat emitter's view ([physics](crate::physics), "Emissive surfaces"): one RSM
//! per emitting side, drawn from its centroid, whose pixels carry the whole surface's light
//! instead of a point's:
//!
//!   Φ_p = ρ_p · E_u(x_p) · A_p,  A_p = Δω_p·d²/|n_p·ω_p|,
//!
//! E_u the unoccluded irradiance by Lambert's formula (`direct::area::unshadowed`), exact at
//! any distance, so a surface a millimetre from the panel gets its πL and not a point light's
//! 1/d². Visibility is the centroid's: a surface the view sees is lit from the whole panel, one
//! it does not see gets nothing; in a penumbra the two errors have opposite signs. A point
//! light's view (`Point`) would over-light every surface nearer than a few panel widths of it.
//!
//! Two corrections: at grazing incidence, where the footprint spans more than the distance r_e
//! to the emitter over which E_u stays what one sample says, the footprint is integrated
//! (`Patch`); and Φ_p is multiplied by 1 − F, F the share of the reflected light that falls back
//! on the emitter (F = E_u/(π·L)).

use glam::Vec3;
use rayon::prelude::*;

use super::view::RsmFace;
use super::{RsmImage, RsmPixel};
use crate::direct::area::form_factor;
use crate::sampling::{hash4, purpose, to_unit};
use crate::scene::Scene;
use crate::scene::emitter::Emitter;

/// Rewrites the flux of `images`, drawn for a view of `em`, as Φ_p = ρ_p·E_u(x_p)·A_p, and
/// records each pixel's escape 1 − F (`RsmImage::escape`). The pixels change on the host, so
/// any device copy is dropped.
pub fn relight(scene: &Scene, em: &Emitter, images: &mut [RsmImage]) {
    let inst = &scene.instances[em.instance as usize];
    let outline = Outline::new(scene, em);
    // F by the outline where it serves (a grazing pixel's sub-rays take it many times).
    let form = |y: Vec3, n: Vec3| {
        outline
            .as_ref()
            .and_then(|o| o.form_factor(y, n))
            .or_else(|| form_factor(scene, em, y, n))
            .unwrap_or(0.0)
    };
    let emissive = scene.materials[em.material as usize].emissive;
    for (v, img) in images.iter_mut().enumerate() {
        img.on_device = None;
        let face = img.face;
        let mut escape = vec![1.0f32; img.pixels.len()];
        img.pixels
            .par_iter_mut()
            .zip(escape.par_iter_mut())
            .enumerate()
            .with_min_len(256)
            .for_each(|(k, (p, escape))| {
                // Empty pixels, back faces of single-sided surfaces and black surfaces stay dark.
                if p.is_empty() || p.flux == Vec3::ZERO {
                    return;
                }
                // The footprint is perpendicular to the ray; the surface's area is larger by 1/cos.
                // The pixel's exact ray, not the direction to its hit point: at grazing incidence
                // a rasterizer's depth error would move cos by percents.
                let (i, j) = (k as u32 % face.size, k as u32 / face.size);
                let (_, ray) = face.ray(i as f32 + 0.5, j as f32 + 0.5);
                let cos = p.normal.dot(ray).abs();
                let Some(f) = form_factor(scene, em, p.position, p.normal) else {
                    return;
                };
                let e = emissive * (std::f32::consts::PI * f);
                // Seen at grazing, the footprint stretches to √footprint/cos along the ray, but
                // E_u changes by its own size within the distance r_e to the emitter, so one
                // sample cannot stand for it: the footprint is integrated instead.
                let r_e = em.distance(inst, p.position);
                if r_e <= 0.0 {
                    // On the emitter itself: what it reflects is its own texels' (the reference's).
                    p.flux = Vec3::ZERO;
                    return;
                }
                if cos * r_e < p.footprint.sqrt() && p.solid_angle > 0.0 {
                    let patch = Patch {
                        face: &face,
                        pixel: (i, j),
                        surface: p,
                        r_e,
                    };
                    let draw = to_unit(hash4(purpose::GRAZING_FOOTPRINT, v as u32, k as u32, 0));
                    if let Some(out) = patch.escaping(draw, |y| form(y, p.normal)) {
                        // The point drawn by its share q of the escaping light W, with
                        // Φ = W/(1 − F) and escape 1 − F: `rsm` sums Φ·(1 − F) = W, and `vpl`'s
                        // shadow rays find what falls back, E[Φ·V] = Σ ρ·E_u·A·V.
                        p.flux = emissive * out.flux / out.escape;
                        *escape = out.escape;
                        p.position = out.position;
                        // The disc A_p/π (`RsmFace::disc`) is the area the light leaves from.
                        let ray = (out.position - face.origin).normalize_or_zero();
                        p.footprint = out.area * p.normal.dot(ray).abs().max(0.1);
                    } else {
                        p.flux = Vec3::ZERO;
                    }
                    return;
                }
                p.flux = p.albedo * e * (p.footprint / cos.max(1e-4));
                // F of what the surface reflects falls back on the emitter, which is opaque: it
                // reaches none of the receivers the gather serves (the emitter's own texels are
                // the reference's). In the gap between a panel and the ceiling F ≈ 1.
                *escape = (1.0 - f).clamp(0.0, 1.0);
            });
        img.escape = Some(escape);
    }
}

/// Σ luminance(Φ_p)·(1 − F_p) over `images`: the light a view sends to the receivers the
/// gather serves.
pub fn escaping_flux(images: &[RsmImage]) -> f64 {
    images
        .iter()
        .map(|img| {
            img.pixels
                .iter()
                .enumerate()
                .map(|(k, p)| crate::stats::luminance(p.flux) as f64 * img.escape(k) as f64)
                .sum::<f64>()
        })
        .sum()
}

/// A pixel seen at grazing incidence, on the plane of the surface it hit (the pixel is one patch
/// of surface, as every RSM pixel is).
struct Patch<'a> {
    face: &'a RsmFace,
    pixel: (u32, u32),
    surface: &'a RsmPixel,
    /// The distance from the pixel's hit point to the emitter: E_u changes by its own size
    /// within it.
    r_e: f32,
}

/// What a `Patch` sends to the receivers, per unit of the emitter's radiance L.
struct Escaping {
    /// Σ ρ·π·F(y)·(1 − F(y))·A_y over the footprint.
    flux: Vec3,
    /// Where it leaves from: one point y drawn by its share of it.
    position: Vec3,
    /// 1 − F at that point.
    escape: f32,
    /// The area it leaves from: W over its largest exitance W_y/A_y (points far out on the
    /// plane, where nothing is lit, add nothing).
    area: f32,
}

/// The most sub-rays a grazing pixel gets, along either of its axes and in all (1024 measured
/// the same light on the default scene's gap, 128 sent 2% less).
const SUB_RAYS: u32 = 256;

impl Patch<'_> {
    /// The pixel's ray through continuous pixel coordinates (u, v) and where it meets the plane:
    /// (point, distance, |cos| against the normal).
    fn hit(&self, u: f32, v: f32) -> Option<(Vec3, f32, f32)> {
        let (o, d) = self.face.ray(u, v);
        let n = self.surface.normal;
        let dn = d.dot(n);
        let t = (self.surface.position - o).dot(n) / dn;
        (dn != 0.0 && t > 0.0 && t.is_finite()).then(|| (o + t * d, t, dn.abs()))
    }

    /// The light the footprint sends out, Σ ρ·π·F·(1 − F)·dA over ⌈length/r_e⌉ sub-rays along
    /// each of the pixel's axes (the length between the rays through the middles of two opposite
    /// sides; one that misses the plane gives the most), with one point drawn by its share of it
    /// (`draw` in [0, 1)). `f` is F(y), the form factor from y to the emitter. `None` where
    /// nothing escapes.
    fn escaping(&self, draw: f32, f: impl Fn(Vec3) -> f32) -> Option<Escaping> {
        let (i, j) = (self.pixel.0 as f32, self.pixel.1 as f32);
        let at = |a: f32, b: f32| self.hit(i + a, j + b).map(|h| h.0);
        let length = |a: Option<Vec3>, b: Option<Vec3>| match (a, b) {
            (Some(a), Some(b)) => a.distance(b),
            _ => f32::INFINITY,
        };
        let count = |l: f32| (l / self.r_e.max(f32::MIN_POSITIVE)).ceil().clamp(1.0, SUB_RAYS as f32) as u32;
        let (mut ni, mut nj) = (
            count(length(at(0.0, 0.5), at(1.0, 0.5))),
            count(length(at(0.5, 0.0), at(0.5, 1.0))),
        );
        // The shorter axis gives way first, down to one sub-ray.
        while ni * nj > SUB_RAYS {
            if ni.min(nj) > 1 && ni <= nj || nj == 1 {
                ni /= 2
            } else {
                nj /= 2
            }
        }
        let d_omega = self.surface.solid_angle / (ni * nj) as f32;
        let (mut flux, mut peak) = (Vec3::ZERO, 0.0f32);
        let mut points: Vec<(Vec3, f32, f32)> = Vec::with_capacity((ni * nj) as usize);
        for b in 0..nj {
            for a in 0..ni {
                let (u, v) = (i + (a as f32 + 0.5) / ni as f32, j + (b as f32 + 0.5) / nj as f32);
                let Some((y, t, cos)) = self.hit(u, v) else { continue };
                let form = f(y);
                if !form.is_finite() {
                    continue;
                }
                let out = (1.0 - form).clamp(0.0, 1.0);
                // dA = Δω·t²/cos, with cos at most as grazing as one in 10⁴.
                let da = d_omega * t * t / cos.max(1e-4);
                let phi = self.surface.albedo * (std::f32::consts::PI * form * out * da);
                flux += phi;
                peak = peak.max(std::f32::consts::PI * form * out);
                points.push((y, crate::stats::luminance(phi), out));
            }
        }
        // One of the points, drawn by its share of the light: where the pixel's light leaves
        // from, for the shadow rays of `vpl` (a mean of points inside a gap and outside its rim
        // would be neither).
        let total: f32 = points.iter().map(|p| p.1).sum();
        let goal = draw * total;
        let mut sum = 0.0;
        let position = points
            .iter()
            .filter(|p| p.1 > 0.0)
            .find(|p| {
                sum += p.1;
                sum > goal
            })
            .or_else(|| points.iter().rev().find(|p| p.1 > 0.0))?;
        Some(Escaping {
            flux,
            position: position.0,
            escape: position.2,
            area: total / (crate::stats::luminance(self.surface.albedo) * peak),
        })
    }
}

/// A flat emitter's outline: the edges of its triangles that no other triangle shares, each as
/// its triangle winds it. Lambert's sum over them is the sum over the triangles (a shared edge
/// cancels), so F costs the outline's edges instead of three a triangle, wherever no triangle
/// needs clipping to the receiver's hemisphere.
struct Outline {
    edges: Vec<(Vec3, Vec3)>,
    vertices: Vec<Vec3>,
    /// The emitting side's normal (the triangles' winding).
    normal: Vec3,
    two_sided: bool,
}

impl Outline {
    /// `None` unless `em` is flat, analytic and wound one way.
    fn new(scene: &Scene, em: &Emitter) -> Option<Self> {
        if !em.is_analytic(scene) {
            return None;
        }
        let inst = &scene.instances[em.instance as usize];
        let triangles: Vec<[Vec3; 3]> = em
            .triangles
            .iter()
            .map(|&t| inst.triangle_positions(t as usize))
            .collect();
        let normal = em.mean_normal(scene).normalize_or_zero();
        let origin = triangles.first()?[0];
        let mut extent = 0.0f32;
        for [a, b, c] in &triangles {
            let n = (*b - *a).cross(*c - *a);
            if n.dot(normal) < (1.0 - 1e-4) * n.length() {
                return None;
            }
            extent = extent
                .max(a.distance(origin))
                .max(b.distance(origin))
                .max(c.distance(origin));
        }
        let mut vertices: Vec<Vec3> = Vec::new();
        let mut edges: Vec<(Vec3, Vec3)> = Vec::new();
        for [a, b, c] in &triangles {
            for (p, q) in [(*a, *b), (*b, *c), (*c, *a)] {
                if normal.dot(p - origin).abs() > 1e-5 * extent {
                    return None;
                }
                if !vertices.contains(&p) {
                    vertices.push(p);
                }
                // In order, so F's sum is the same from run to run.
                match edges.iter().position(|&(s, t)| s == q && t == p) {
                    Some(k) => {
                        edges.remove(k);
                    }
                    None => edges.push((p, q)),
                }
            }
        }
        Some(Outline {
            edges,
            vertices,
            normal,
            two_sided: em.two_sided,
        })
    }

    /// F from x (normal n), as `direct::area::form_factor` gives it; `None` where part of the
    /// emitter lies behind x's plane (its triangles need clipping).
    fn form_factor(&self, x: Vec3, n: Vec3) -> Option<f32> {
        if !self.two_sided && self.normal.dot(x - self.vertices[0]) <= 0.0 {
            return Some(0.0);
        }
        if self.vertices.iter().any(|v| n.dot(*v - x) <= 0.0) {
            return None;
        }
        let edges = self.edges.iter().map(|&(a, c)| (a - x, c - x));
        Some(crate::direct::polygon::form_factor_of_edges(edges, n))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{MeshData, SceneBuilder, load_builder};

    /// A panel of 50 triangles: F over its 20 outline edges is F over its triangles, wherever the
    /// whole panel lies in front of the receiver (and `None` where it does not).
    #[test]
    fn the_outline_gives_the_triangles_form_factor() {
        let mut b = SceneBuilder::new();
        let panel = b.material_json(serde_json::json!({
            "name": "panel", "doubleSided": false,
            "emissiveFactor": [1.0, 1.0, 1.0],
        }));
        b.object(
            "panel",
            MeshData::grid(
                Vec3::new(0.0, 1.0, 0.0),
                Vec3::new(0.5, 0.0, 0.0),
                Vec3::new(0.0, 0.0, 0.5),
                5,
            ),
            panel,
        );
        let scene = load_builder(&b, "panel.glb");
        let em = &scene.emitters[0];
        let outline = Outline::new(&scene, em).expect("a flat panel");
        assert_eq!(outline.edges.len(), 20);
        let mut checked = 0;
        for (x, n) in [
            (Vec3::new(0.1, 0.0, 0.2), Vec3::Y),
            (Vec3::new(0.9, 0.99, -0.3), Vec3::new(-1.0, 0.05, 0.0).normalize()),
            (Vec3::new(0.0, 0.998, 0.7), Vec3::new(0.0, 0.2, -1.0).normalize()),
            (Vec3::new(0.3, 1.5, 0.0), Vec3::NEG_Y),
            (Vec3::new(0.2, 0.5, 0.1), Vec3::X),
        ] {
            let triangles = form_factor(&scene, em, x, n).unwrap();
            match outline.form_factor(x, n) {
                Some(f) => {
                    assert!(
                        (f - triangles).abs() <= 1e-5 + 1e-4 * triangles,
                        "{f} against {triangles} at {x}"
                    );
                    checked += 1;
                }
                None => assert!(outline.vertices.iter().any(|v| n.dot(*v - x) <= 0.0), "{x}"),
            }
        }
        assert_eq!(checked, 4);
    }
}
