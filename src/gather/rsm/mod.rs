//! The RSM estimators, without visibility.
//!
//! `rsm`: the paper's polar pattern. Sample i sits at (s, t) + r_max·ξ₁·(sin 2πξ₂, cos 2πξ₂)
//! around the receiver's projection (s, t), weighted by the unbiased
//! E ≈ (2π·r_max²/(N·a_pix))·Σ ξ₁,i·g(p_i) ([physics](crate::physics), "The polar sampling pattern"). The N points (ξ₁, ξ₂) are a fixed R2
//! low-discrepancy pattern, shifted per receiver by a Cranley–Patterson rotation hashed from
//! (seed, light, texel), so every receiver's estimate is unbiased and thread-independent.
//!
//! Where the disc is centred: on a single-face RSM (spot, directional) at the receiver's
//! projection, or at the image centre when the receiver is behind a spot light. On a cube
//! (point light), a receiver samples all six faces: a face whose half-space contains the
//! receiver (d·forward > 0, d from the light to the receiver) centres the disc on the
//! receiver's projection onto that face, which may fall outside it near edges; the other faces,
//! which have no projection of the receiver, centre the disc on the face centre. Faces with no
//! flux are skipped, and so are faces whose lit pixels all lie behind the receiver's tangent
//! plane (every term there is zero).
//!
//! `rsm-full`: every pixel of every face, no sampling.

//!
//! The files: `face` (a face prepared for the gather), `near` (a pixel's term and its near
//! field), `polar` (the polar pattern), `full` (`rsm-full` and its far fields) and `kernels`
//! (the lanes both sum in).

mod face;
mod full;
mod kernels;
mod near;
mod polar;

pub use face::{NEAR_BLOCK, PreparedFace};
pub(in crate::gather) use near::term;
pub use near::{NEAR, ROUNDING};
pub use polar::Pattern;

use std::f32::consts::TAU;

use glam::{Vec2, Vec3};

use crate::gather::GatherParams;
use crate::lanes::{self, Lanes, WithLanes};
use crate::rsm::Rsm;
use crate::sampling::{Stream, purpose};
use crate::settings::{Method, SampleRadius};
use crate::texels::Receiver;
use face::prepare_face;
use full::full_face;
use polar::polar_face;

/// A light's RSM prepared for the gather: its faces with flux, and its share of the pattern.
pub struct PreparedRsm {
    /// The light's stream key (`Rsm::key`).
    pub(in crate::gather) key: u32,
    pub(in crate::gather) faces: Vec<PreparedFace>,
    pub(in crate::gather) cube: bool,
    /// The polar pattern, with this RSM's share of the N samples (at least 1).
    pub(in crate::gather) pattern: Pattern,
}

impl PreparedRsm {
    pub fn new(rsm: &Rsm, params: &GatherParams) -> Self {
        let full = params.method == Method::RsmFull;
        let faces = rsm
            .faces
            .iter()
            .filter(|f| f.has_flux())
            .map(|f| prepare_face(f, full))
            .collect();
        // The polar pattern has at most `samples` points, u32::MAX among them.
        let n = params.samples_for(rsm.share);
        PreparedRsm {
            key: rsm.key,
            faces,
            cube: rsm.faces.len() > 1,
            pattern: Pattern::new(n),
        }
    }
}

/// `rsm-full` over every face of `rsm` at a block of receivers, on the CPU's best lanes.
struct FullBlock<'a> {
    rsm: &'a PreparedRsm,
    receivers: &'a [Receiver],
    e: &'a mut [Vec3],
    evaluated: &'a mut u64,
}

impl WithLanes for FullBlock<'_> {
    type Output = ();
    #[inline(always)]
    fn run<L: Lanes>(self) {
        for f in &self.rsm.faces {
            for (r, e) in self.receivers.iter().zip(&mut *self.e) {
                let (x, n) = (r.position, r.normal);
                if f.behind(x, n) {
                    continue;
                }
                *e += full_face::<L>(f, x, n, self.evaluated);
            }
        }
    }
}

