//! Many-light budgeting: an emissive surface costs a receiver what it can add there.
//!
//! Each emitter lies in a sphere (centre c, radius R) and emits at most L_max (its largest
//! channel, texture included). Seen from x at distance d > R the sphere is a cap of half-angle
//! α, sin α = R/d, whose axis makes the angle β with the normal n, so (physics, "Many lights")
//!
//!   E(x) ≤ U(x) = L_max · min(π·sin²α, cos(max(0, β − α)) · 2π(1 − cos α)),
//!
//! zero where β − α ≥ π/2, and π·L_max where d ≤ R. Where U is below the noise floor τ
//! (`quality::noise_floor`), the emitter is evaluated with probability p = U/τ and its
//! estimate weighted by 1/p: Russian roulette, unbiased, so a faint source costs a receiver p
//! of a term on average and adds a variance of at most U²·(1/p − 1) < U·τ, which the denoiser
//! is told. Where U ≥ τ every term is evaluated, so an emitter keeps its accuracy beside it.
//!
//! This is the per-source bound of a light tree's leaves (Conty & Kulla 2018) without the
//! tree: with tens of emitters a bound costs a few flops next to a shadow ray, so clustering
//! them would save nothing a receiver pays for.

use glam::Vec3;

use crate::sampling::{Stream, purpose};
use crate::scene::Scene;
use crate::scene::emitter::Emitter;
use crate::source::{Numbering, SourceId};
use crate::texels::Receiver;

/// A sphere holding an emitter and the most radiance it emits.
#[derive(Clone, Copy, Debug)]
pub struct Bound {
    pub centre: Vec3,
    pub radius: f32,
    /// L_max, the largest channel of emitted radiance anywhere on the emitter.
    pub radiance: f32,
}

impl Bound {
    pub fn of(scene: &Scene, em: &Emitter) -> Bound {
        let (centre, radius) = em.sphere;
        let material = &scene.materials[em.material as usize];
        let texture = material.emissive_texture.as_ref().map_or(Vec3::ONE, |t| {
            t.texture.texels.iter().fold(Vec3::ZERO, |m, &v| m.max(v))
        });
        Bound {
            centre,
            radius,
            radiance: (material.emissive * texture).max_element(),
        }
    }

    /// U(x): the most irradiance the emitter can give a receiver at `x` with normal `n`.
    pub fn irradiance(&self, x: Vec3, n: Vec3) -> f32 {
        use std::f32::consts::{FRAC_PI_2, PI, TAU};
        let to = self.centre - x;
        let d2 = to.length_squared();
        let r2 = self.radius * self.radius;
        if d2 <= r2 {
            return PI * self.radiance;
        }
        let d = d2.sqrt();
        let sin2 = r2 / d2;
        let cos_a = (1.0 - sin2).sqrt();
        let alpha = sin2.sqrt().asin();
        let beta = (n.dot(to) / d).clamp(-1.0, 1.0).acos();
        let tilt = (beta - alpha).max(0.0);
        if tilt >= FRAC_PI_2 {
            return 0.0;
        }
        self.radiance * (PI * sin2).min(tilt.cos() * TAU * (1.0 - cos_a))
    }
}

/// Whether a receiver evaluates an emitter, and with what weight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pick {
    /// U ≥ τ (or no floor): evaluated with weight 1; U is the bound (0 with no floor).
    Every { bound: f32 },
    /// Chosen with probability p < 1: evaluated with weight 1/p.
    Chosen { weight: f32, variance: f32, bound: f32 },
    /// Not chosen: adds zero, and the roulette's variance.
    Skipped { variance: f32, bound: f32 },
}

impl Pick {
    /// The weight of the estimate, `None` when it is not evaluated.
    pub fn weight(self) -> Option<f32> {
        match self {
            Pick::Every { .. } => Some(1.0),
            Pick::Chosen { weight, .. } => Some(weight),
            Pick::Skipped { .. } => None,
        }
    }

    /// The roulette's variance bound U²·(1/p − 1) (luminance², as the denoiser reads it).
    pub fn variance(self) -> f32 {
        match self {
            Pick::Every { .. } => 0.0,
            Pick::Chosen { variance, .. } | Pick::Skipped { variance, .. } => variance,
        }
    }

