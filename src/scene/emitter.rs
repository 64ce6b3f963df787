//! Emissive surfaces as area lights. A material emits radiance
//! L_e = emissiveFactor × emissiveTexture × KHR_materials_emissive_strength (nits, RGB); every
//! instance's triangles of one emissive material form one `Emitter`. Emitters are one-sided
//! (emitting on the front face) unless the material is double-sided.

use glam::{Vec2, Vec3};

use super::{Instance, Material, Scene};
use crate::light::{Light, LightKind};
use crate::sampling::r2;

#[derive(Clone, Debug)]
pub struct Emitter {
    pub instance: u32,
    pub material: u32,
    pub name: String,
    pub triangles: Vec<u32>,
    /// Cumulative triangle areas, normalised to end at 1.
    cdf: Vec<f32>,
    pub area: f32,
    /// Area-weighted centroid.
    pub centroid: Vec3,
    /// A sphere holding every triangle: its centre (the bounding box's) and radius.
    pub sphere: (Vec3, f32),
    pub two_sided: bool,
}

/// A point on an emitter.
#[derive(Clone, Copy, Debug)]
pub struct EmitterPoint {
    pub position: Vec3,
    /// Front-face (geometric) normal.
    pub normal: Vec3,
    /// Emitted radiance at the point.
    pub radiance: Vec3,
}