/// The polar pattern of every face of `rsm` at a block of receivers, on the CPU's best lanes.
struct PolarBlock<'a> {
    rsm: &'a PreparedRsm,
    radius: SampleRadius,
    receivers: &'a [Receiver],
    streams: &'a [Stream],
    e: &'a mut [Vec3],
    evaluated: &'a mut u64,
}

impl WithLanes for PolarBlock<'_> {
    type Output = ();
    #[inline(always)]
    fn run<L: Lanes>(self) {
        let rsm = self.rsm;
        for (k, f) in rsm.faces.iter().enumerate() {
            for ((r, e), stream) in self.receivers.iter().zip(&mut *self.e).zip(self.streams) {
                let (x, n) = (r.position, r.normal);
                if f.behind(x, n) {
                    continue;
                }
                let shift = stream.get(k as u32, 0);
                let angle = TAU * stream.get(k as u32, 1);
                let rot = (shift, Vec2::new(angle.sin(), angle.cos()));
                *e += polar_face::<L>(f, rsm.cube, &rsm.pattern, rot, self.radius, x, n);
                *self.evaluated += rsm.pattern.xi1.len() as u64;
            }
        }
    }
}

/// Indirect irradiance at receiver `r` from one light's RSM. The receiver's key seeds the
/// random rotation, so that every receiver has its own. Adds the RSM samples it evaluated to
/// `evaluated`.
pub fn irradiance_at(rsm: &PreparedRsm, params: &GatherParams, r: &Receiver, evaluated: &mut u64) -> Vec3 {
    let mut e = [Vec3::ZERO];
    add_irradiance(rsm, params, std::slice::from_ref(r), &mut e, evaluated);
    e[0]
}