    /// U, the emitter's bound at the receiver (0 where no floor asked for it, or it is hidden).
    pub fn bound(self) -> f32 {
        match self {
            Pick::Every { bound } | Pick::Chosen { bound, .. } | Pick::Skipped { bound, .. } => bound,
        }
    }
}

/// The emitters' bounds under one noise floor.
#[derive(Clone, Debug)]
pub struct Budget {
    /// τ in lux; 0 evaluates every term.
    pub floor: f32,
    bounds: Vec<Bound>,
    /// Per emitter, its triangles' corners (for `hidden`).
    corners: std::sync::Arc<Vec<Vec<Vec3>>>,
    keys: Vec<u32>,
    seed: u64,
}

impl Budget {
    pub fn new(scene: &Scene, floor: f32, seed: u64) -> Budget {
        let numbering = Numbering::of(scene);
        Budget {
            floor,
            bounds: scene.emitters.iter().map(|em| Bound::of(scene, em)).collect(),
            corners: std::sync::Arc::new(
                scene
                    .emitters
                    .iter()
                    .map(|em| {
                        let inst = &scene.instances[em.instance as usize];
                        em.triangles
                            .iter()
                            .flat_map(|&t| inst.triangle_positions(t as usize))
                            .collect()
                    })
                    .collect(),
            ),
            keys: (0..scene.emitters.len())
                .map(|e| numbering.key(SourceId::Emitter(e)))
                .collect(),
            seed,
        }
    }

    /// Every term of every emitter, as `--light-budget off` bakes.
    pub fn every_term(scene: &Scene) -> Budget {
        Budget::new(scene, 0.0, 0)
    }

    /// The same bounds under another floor.
    pub fn with_floor(&self, floor: f32) -> Budget {
        Budget { floor, ..self.clone() }
    }

    pub fn bound(&self, e: usize) -> &Bound {
        &self.bounds[e]
    }

    /// True when every corner of emitter `e` lies on or below the plane of `r`'s geometric
    /// normal, so no part of it is above r's horizon and it gives r nothing: a convex
    /// emitter's own texels, or a floor under a lamp. Checked only where the bound would
    /// evaluate every term, so it costs the receivers near an emitter alone.
    fn hidden(&self, e: usize, r: &Receiver) -> bool {
        self.corners[e]
            .iter()
            .all(|&p| r.geometric_normal.dot(p - r.position) <= 0.0)
    }

    /// Σ π·L_max over the emitters: no receiver gets more from all of them together.
    pub fn peak(&self) -> f32 {
        self.bounds.iter().map(|b| std::f32::consts::PI * b.radiance).sum()
    }

    /// Emitter `e` at receiver `r` under the budget's floor (`pick_under`).
    pub fn pick(&self, e: usize, r: &Receiver) -> Pick {
        self.pick_under(e, r, self.floor)
    }

    /// Emitter `e` at receiver `r` under noise floor `floor`: nothing where it lies below r's
    /// horizon (`hidden`), else evaluated with probability p = min(1, U/τ). The choice
    /// u < p is stratified over texel samples: u is the golden-ratio sequence in the sample's
    /// index, shifted per (seed, emitter, face), so any run of neighbouring samples picks
    /// close to p of them and a region's sum keeps its mean with far less noise than
    /// independent choices give. It depends on no thread.
    pub fn pick_under(&self, e: usize, r: &Receiver, floor: f32) -> Pick {
        if floor <= 0.0 {
            return Pick::Every { bound: 0.0 };
        }
        let u = self.bounds[e].irradiance(r.position, r.normal);
        if u >= floor {
            return match self.hidden(e, r) {
                true => Pick::Skipped {
                    variance: 0.0,
                    bound: 0.0,
                },
                false => Pick::Every { bound: u },
            };
        }
        let p = u / floor;
        let variance = u * u * (1.0 / p.max(f32::MIN_POSITIVE) - 1.0);
        if p > 0.0 && self.choice(e, r.key) < p {
            Pick::Chosen {
                weight: 1.0 / p,
                variance,
                bound: u,
            }
        } else {
            Pick::Skipped { variance, bound: u }
        }
    }