impl Emitter {
    /// The emitters of one instance.
    pub fn of_instance(index: u32, inst: &Instance, materials: &[Material]) -> Vec<Emitter> {
        let mut out = Vec::new();
        for (m, mat) in materials.iter().enumerate() {
            if mat.emissive.max_element() <= 0.0 {
                continue;
            }
            let triangles: Vec<u32> = (0..inst.triangles.len() as u32)
                .filter(|&t| inst.triangle_material[t as usize] == m as u32)
                .collect();
            let areas: Vec<f64> = triangles
                .iter()
                .map(|&t| {
                    let [a, b, c] = inst.triangle_positions(t as usize);
                    0.5 * (b - a).cross(c - a).length() as f64
                })
                .collect();
            let total: f64 = areas.iter().sum();
            let centroid = triangles
                .iter()
                .zip(&areas)
                .map(|(&t, &a)| {
                    let [p, q, r] = inst.triangle_positions(t as usize);
                    (p + q + r) / 3.0 * (a / total.max(1e-300)) as f32
                })
                .sum();
            if triangles.is_empty() || total <= 0.0 {
                continue;
            }
            let corners = || triangles.iter().flat_map(|&t| inst.triangle_positions(t as usize));
            let (lo, hi) = corners().fold(
                (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
                |(lo, hi), p| (lo.min(p), hi.max(p)),
            );
            let centre = 0.5 * (lo + hi);
            let radius = corners().map(|p| p.distance(centre)).fold(0.0, f32::max);
            let mut acc = 0.0;
            let mut cdf: Vec<f32> = areas
                .iter()
                .map(|a| {
                    acc += a / total;
                    acc as f32
                })
                .collect();
            *cdf.last_mut().expect("non-empty") = 1.0;
            out.push(Emitter {
                instance: index,
                material: m as u32,
                name: format!("{} / {}", inst.node_name, mat.name),
                triangles,
                cdf,
                area: total as f32,
                centroid,
                sphere: (centre, radius),
                two_sided: mat.double_sided,
            });
        }
        out
    }

    /// Emitted flux: π·L·A per emitting side (a Lambertian surface of radiance L; [physics](crate::physics), "Quantities and units").
    pub fn flux(&self, radiance: Vec3) -> Vec3 {
        radiance * (std::f32::consts::PI * self.area * if self.two_sided { 2.0 } else { 1.0 })
    }

    /// True when the emitter's bounding sphere lies wholly below the plane through `x` with
    /// normal `n`, so no point of it is above that horizon.
    pub fn below(&self, x: Vec3, n: Vec3) -> bool {
        n.dot(self.sphere.0 - x) < -self.sphere.1
    }

    /// Distance from `x` to the nearest point of the emitter's triangles.
    pub fn distance(&self, inst: &Instance, x: Vec3) -> f32 {
        self.triangles
            .iter()
            .map(|&t| {
                let [a, b, c] = inst.triangle_positions(t as usize);
                closest_on_triangle(x, a, b, c).distance(x)
            })
            .fold(f32::INFINITY, f32::min)
    }

    /// The point at unit-square coordinates `u`, area-uniform over the emitter: u.x picks the
    /// triangle through the area CDF and, rescaled within it, the point with u.y.
    pub fn point(&self, inst: &Instance, materials: &[Material], u: Vec2) -> EmitterPoint {
        let spot = self.locate(inst, u);
        EmitterPoint {
            position: spot.position,
            normal: spot.normal,
            radiance: spot.radiance(self, inst, materials),
        }
    }

    /// `point` without its radiance, which a sample below either horizon never reads.
    pub fn locate(&self, inst: &Instance, u: Vec2) -> Spot {
        let k = self.cdf.partition_point(|&c| c <= u.x).min(self.triangles.len() - 1);
        let lo = if k == 0 { 0.0 } else { self.cdf[k - 1] };
        let s = ((u.x - lo) / (self.cdf[k] - lo).max(1e-12)).clamp(0.0, 1.0);
        // Uniform triangle sampling (Osada et al.): √s folds the square onto the triangle.
        let r = s.sqrt();
        let w = Vec3::new(1.0 - r, r * (1.0 - u.y), r * u.y);
        let t = self.triangles[k] as usize;
        let [a, b, c] = inst.triangle_positions(t);
        Spot {
            // As `Instance::surface` interpolates it, without the shading attributes.
            position: w.x * a + w.y * b + w.z * c,
            normal: inst.geometric_normal(t),
            triangle: t,
            barycentrics: w,
        }
    }
}

/// A point on an emitter before its radiance is looked up.
#[derive(Clone, Copy, Debug)]
pub struct Spot {
    pub position: Vec3,
    /// Front-face (geometric) normal.
    pub normal: Vec3,
    triangle: usize,
    barycentrics: Vec3,
}

impl Spot {
    /// Emitted radiance at the spot.
    pub fn radiance(&self, em: &Emitter, inst: &Instance, materials: &[Material]) -> Vec3 {
        materials[em.material as usize].emission_at(inst, self.triangle, self.barycentrics)
    }
}

impl Material {
    /// Emitted radiance on triangle `t` of `inst` at barycentrics `w`.
    pub fn emission_at(&self, inst: &Instance, t: usize, w: Vec3) -> Vec3 {
        match &self.emissive_texture {
            None => self.emissive,
            Some(tex) => {
                let [a, b, c] = inst.triangles[t];
                let uv0 = w.x * inst.uv0[a as usize] + w.y * inst.uv0[b as usize] + w.z * inst.uv0[c as usize];
                let uv1 = inst
                    .uv1
                    .as_ref()
                    .map(|u| w.x * u[a as usize] + w.y * u[b as usize] + w.z * u[c as usize])
                    .unwrap_or(uv0);
                self.emissive * tex.sample([uv0, uv1])
            }
        }
    }
}

/// Emitters with more triangles than this are only sampled: Lambert's formula costs a clip and
/// up to four arctangents per triangle and receiver.
const ANALYTIC_TRIANGLES: usize = 64;

impl Emitter {
    /// True when Lambert's formula gives the emitter's unoccluded irradiance: uniform emission
    /// (no texture) over at most `ANALYTIC_TRIANGLES` triangles.
    pub fn is_analytic(&self, scene: &Scene) -> bool {
        scene.materials[self.material as usize].emissive_texture.is_none() && self.triangles.len() <= ANALYTIC_TRIANGLES
    }