/// `irradiance_at` for a block of receivers, added to `acc` (one entry each). It runs face by
/// face over the whole block, so one face's pixels stay in cache while the block's receivers,
/// neighbours on a chart, sample the same part of it; each receiver's sum keeps the order of
/// a receiver-by-receiver loop, so the result is bit for bit the same.
pub fn add_irradiance(
    rsm: &PreparedRsm,
    params: &GatherParams,
    receivers: &[Receiver],
    acc: &mut [Vec3],
    evaluated: &mut u64,
) {
    let mut e = vec![Vec3::ZERO; receivers.len()];
    match params.method {
        Method::RsmFull => lanes::dispatch(FullBlock {
            rsm,
            receivers,
            e: &mut e,
            evaluated,
        }),
        _ => {
            let streams: Vec<Stream> = receivers
                .iter()
                .map(|r| Stream::new(params.seed, purpose::GATHER_ROTATION, rsm.key, r.key))
                .collect();
            lanes::dispatch(PolarBlock {
                rsm,
                radius: params.radius,
                receivers,
                streams: &streams,
                e: &mut e,
                evaluated,
            });
        }
    }
    for (a, e) in acc.iter_mut().zip(e) {
        *a += e;
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use std::f32::consts::PI;

    use super::face::*;
    use super::full::*;
    use super::kernels::*;
    use super::near::*;
    use super::polar::*;
    use super::*;
    use crate::gather::light::PixelLight;
    use crate::rsm::{Projection, RsmFace, RsmPixel};
    use crate::source::SourceId;

    /// An orthographic RSM looking straight down at a uniform disc of radius 2 in y = 0 with
    /// radiosity 1 (ρ = E⊥ = 1): each lit pixel reflects its own area in lumens.
    fn disc_rsm(size: u32) -> Rsm {
        let face = RsmFace {
            origin: Vec3::new(0.0, 10.0, 0.0),
            forward: Vec3::NEG_Y,
            right: Vec3::X,
            up: Vec3::NEG_Z,
            projection: Projection::Orthographic { half_extent: 2.0 },
            size,
        };
        let area = face.ortho_pixel_area();
        let pixels = (0..size * size)
            .map(|k| {
                let (o, _) = face.ray((k % size) as f32 + 0.5, (k / size) as f32 + 0.5);
                let p = Vec3::new(o.x, 0.0, o.z);
                if p.length() > 2.0 {
                    return RsmPixel {
                        depth: f32::INFINITY,
                        ..Default::default()
                    };
                }
                RsmPixel {
                    position: p,
                    normal: Vec3::Y,
                    flux: Vec3::splat(area),
                    albedo: Vec3::ONE,
                    depth: 10.0,
                    footprint: area,
                    solid_angle: 0.0,
                }
            })
            .collect();
        Rsm {
            light: SourceId::Punctual(0),
            owner: SourceId::Punctual(0),
            key: 0,
            faces: vec![crate::rsm::RsmImage::new(face, pixels)],
            share: 1.0,
        }
    }

    /// The lanes hold record k's floats at k in every lane, across the tasks' block boundaries
    /// (records 0..n for n just past two blocks, and none).
    #[test]
    fn the_lanes_hold_each_record_where_it_lies() {
        let record = |k: usize| {
            let f = k as f32;
            PixelLight {
                position: Vec3::new(f, f + 0.25, f + 0.5),
                normal: Vec3::new(-f, 1.0, 2.0 * f),
                flux_over_pi: Vec3::new(3.0 * f, 0.125, f * f),
                disc: 1.0 / (f + 1.0),
            }
        };
        let n = 2 * 4096 + 37;
        let lanes = lanes_of(n, record);
        for (j, lane) in lanes.iter().enumerate() {
            assert_eq!(lane.len(), n);
            for (k, v) in lane.iter().enumerate() {
                let floats: [f32; PIXEL_FLOATS] = bytemuck::cast(record(k));
                assert_eq!(v.to_bits(), floats[j].to_bits(), "lane {j}, record {k}");
            }
        }
        assert!(lanes_of(0, record).iter().all(Vec::is_empty));
    }

    fn at_height_one(rsm: &Rsm, method: Method, samples: u32, radius: SampleRadius) -> f32 {
        let params = GatherParams {
            method,
            samples,
            radius,
            seed: 3,
            bounces: crate::settings::Bounces::Fixed(1),
        };
        let prep = PreparedRsm::new(rsm, &params);
        let r = Receiver {
            position: Vec3::Y,
            normal: Vec3::NEG_Y,
            geometric_normal: Vec3::NEG_Y,
            key: 0,
            back: false,
        };
        irradiance_at(&prep, &params, &r, &mut 0).x
    }

    /// A block of receivers over `disc_rsm`, some within the near field (almost on the disc).
    fn block_receivers() -> Vec<Receiver> {
        (0..64)
            .map(|k| {
                let (u, v) = ((k % 8) as f32 * 0.6 - 2.1, (k / 8) as f32 * 0.6 - 2.1);
                let n = Vec3::new(0.3 * u, -1.0, 0.2 * v).normalize();
                Receiver {
                    position: Vec3::new(u, if k % 5 == 0 { 0.002 } else { 0.5 + 0.1 * v }, v),
                    normal: n,
                    geometric_normal: n,
                    key: k,
                    back: false,
                }
            })
            .collect()
    }

    /// The block's sums on each lane kind this CPU has: baseline, AVX, and `dispatch`'s (AVX2
    /// with its gathers, where the CPU has it).
    fn on_every_kind(
        prep: &PreparedRsm,
        params: &GatherParams,
        receivers: &[Receiver],
    ) -> Vec<(&'static str, Vec<Vec3>)> {
        let streams: Vec<Stream> = receivers
            .iter()
            .map(|r| Stream::new(params.seed, purpose::GATHER_ROTATION, prep.key, r.key))
            .collect();
        let run = |kind: usize| {
            let (mut e, mut evaluated) = (vec![Vec3::ZERO; receivers.len()], 0);
            // The job, run on lane kind `kind`: `None` where the CPU lacks it.
            macro_rules! on_kind {
                ($job:expr) => {
                    match kind {
                        0 => Some(lanes::baseline($job)),
                        1 => lanes::avx_only($job),
                        _ => Some(lanes::dispatch($job)),
                    }
                };
            }
            let ran = if params.method == Method::RsmFull {
                on_kind!(FullBlock {
                    rsm: prep,
                    receivers,
                    e: &mut e,
                    evaluated: &mut evaluated,
                })
            } else {
                on_kind!(PolarBlock {
                    rsm: prep,
                    radius: params.radius,
                    receivers,
                    streams: &streams,
                    e: &mut e,
                    evaluated: &mut evaluated,
                })
            };
            ran.map(|_| e)
        };
        [(0, "baseline"), (1, "avx"), (2, lanes::kind())]
            .into_iter()
            .filter_map(|(k, name)| run(k).map(|e| (name, e)))
            .collect()
    }

    /// Every lane kind gives the same bits for the polar sums and the `rsm-full` sums of a
    /// block of receivers, near-field lanes (a receiver almost on the disc) included, but
    /// AVX2 + FMA, whose fused multiply-adds keep them within 1e-5; and
    /// `rsm-full`'s lanes give what the pixel-by-pixel sum of `term` does, up to rounding.
    #[test]
    fn every_lane_kind_gathers_the_same_sums() {
        let rsm = disc_rsm(64);
        let receivers = block_receivers();
        for method in [Method::Rsm, Method::RsmFull] {
            let params = GatherParams {
                method,
                samples: 403,
                radius: SampleRadius::COVER,
                seed: 5,
                bounces: crate::settings::Bounces::Fixed(1),
            };
            let prep = PreparedRsm::new(&rsm, &params);
            let kinds = on_every_kind(&prep, &params, &receivers);
            let (_, base) = &kinds[0];
            let lit = base.iter().filter(|e| e.x > 0.0).count();
            assert!(lit >= 48, "{method}: {lit} of 64 receivers see the disc");
            for (name, e) in &kinds[1..] {
                for (k, (f, b)) in e.iter().zip(base).enumerate() {
                    if *name == lanes::kind() && lanes::fuses_mul_add() {
                        // Its fused multiply-adds round once where the others round twice.
                        assert!(
                            (*f - *b).abs().max_element() <= 1e-5 * b.max_element(),
                            "{method}: receiver {k} on {name}: {f} against {b}"
                        );
                    } else {
                        assert_eq!(
                            f.to_array().map(f32::to_bits),
                            b.to_array().map(f32::to_bits),
                            "{method}: receiver {k} on {name}"
                        );
                    }
                }
            }
            if method == Method::RsmFull {
                let face = &prep.faces[0];
                for (r, b) in receivers.iter().zip(base) {
                    let scalar: Vec3 = face
                        .lit
                        .iter()
                        .map(|&i| term(&face.pixels[i as usize], r.position, r.normal))
                        .sum();
                    assert!(
                        (b.x - scalar.x).abs() <= 1e-5 * scalar.x.max(1e-3),
                        "rsm-full lanes {} vs pixel by pixel {}",
                        b.x,
                        scalar.x
                    );
                }
            }
        }
    }

    /// The polar estimate from the packed records (every lane kind, the tail of N mod 8
    /// samples and chunks of prefetched samples included) is the estimate from the exact
    /// pixels at the same samples, to within the octahedral normal's 1e-4 rad: pixels with
    /// tilted normals, pixel by pixel with `term`.
    #[test]
    fn the_packed_polar_gather_keeps_the_exact_pixels_estimate() {
        let mut rsm = disc_rsm(64);
        let mut uniform = crate::testing::uniforms(0x71);
        for p in &mut rsm.faces[0].pixels {
            p.normal = Vec3::new(0.6 * uniform() - 0.3, 1.0, 0.6 * uniform() - 0.3).normalize();
        }
        let params = GatherParams {
            method: Method::Rsm,
            samples: 403,
            radius: SampleRadius::COVER,
            seed: 9,
            bounces: crate::settings::Bounces::Fixed(1),
        };
        let prep = PreparedRsm::new(&rsm, &params);
        let receivers = block_receivers();
        let (_, packed) = &on_every_kind(&prep, &params, &receivers)[0];
        let (face, pattern, n) = (&prep.faces[0], &prep.pattern, prep.pattern.xi1.len());
        let mut compared = 0;
        for (r, got) in receivers.iter().zip(packed) {
            if face.behind(r.position, r.normal) {
                continue;
            }
            let stream = Stream::new(params.seed, purpose::GATHER_ROTATION, prep.key, r.key);
            let (shift, angle) = (stream.get(0, 0), TAU * stream.get(0, 1));
            let (sin, cos) = angle.sin_cos();
            let (c, r_pix) = disc(face, prep.cube, params.radius, r.position);
            let mut exact = Vec3::ZERO;
            for k in 0..n {
                let xi1 = (pattern.xi1[k] + shift).fract();
                let (dx, dy) = (pattern.dx[k], pattern.dy[k]);
                let dir = Vec2::new(dx * cos + dy * sin, dy * cos - dx * sin);
                let p = c + (r_pix * xi1) * dir;
                if let Some(i) = face.pixel_at(p.x, p.y) {
                    exact += xi1 * term(&face.pixels[i], r.position, r.normal);
                }
            }
            exact *= TAU * r_pix * r_pix / n as f32;
            assert!(
                (got.x - exact.x).abs() <= 3e-4 * exact.x + 1e-9,
                "receiver {}: packed {} against exact {}",
                r.key,
                got.x,
                exact.x
            );
            compared += (exact.x > 0.0) as usize;
        }
        assert!(compared >= 48, "{compared} receivers compared");
    }

    /// `rsm-full`'s irradiance (red) at `position`, facing down, and the terms it evaluated.
    fn full_at(rsm: &Rsm, position: Vec3) -> (f32, u64) {
        let params = GatherParams {
            seed: 3,
            ..GatherParams::rsm_full()
        };
        let prep = PreparedRsm::new(rsm, &params);
        assert_eq!(prep.faces[0].far.is_some(), rsm.faces[0].far.is_some());
        let r = Receiver {
            position,
            normal: Vec3::NEG_Y,
            geometric_normal: Vec3::NEG_Y,
            key: 0,
            back: false,
        };
        let mut evaluated = 0;
        (irradiance_at(&prep, &params, &r, &mut evaluated).x, evaluated)
    }

    /// With a far field (the same disc drawn at 32²), `rsm-full` keeps the coaxial disc's
    /// closed form E = B·R²/(R² + H²) = 0.8 at H = 1, and what every pixel gives 2 cm above the
    /// disc, off its axis, where the near block's own pixels take over, for far fewer terms.
    #[test]
    fn a_far_field_keeps_the_coaxial_disc() {
        let fine = disc_rsm(256);
        let mut rsm = fine.clone();
        rsm.faces[0].far = Some(Box::new(disc_rsm(32).faces[0].clone()));
        let at = full_at;
        let near = Vec3::new(0.3, 0.02, -0.2);
        let (all, all_terms) = at(&fine, near);
        let (with_far, far_terms) = at(&rsm, near);
        assert!(far_terms * 4 < all_terms, "{far_terms} of {all_terms} terms");
        assert!(
            (with_far / all - 1.0).abs() < 0.005,
            "far field {with_far}, every pixel {all}"
        );
        let (axis, _) = at(&rsm, Vec3::Y);
        assert!((axis / 0.8 - 1.0).abs() < 0.005, "far field at H = 1: {axis}");
    }

    /// `near_term`'s early zero for a square wholly behind the receiver's plane gives what the
    /// clipped polygon gives, bit for bit: over receivers lifted a little above pixels of their
    /// own plane (where it fires) and tilted ones whose plane cuts the square (where it must
    /// not), in a scene 100 units across. Fails with the bound's 1.5 taken as 0.5.
    #[test]
    fn the_near_terms_early_zero_is_the_clipped_squares() {
        let mut random = crate::testing::uniforms(11);
        let (mut zeros, mut lit, mut skips, mut bound) = (0, 0, 0, 0);
        for k in 0..4000 {
            let centre = Vec3::new(random(), random(), random()) * 100.0 - 50.0;
            let normal = Vec3::new(random() - 0.5, random() - 0.5, random() - 0.5).normalize();
            let e = PixelLight {
                position: centre,
                normal,
                flux_over_pi: Vec3::ONE,
                disc: 1e-4 * (0.5 + random()),
            };
            let h = 0.5 * (PI * e.disc).sqrt();
            let (t, b) = normal.any_orthonormal_pair();
            let lift = h * 10f32.powf(-3.0 * random());
            let x =
                centre + (2.0 * random() - 1.0) * 3.0 * h * t + (2.0 * random() - 1.0) * 3.0 * h * b + lift * normal;
            // Every other receiver faces away from its own plane, tilted by up to 0.3 rad.
            let tilt = if k % 2 == 0 { 0.0 } else { 0.3 * random() };
            let n = (-normal * tilt.cos() + t * tilt.sin()).normalize();
            let n = if k % 4 == 1 { -n } else { n };
            let got = near_term(&e, x, n);
            let want = if e.normal.dot(x - e.position) <= ROUNDING * x.abs().max(e.position.abs()).max_element() {
                Vec3::ZERO
            } else {
                near_square(&e, x, n, h)
            };
            assert_eq!(
                got.to_array().map(f32::to_bits),
                want.to_array().map(f32::to_bits),
                "case {k}"
            );
            zeros += usize::from(want == Vec3::ZERO);
            lit += usize::from(want.max_element() > 0.0);
            // The lanes' form of the bound, on every lane kind: where it skips the call, the
            // clipped square gives nothing.
            let floats: [f32; PIXEL_FLOATS] = bytemuck::cast(e);
            let pixel = [0, 1, 2, 3, 4, 5, 9].map(|j| floats[j]);
            for (kind, skipped) in [
                ("best", lanes::dispatch(Behind { pixel, x, n })),
                ("baseline", lanes::baseline(Behind { pixel, x, n })),
            ] {
                if skipped {
                    assert_eq!(want, Vec3::ZERO, "case {k} on {kind}: skipped a lit square");
                }
                skips += usize::from(skipped);
            }
            let rounding = ROUNDING * x.abs().max(e.position.abs()).max_element();
            let tilt = (1.0 - n.dot(e.normal).powi(2)).max(0.0).sqrt();
            bound += usize::from(n.dot(e.position - x) + 1.5 * h * tilt < -2.0 * rounding);
        }
        assert!(zeros > 1000 && lit > 1000, "{zeros} zero, {lit} lit");
        // The lanes skip what `near_term`'s bound zeroes, on both kinds, but for rounding.
        assert!(bound > 500, "{bound} zeroed by the bound");
        assert!(
            skips.abs_diff(2 * bound) <= 4,
            "{skips} skipped on two kinds, {bound} by the bound"
        );
    }

    /// `near_behind` on one pixel in every lane.
    struct Behind {
        pixel: [f32; 7],
        x: Vec3,
        n: Vec3,
    }

    impl WithLanes for Behind {
        type Output = bool;
        fn run<L: Lanes>(self) -> bool {
            let behind = near_behind(self.pixel.map(L::splat), &LaneReceiver::new(self.x, self.n));
            behind.bits() == 0xff
        }
    }

    /// `block_sum` on the best lanes and the baseline's for one rectangle, with the lit pixels
    /// it counted.
    struct Rows<'a> {
        face: &'a PreparedFace,
        rect: [i64; 4],
        skip: Option<[i64; 4]>,
        x: Vec3,
        n: Vec3,
    }

    impl WithLanes for Rows<'_> {
        type Output = (Vec3, u64);
        fn run<L: Lanes>(self) -> (Vec3, u64) {
            let mut count = 0;
            let e = block_sum::<L>(self.face, self.rect, self.skip, self.x, self.n, &mut count);
            (e, count)
        }
    }

    /// The rows in lanes sum what summing the lit pixels one by one with `term` sums (the loop
    /// they replaced, here in f64): within 10⁻⁵ on every lane kind and with the same count, over
    /// rectangles that run off the face, beside and around a skipped block, at receivers above
    /// the disc and within its pixels' near field. Fails when a run beside the block is left out.
    #[test]
    fn block_rows_in_lanes_sum_what_the_pixels_sum() {
        let mut rsm = disc_rsm(64);
        for (k, p) in rsm.faces[0].pixels.iter_mut().enumerate() {
            p.normal = Vec3::new(0.2 * ((k % 7) as f32 - 3.0) / 3.0, 1.0, 0.1 * ((k % 5) as f32 - 2.0)).normalize();
        }
        rsm.faces[0].far = Some(Box::new(disc_rsm(32).faces[0].clone()));
        let prep = PreparedRsm::new(&rsm, &GatherParams::rsm_full());
        let face = &prep.faces[0];
        let size = face.size as i64;
        let pixels = |[c0, r0, c1, r1]: [i64; 4], skip: Option<[i64; 4]>, x: Vec3, n: Vec3| {
            let (mut e, mut count) = (glam::DVec3::ZERO, 0u64);
            for j in r0.max(0)..=r1.min(size - 1) {
                for i in c0.max(0)..=c1.min(size - 1) {
                    let skipped = skip.is_some_and(|[s0, t0, s1, t1]| (s0..=s1).contains(&i) && (t0..=t1).contains(&j));
                    let p = &face.pixels[(j * size + i) as usize];
                    if !skipped && p.flux_over_pi.max_element() > 0.0 {
                        e += term(p, x, n).as_dvec3();
                        count += 1;
                    }
                }
            }
            (e.as_vec3(), count)
        };
        let mut cases = 0;
        for x in [
            Vec3::new(0.3, 0.5, -0.2),
            Vec3::new(-0.7, 0.01, 0.4),
            Vec3::new(1.9, 0.002, 0.1),
        ] {
            let n = Vec3::new(0.1, -1.0, 0.2).normalize();
            for (rect, skip) in [
                ([-3, -3, 20, 20], None),
                ([-3, -3, 20, 20], Some([5, 4, 9, 11])),
                ([10, 12, 47, 30], Some([22, 15, 30, 21])),
                ([40, 20, 70, 70], Some([50, 30, 60, 40])),
                ([0, 0, 63, 63], Some([30, 30, 33, 33])),
            ] {
                let (want, count) = pixels(rect, skip, x, n);
                let row = || Rows { face, rect, skip, x, n };
                for (kind, (got, got_count)) in [("best", lanes::dispatch(row())), ("baseline", lanes::baseline(row()))]
                {
                    assert_eq!(got_count, count, "{kind} at {x}, {rect:?} but {skip:?}");
                    let scale = want.max_element().max(1e-12);
                    assert!(
                        (got - want).abs().max_element() <= 1e-5 * scale,
                        "{kind} at {x}, {rect:?} but {skip:?}: {got} against {want}"
                    );
                }
                cases += usize::from(want.max_element() > 0.0);
            }
        }
        assert!(cases >= 10, "{cases} cases with light");
    }

    /// A chain of far fields (the disc at 128², 64², 32² and 16², each the next's fine level)
    /// keeps the closed form and the all-pixel sum near the disc as one level of 16² does, and
    /// evaluates far fewer terms than the one level of 32² of the test above: the finest
    /// block covers 9 × 2 of the face's pixels a side instead of 9 × 8.
    #[test]
    fn a_chain_of_far_fields_keeps_the_coaxial_disc() {
        let fine = disc_rsm(256);
        let mut chain = fine.clone();
        let mut far = None;
        for size in [16, 32, 64, 128] {
            let mut level = disc_rsm(size).faces[0].clone();
            level.far = far.map(Box::new);
            far = Some(level);
        }
        chain.faces[0].far = far.map(Box::new);
        let mut single = fine.clone();
        single.faces[0].far = Some(Box::new(disc_rsm(32).faces[0].clone()));
        let at = full_at;
        for near in [
            Vec3::new(0.3, 0.02, -0.2),
            Vec3::new(-1.1, 0.05, 0.9),
            Vec3::new(1.7, 0.01, 0.0),
        ] {
            let (all, _) = at(&fine, near);
            let (with_chain, chain_terms) = at(&chain, near);
            let (_, single_terms) = at(&single, near);
            assert!(
                chain_terms * 3 < single_terms,
                "{chain_terms} against {single_terms} terms"
            );
            assert!(
                (with_chain / all - 1.0).abs() < 0.01,
                "at {near}: chain {with_chain}, every pixel {all}"
            );
        }
        let (axis, _) = at(&chain, Vec3::Y);
        assert!((axis / 0.8 - 1.0).abs() < 0.005, "chain at H = 1: {axis}");
    }

    /// Coaxial disc: E₁ = B·R²/(R² + H²) = 0.8 for R = 2, H = 1, B = 1.
    #[test]
    fn every_pixel_and_the_polar_pattern_meet_the_coaxial_disc() {
        let rsm = disc_rsm(256);
        let full = at_height_one(&rsm, Method::RsmFull, 1, SampleRadius::COVER);
        assert!((full / 0.8 - 1.0).abs() < 0.005, "rsm-full {full}");
        // The ξ₁-weighted polar pattern is unbiased: 4096 points land within 2%, whether the
        // disc is the paper's half width (exactly the reflector here) or covers the lit pixels.
        for radius in [SampleRadius::Fraction(0.5), SampleRadius::COVER] {
            let polar = at_height_one(&rsm, Method::Rsm, 4096, radius);
            assert!((polar / 0.8 - 1.0).abs() < 0.02, "rsm {radius}: {polar}");
        }
    }

    #[test]
    fn a_receiver_facing_away_gets_nothing() {
        let rsm = disc_rsm(64);
        let params = GatherParams::rsm_full();
        let prep = PreparedRsm::new(&rsm, &params);
        let up = Receiver {
            position: Vec3::Y,
            normal: Vec3::Y,
            geometric_normal: Vec3::Y,
            key: 0,
            back: false,
        };
        assert_eq!(irradiance_at(&prep, &params, &up, &mut 0), Vec3::ZERO);
    }

    #[test]
    fn a_share_of_the_budget_rounds_and_stays_within_one_and_n() {
        let params = |samples| GatherParams {
            method: Method::Rsm,
            samples,
            radius: SampleRadius::COVER,
            seed: 0,
            bounces: crate::settings::Bounces::Fixed(1),
        };
        assert_eq!(params(400).samples_for(1.0), 400);
        assert_eq!(params(400).samples_for(0.25), 100);
        assert_eq!(params(400).samples_for(1e-6), 1);
        assert_eq!(params(u32::MAX).samples_for(0.5), u32::MAX);
    }
}
