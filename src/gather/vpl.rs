//! `vpl`: RSM pixels as virtual point lights with visibility (instant radiosity, [physics](crate::physics),
//! "Adding visibility"). Each receiver draws N pixels with probability q_p ∝ luminance(Φ_p)
//! times the share of Φ_p that does not fall back on an emitter (`RsmImage::escape`),
//! stratified over the cumulative distribution, weights each by 1/(N·q_p), and traces a BVH
//! shadow ray to it. The geometry term carries the same disc regularisation as the RSM methods. When N
//! is at least the number of lit pixels, every pixel is used once instead (no sampling noise).

use glam::Vec3;

use super::GatherParams;
use super::light::PixelLight;
use super::rsm::term;
use crate::bvh::SceneBvh;
use crate::rsm::Rsm;
use crate::sampling::{Stream, purpose};
use crate::stats::luminance;
use crate::texels::Receiver;

/// The lit pixels of one light, with their sampling distribution.
pub struct VplSet {
    /// The light's stream key (`Rsm::key`).
    pub(super) key: u32,
    /// This set's share of the N samples (see `Rsm::share`).
    pub(super) share: f32,
    pub(super) vpls: Vec<PixelLight>,
    /// Each VPL's pixel among the RSM's faces' pixels, one face after another.
    pub(super) pixel: Vec<u32>,
    /// Cumulative luminance, normalised to end at 1.
    pub(super) cdf: Vec<f32>,
    /// q_p of each VPL.
    pub(super) pdf: Vec<f32>,
}

impl VplSet {
    pub fn new(rsm: &Rsm) -> Self {
        // A pixel is drawn by the flux that can reach the receivers (`RsmImage::escape`), and
        // weighed by its whole flux: the shadow rays find what falls back on the emitter.
        let mut pixel = Vec::new();
        let mut vpls = Vec::new();
        let mut weight = Vec::new();
        let all = rsm
            .faces
            .iter()
            .flat_map(|f| f.pixels.iter().enumerate().map(move |(k, p)| (f, k, p)));
        for (i, (f, k, p)) in all.enumerate() {
            let w = luminance(p.flux) * f.escape(k);
            if w > 0.0 {
                pixel.push(i as u32);
                vpls.push(PixelLight::from_pixel(&f.face, p));
                weight.push(w);
            }
        }
        let total: f64 = weight.iter().map(|&w| w as f64).sum();
        let mut acc = 0.0f64;
        let mut cdf = Vec::with_capacity(vpls.len());
        let mut pdf = Vec::with_capacity(vpls.len());
        for &w in &weight {
            let q = w as f64 / total;
            acc += q;
            cdf.push(acc as f32);
            pdf.push(q as f32);
        }
        if let Some(last) = cdf.last_mut() {
            *last = 1.0;
        }
        VplSet {
            key: rsm.key,
            pixel,
            share: rsm.share,
            vpls,
            cdf,
            pdf,
        }
    }

    pub fn len(&self) -> usize {
        self.vpls.len()
    }

    pub fn is_empty(&self) -> bool {
        self.vpls.is_empty()
    }

    fn pick(&self, u: f32) -> usize {
        self.cdf.partition_point(|&c| c <= u).min(self.vpls.len() - 1)
    }
}

/// g(p)·V(x, x_p) for one VPL.
#[inline]
fn visible_term(bvh: &SceneBvh, v: &PixelLight, x: Vec3, n: Vec3, epsilon: f32) -> Vec3 {
    let g = term(v, x, n);
    if g == Vec3::ZERO {
        return g;
    }
    let to = v.position - x;
    let d = to.length();
    // Stop short of the VPL's own surface.
    if bvh.occluded(x, to / d, d - 2.0 * epsilon) {
        Vec3::ZERO
    } else {
        g
    }
}

/// Indirect irradiance at receiver `r` from one light's VPLs; shadow rays stop `epsilon` short.
pub fn irradiance_at(
    set: &VplSet,
    bvh: &SceneBvh,
    params: &GatherParams,
    r: &Receiver,
    epsilon: f32,
    evaluated: &mut u64,
) -> Vec3 {
    if set.is_empty() {
        return Vec3::ZERO;
    }
    let (x, n) = (r.position, r.normal);
    let n_samples = match params.samples_for(set.share) {
        u32::MAX => usize::MAX,
        n => n as usize,
    };
    if n_samples >= set.len() {
        *evaluated += set.len() as u64;
        return set.vpls.iter().map(|v| visible_term(bvh, v, x, n, epsilon)).sum();
    }
    let stream = Stream::new(params.seed, purpose::VPL_SELECT, set.key, r.key);
    let mut e = Vec3::ZERO;
    for i in 0..n_samples {
        let u = (i as f32 + stream.get(i as u32, 0)) / n_samples as f32;
        let k = set.pick(u);
        e += visible_term(bvh, &set.vpls[k], x, n, epsilon) / set.pdf[k];
    }
    *evaluated += n_samples as u64;
    e / n_samples as f32
}