    /// The area-weighted mean normal; its length is 1 only for a flat emitter.
    pub fn mean_normal(&self, scene: &Scene) -> Vec3 {
        let inst = &scene.instances[self.instance as usize];
        self.triangles
            .iter()
            .map(|&t| {
                let [a, b, c] = inst.triangle_positions(t as usize);
                0.5 * (b - a).cross(c - a)
            })
            .sum::<Vec3>()
            / self.area
    }

    /// True for a plane emitter (to f32 precision of its mean normal).
    pub fn is_flat(&self, scene: &Scene) -> bool {
        self.mean_normal(scene).length() > 0.999
    }

    /// How many virtual lights the emitter gets: M = clamp(⌈(16·√A / d)²⌉, 1, 64) for receivers
    /// at distance d, so each virtual light stands for a patch about d/16 across: a small,
    /// distant panel gets one, a large or near one many. Fewer over-light the bounce near the
    /// panel, as a point light does.
    pub fn virtual_light_count(&self, distance: f32) -> u32 {
        let ratio = 16.0 * self.area.sqrt() / distance.max(1e-30);
        ((ratio * ratio).ceil() as u32).clamp(1, 64)
    }

    /// The emitter as `count` cosine emitters at stratified, area-uniform points, each holding
    /// A/count of the area: intensity L·(A/count)·cosθ, so their flux sums to π·L·A. A
    /// two-sided emitter gets a second, mirrored set for its back. They sit `lift` off the
    /// surface so their RSM rays leave it.
    pub fn virtual_lights(&self, scene: &Scene, count: u32, lift: f32) -> Vec<Light> {
        let inst = &scene.instances[self.instance as usize];
        let sides: &[f32] = if self.two_sided { &[1.0, -1.0] } else { &[1.0] };
        let mut out = Vec::new();
        let mean_normal = self.mean_normal(scene);
        for &side in sides {
            for k in 0..count {
                // R2 from index 1: index 0 is (½, ½), which the triangle mapping sends to a vertex.
                let (a, b) = r2(k + 1);
                let mut p = self.point(inst, &scene.materials, Vec2::new(a, b));
                if count == 1 && mean_normal.length() > 0.999 {
                    // A single virtual light on a flat emitter sits at its centroid.
                    p.position = self.centroid;
                    p.normal = mean_normal.normalize();
                }
                let n = side * p.normal;
                out.push(Light {
                    name: format!("{} VPL {k}{}", self.name, if side < 0.0 { " (back)" } else { "" }),
                    kind: LightKind::Cosine { two_sided: false },
                    position: p.position + lift * n,
                    direction: n,
                    color: p.radiance.to_array(),
                    intensity: self.area / count as f32,
                    range: None,
                    gltf_light: None,
                });
            }
        }
        out
    }
}

/// The point of triangle abc nearest `p`, by the Voronoi region of `p` (Ericson, *Real-Time
/// Collision Detection*, 5.1.5): a vertex, a point on an edge, or the projection inside.
fn closest_on_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the nearest of a dense grid of points over the triangle, for points around it
    /// in every Voronoi region.
    #[test]
    fn the_closest_point_on_a_triangle_is_the_nearest_of_its_points() {
        let (a, b, c) = (
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.5, 1.5, 0.0),
        );
        let n = 400;
        let grid: Vec<Vec3> = (0..=n)
            .flat_map(|i| (0..=n - i).map(move |j| (i, j)))
            .map(|(i, j)| {
                let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
                a + u * (b - a) + v * (c - a)
            })
            .collect();
        let mut u = crate::testing::uniforms(3);
        for _ in 0..200 {
            let p = Vec3::new(4.0 * u() - 1.0, 4.0 * u() - 1.0, 2.0 * u() - 1.0);
            let brute = grid.iter().map(|g| g.distance(p)).fold(f32::INFINITY, f32::min);
            let exact = closest_on_triangle(p, a, b, c).distance(p);
            // The grid's spacing bounds how far its nearest point can be from the true one.
            assert!(
                exact <= brute + 1e-5 && brute - exact < 4e-3,
                "{p}: {exact} against {brute}"
            );
        }
    }
}