    /// The stratified u of `pick_under` for receiver key 2·sample + face.
    fn choice(&self, e: usize, key: u32) -> f32 {
        const GOLDEN: f64 = 0.618_033_988_749_894_9;
        let shift = Stream::new(self.seed, purpose::LIGHT_SELECT, self.keys[e], key & 1).get(0, 0) as f64;
        let x = shift + GOLDEN * (key >> 1) as f64;
        // x − trunc(x) for positive x, as `sampling::r2` computes it.
        (x - (x as u64) as f64) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// For a sphere of radiance L the bound is its exact irradiance where it faces the
    /// receiver, π·L·(R/d)² (physics, "Many lights"), and never below what a dense sampling of
    /// the cap gives for any tilt of the normal.
    #[test]
    fn the_bound_is_exact_for_a_facing_sphere_and_holds_at_any_tilt() {
        let b = Bound {
            centre: Vec3::new(0.0, 0.0, 3.0),
            radius: 1.0,
            radiance: 2.0,
        };
        let exact = std::f32::consts::PI * 2.0 / 9.0;
        let facing = b.irradiance(Vec3::ZERO, Vec3::Z);
        assert!((facing - exact).abs() < 1e-5 * exact, "{facing} against {exact}");
        // Numerical ∫_cap L·max(0, cosθ) dω over a 400×400 grid of the cap, per tilt.
        let cos_a = (8.0f32 / 9.0).sqrt();
        for tilt in [0.2f32, 0.8, 1.4, 1.7, 1.85] {
            let n = Vec3::new(tilt.sin(), 0.0, tilt.cos());
            let mut e = 0.0f64;
            let steps = 400;
            for i in 0..steps {
                let ct = 1.0 - (1.0 - cos_a) * (i as f32 + 0.5) / steps as f32;
                let st = (1.0 - ct * ct).sqrt();
                for j in 0..steps {
                    let phi = std::f32::consts::TAU * (j as f32 + 0.5) / steps as f32;
                    let w = Vec3::new(st * phi.cos(), st * phi.sin(), ct);
                    e += (2.0 * n.dot(w).max(0.0)) as f64;
                }
            }
            let e = e * (std::f64::consts::TAU * (1.0 - cos_a as f64)) / (steps * steps) as f64;
            let u = b.irradiance(Vec3::ZERO, n) as f64;
            assert!(u >= e * (1.0 - 1e-4), "tilt {tilt}: bound {u} below {e}");
        }
        // Wholly below the horizon: nothing.
        assert_eq!(b.irradiance(Vec3::ZERO, -Vec3::Z), 0.0);
    }

    /// The roulette is unbiased: over many receivers the weighted picks average 1, and they
    /// are chosen at the rate U/τ.
    #[test]
    fn the_roulette_keeps_the_mean_and_costs_its_share() {
        let scene = crate::scene::load_slice(
            std::path::Path::new(crate::DEFAULT_SCENE_NAME),
            crate::DEFAULT_SCENE,
            None,
        )
        .unwrap();
        let budget = Budget::new(&scene, 1.0, 7);
        let b = *budget.bound(0);
        // A receiver far enough that U = τ/10.
        let n = Vec3::Y;
        let mut x = b.centre - Vec3::Y * (4.0 * b.radius);
        while b.irradiance(x, n) > 0.1 {
            x -= Vec3::Y * 0.01 * b.radius;
        }
        let budget = budget.with_floor(10.0 * b.irradiance(x, n));
        let (mut sum, mut chosen, count) = (0.0f64, 0, 200_000u32);
        for k in 0..count {
            let r = Receiver {
                position: x,
                normal: n,
                geometric_normal: n,
                key: 2 * k,
                back: false,
            };
            if let Some(w) = budget.pick(0, &r).weight() {
                sum += w as f64;
                chosen += 1;
            }
        }
        let mean = sum / count as f64;
        assert!((mean - 1.0).abs() < 0.02, "weighted mean {mean}");
        let rate = chosen as f64 / count as f64;
        assert!((rate - 0.1).abs() < 0.005, "chosen at {rate}");
    }
}
