//! Lambert's formula: the irradiance at x (normal n) from a uniform Lambertian polygon of
//! radiance L, its vertices a_i taken relative to x and clipped to the hemisphere n·a ≥ 0,
//!
//!   E = L · ½ · |Σ_i θ_i · (n · ĝ_i)|,  θ_i = atan2(‖a_i × a_{i+1}‖, a_i · a_{i+1}),
//!   ĝ_i = (a_i × a_{i+1})/‖a_i × a_{i+1}‖
//!
//! ([physics](crate::physics), "Near field" and "Emissive surfaces"). `form_factor` returns
//! E/(πL), the polygon's point-to-polygon form factor.

use std::f32::consts::TAU;

use glam::Vec3;

/// The form factor from (x, n) to the convex polygon `v` (vertices relative to x), clipped to
/// x's hemisphere.
pub fn form_factor<const N: usize>(v: &[Vec3; N], n: Vec3) -> f32 {
    let mut clipped = [Vec3::ZERO; 8];
    let count = clip_to_hemisphere(v, n, &mut clipped);
    let polygon = &clipped[..count];
    let edges = (0..polygon.len()).map(|i| (polygon[i], polygon[(i + 1) % polygon.len()]));
    form_factor_of_edges(edges, n)
}

/// Lambert's sum over a closed outline's edges (a, c), relative to x: F = |Σ θ·n·ĝ| / 2π, θ
/// the angle the edge subtends and ĝ the unit normal of the plane through x and the edge. Every
/// vertex must lie in x's hemisphere.
pub fn form_factor_of_edges(edges: impl IntoIterator<Item = (Vec3, Vec3)>, n: Vec3) -> f32 {
    let mut f = 0.0;
    for (a, c) in edges {
        let g = a.cross(c);
        let len = g.length();
        if len > 0.0 {
            // θ = atan2(|a×c|, a·c): acos of a cosine near 1 would lose small angles.
            f += len.atan2(a.dot(c)) * n.dot(g) / len;
        }
    }
    f.abs() / TAU
}

/// The convex polygon `v` cut to n·v ≥ 0 into `out` (N + 1 vertices at most); its length.
fn clip_to_hemisphere<const N: usize>(v: &[Vec3; N], n: Vec3, out: &mut [Vec3; 8]) -> usize {
    debug_assert!(N < 8);
    let mut count = 0;
    for i in 0..N {
        let (a, c) = (v[i], v[(i + 1) % N]);
        let (da, dc) = (n.dot(a), n.dot(c));
        if da >= 0.0 {
            out[count] = a;
            count += 1;
        }
        if (da >= 0.0) != (dc >= 0.0) {
            out[count] = a + (c - a) * (da / (da - dc));
            count += 1;
        }
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(a: f32, centre: Vec3, u: Vec3, v: Vec3) -> [Vec3; 4] {
        [(-a, -a), (a, -a), (a, a), (-a, a)].map(|(s, t)| centre + s * u + t * v)
    }

    /// A square of side 2a centred over x at height h, parallel to the receiver, against the
    /// rectangle formula of src/physics.md.
    #[test]
    fn a_square_overhead_matches_the_rectangle_formula() {
        let (a, h) = (0.7f32, 1.3f32);
        let f = form_factor(&square(a, Vec3::new(0.0, h, 0.0), Vec3::X, Vec3::Z), Vec3::Y);
        let exact = crate::testing::closed_form::rectangle_factor(-a as f64, a as f64, -a as f64, a as f64, h as f64);
        assert!((f as f64 / exact - 1.0).abs() < 1e-5, "{f} vs {exact}");
    }

    /// Only what lies above the receiver's plane counts: a vertical square straddling it sees
    /// the receiver as its upper half does, and one below it not at all.
    #[test]
    fn the_horizon_clips() {
        let straddling = form_factor(&square(0.5, Vec3::new(0.0, 0.0, 1.0), Vec3::X, Vec3::Y), Vec3::Y);
        let upper = form_factor(
            &[
                Vec3::new(-0.5, 0.0, 1.0),
                Vec3::new(0.5, 0.0, 1.0),
                Vec3::new(0.5, 0.5, 1.0),
                Vec3::new(-0.5, 0.5, 1.0),
            ],
            Vec3::Y,
        );
        assert!(
            straddling > 0.01 && (straddling / upper - 1.0).abs() < 1e-6,
            "{straddling} vs {upper}"
        );
        let below = form_factor(&square(0.5, Vec3::new(0.0, -1.0, 1.0), Vec3::X, Vec3::Y), Vec3::Y);
        assert_eq!(below, 0.0);
    }
}
