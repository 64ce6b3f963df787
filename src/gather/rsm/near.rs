//! One pixel's term g(p), the pixel a disc of its own area, and its near field, where the
//! pixel's square is integrated exactly by Lambert's polygon formula.

use std::f32::consts::PI;

use glam::Vec3;

use crate::gather::light::PixelLight;

/// One pixel's term g(p) at receiver (x, n), the pixel taken as a disc of its own area A_p:
/// (Φ_p/π)·[n_p·(x − x_p)]₊·[n·(x_p − x)]₊ / (d²·(d² + A_p/π)), d = ‖x − x_p‖. Within
/// d² < NEAR·A_p/π, where the disc's A_p/(π·d²) would darken it, the pixel's area is integrated
/// exactly instead (`near_term`).
#[inline(always)]
pub(in crate::gather) fn term(e: &PixelLight, x: Vec3, n: Vec3) -> Vec3 {
    let d = x - e.position;
    let d2 = d.length_squared();
    if d2 < NEAR * e.disc {
        return near_term(e, x, n);
    }
    let cos_r = -n.dot(d);
    if cos_r <= 0.0 {
        return Vec3::ZERO;
    }
    let cos_p = e.normal.dot(d);
    if cos_p <= 0.0 {
        return Vec3::ZERO;
    }
    e.flux_over_pi * (cos_p * cos_r / (d2 * (d2 + e.disc)))
}

/// Below √NEAR disc radii the disc form's bias A_p/(π·d²) exceeds 3%.
pub const NEAR: f32 = 32.0;

/// A receiver nearer the pixel's plane than 8 ulps of the coordinates lies on it as far as
/// f32 can tell (a texel clamped onto the edge two walls share): it counts as in the plane,
/// the edge-on limit (zero), so the result does not flip with a position's last bit between
/// backends. Just in front of the plane the square's form factor is ½ or more.
pub const ROUNDING: f32 = 8.0 * f32::EPSILON;

/// The pixel as a square of area A_p in its surface's plane, of radiosity B = Φ_p/A_p, by
/// Lambert's polygon formula ([physics](crate::physics), "Near field"): E = B·(1/2π)·Σ_i
/// θ_i·(n·ĝ_i), over the square's edges clipped to the receiver's hemisphere, θ_i the angle an
/// edge subtends at x and ĝ_i the unit normal of the plane through x and the edge.
#[cold]
pub(super) fn near_term(e: &PixelLight, x: Vec3, n: Vec3) -> Vec3 {
    let rounding = ROUNDING * x.abs().max(e.position.abs()).max_element();
    if e.normal.dot(x - e.position) <= rounding || e.disc <= 0.0 {
        return Vec3::ZERO;
    }
    // Half the side of a square of area A_p = π·disc.
    let h = 0.5 * (PI * e.disc).sqrt();
    // A square wholly behind the receiver's plane (a receiver just above its own surface's
    // pixels) has nothing left after the clip: its corners reach at most
    // h·(|n·t| + |n·b|) ≤ √2·h·√(1 − (n·n_p)²) in front of its centre, 1.5 for the rounding.
    let tilt = (1.0 - n.dot(e.normal).powi(2)).max(0.0).sqrt();
    if n.dot(e.position - x) + 1.5 * h * tilt < -2.0 * rounding {
        return Vec3::ZERO;
    }
    near_square(e, x, n, h)
}

/// `near_term`'s square of half side `h` by Lambert's polygon formula.
pub(super) fn near_square(e: &PixelLight, x: Vec3, n: Vec3, h: f32) -> Vec3 {
    let (t, b) = e.normal.any_orthonormal_pair();
    let square = [(-h, -h), (h, -h), (h, h), (-h, h)].map(|(u, v)| e.position + u * t + v * b - x);
    // B = (Φ/π)/disc over the square's form factor.
    e.flux_over_pi * (crate::direct::polygon::form_factor(&square, n) / e.disc)
}
