//! Conservative triangle coverage in texel space: which texel squares a UV triangle touches, and
//! where on the triangle a texel's samples fall.

use glam::{Vec2, Vec3};

/// Signed double area of (a, b, c).
#[inline]
pub fn cross2(a: Vec2, b: Vec2, c: Vec2) -> f32 {
    (b - a).perp_dot(c - a)
}

/// Barycentrics of `p` in triangle `t`, `None` for a degenerate triangle.
pub fn barycentric(p: Vec2, t: [Vec2; 3]) -> Option<Vec3> {
    let area = cross2(t[0], t[1], t[2]);
    if area.abs() < 1e-12 {
        return None;
    }
    let w0 = cross2(p, t[1], t[2]) / area;
    let w1 = cross2(t[0], p, t[2]) / area;
    Some(Vec3::new(w0, w1, 1.0 - w0 - w1))
}

/// Barycentrics inside the triangle with a small tolerance for points on shared edges.
pub fn inside(w: Vec3) -> bool {
    w.min_element() >= -1e-6
}

/// Closest point of triangle `t` to `p`, as barycentrics.
pub fn closest_barycentric(p: Vec2, t: [Vec2; 3]) -> Vec3 {
    if let Some(w) = barycentric(p, t)
        && inside(w)
    {
        return w;
    }
    let mut best = (f32::INFINITY, Vec3::new(1.0, 0.0, 0.0));
    for k in 0..3 {
        let (a, b) = (t[k], t[(k + 1) % 3]);
        let ab = b - a;
        let len2 = ab.length_squared();
        let s = if len2 > 0.0 {
            ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let d = (a + s * ab).distance_squared(p);
        if d < best.0 {
            let mut w = Vec3::ZERO;
            w[k] = 1.0 - s;
            w[(k + 1) % 3] = s;
            best = (d, w);
        }
    }
    best.1
}

/// Squared distance from `p` to triangle `t` (0 inside).
pub fn distance_squared(p: Vec2, t: [Vec2; 3]) -> f32 {
    let w = closest_barycentric(p, t);
    (w.x * t[0] + w.y * t[1] + w.z * t[2]).distance_squared(p)
}

/// True when the open texel square [x, x+1]×[y, y+1] and triangle `t` overlap with positive
/// area (separating axis test). Touching along an edge does not count, so a chart edge on a
/// texel boundary does not claim the texel beyond it.
pub fn square_overlaps(x: f32, y: f32, t: [Vec2; 3]) -> bool {
    Overlap::new(t).square(x, y)
}

/// `square_overlaps` of one triangle at many squares: its bounds and separating axes, with
/// the triangle's extent and tolerance along each, computed once.
pub struct Overlap {
    tmin: Vec2,
    tmax: Vec2,
    /// (axis, triangle's extent [t0, t1] along it, tolerance); edges of zero length have none.
    axes: [Option<(Vec2, f32, f32, f32)>; 3],
}

const OVERLAP_EPS: f32 = 1e-5;

impl Overlap {
    pub fn new(t: [Vec2; 3]) -> Self {
        let axes = std::array::from_fn(|k| {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let axis = (b - a).perp();
            (axis.length_squared() != 0.0).then(|| {
                let tri = [a.dot(axis), t[(k + 2) % 3].dot(axis)];
                (
                    axis,
                    tri[0].min(tri[1]),
                    tri[0].max(tri[1]),
                    OVERLAP_EPS * axis.length(),
                )
            })
        });
        Overlap {
            tmin: t[0].min(t[1]).min(t[2]),
            tmax: t[0].max(t[1]).max(t[2]),
            axes,
        }
    }

    /// True when the open square [x, x+1]×[y, y+1] and the triangle overlap with positive area.
    pub fn square(&self, x: f32, y: f32) -> bool {
        let (lo, hi) = (Vec2::new(x, y), Vec2::new(x + 1.0, y + 1.0));
        let (tmin, tmax) = (self.tmin, self.tmax);
        if tmax.x <= lo.x + OVERLAP_EPS
            || tmin.x >= hi.x - OVERLAP_EPS
            || tmax.y <= lo.y + OVERLAP_EPS
            || tmin.y >= hi.y - OVERLAP_EPS
        {
            return false;
        }
        let corners = [lo, Vec2::new(hi.x, lo.y), hi, Vec2::new(lo.x, hi.y)];
        for &(axis, t0, t1, tol) in self.axes.iter().flatten() {
            let (mut s0, mut s1) = (f32::INFINITY, f32::NEG_INFINITY);
            for c in corners {
                let d = c.dot(axis);
                s0 = s0.min(d);
                s1 = s1.max(d);
            }
            if s1 <= t0 + tol || s0 >= t1 - tol {
                return false;
            }
        }
        true
    }
}

/// The part of triangle `t` inside the texel square [x, x+1]×[y, y+1] (Sutherland–Hodgman
/// against the square's four sides): its area and the centroid of that polygon, `None` where
/// they do not overlap.
pub fn clip_to_square(x: f32, y: f32, t: [Vec2; 3]) -> Option<(f32, Vec2)> {
    // A triangle clipped by four half-planes has at most 7 vertices.
    let mut poly: Vec<Vec2> = t.to_vec();
    let sides: [(Vec2, f32); 4] = [
        (Vec2::X, x),
        (Vec2::NEG_X, -(x + 1.0)),
        (Vec2::Y, y),
        (Vec2::NEG_Y, -(y + 1.0)),
    ];
    for (n, c) in sides {
        let inside = |p: Vec2| p.dot(n) >= c;
        let mut out = Vec::with_capacity(poly.len() + 1);
        for (k, &a) in poly.iter().enumerate() {
            let b = poly[(k + 1) % poly.len()];
            if inside(a) {
                out.push(a);
            }
            if inside(a) != inside(b) {
                let s = (c - a.dot(n)) / (b - a).dot(n);
                out.push(a + s * (b - a));
            }
        }
        poly = out;
        if poly.len() < 3 {
            return None;
        }
    }
    // The polygon's area and centroid from its fan of triangles (shoelace).
    let (mut area2, mut moment) = (0.0, Vec2::ZERO);
    for k in 1..poly.len() - 1 {
        let a = cross2(poly[0], poly[k], poly[k + 1]);
        area2 += a;
        moment += a * (poly[0] + poly[k] + poly[k + 1]);
    }
    (area2.abs() > 1e-12).then(|| (area2.abs() / 2.0, moment / (3.0 * area2)))
}

/// Calls `f(x, y)` for every texel of a `width × height` page that triangle `t` (in texel
/// units) overlaps.
pub fn for_each_texel(t: [Vec2; 3], width: u32, height: u32, mut f: impl FnMut(u32, u32)) {
    if !t.iter().all(|v| v.is_finite()) || cross2(t[0], t[1], t[2]).abs() < 1e-12 {
        return;
    }
    let tmin = t[0].min(t[1]).min(t[2]);
    let tmax = t[0].max(t[1]).max(t[2]);
    let x0 = tmin.x.floor().max(0.0) as u32;
    let y0 = tmin.y.floor().max(0.0) as u32;
    let x1 = (tmax.x.ceil().min(width as f32) as u32).min(width);
    let y1 = (tmax.y.ceil().min(height as f32) as u32).min(height);
    let overlap = Overlap::new(t);
    for y in y0..y1 {
        for x in x0..x1 {
            if overlap.square(x as f32, y as f32) {
                f(x, y);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn right_triangle_coverage_is_conservative_and_tight() {
        // Covers the lower-left half of a 4×4 block.
        let t = [Vec2::new(0.0, 0.0), Vec2::new(4.0, 0.0), Vec2::new(0.0, 4.0)];
        let mut hits = Vec::new();
        for_each_texel(t, 8, 8, |x, y| hits.push((x, y)));
        // Texels with x + y <= 3 overlap the open triangle; (0,4) only touches along an edge.
        let expected: Vec<_> = (0..4)
            .flat_map(|y| (0..4).map(move |x| (x, y)))
            .filter(|(x, y)| x + y <= 3)
            .collect();
        assert_eq!(hits, expected);
    }

    #[test]
    fn a_clipped_triangle_keeps_the_area_and_centroid_inside_the_square() {
        // The square's lower-left half: area ½, centroid (⅓, ⅓) of the square's corner.
        let half = [Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(0.0, 1.0)];
        let (a, c) = clip_to_square(0.0, 0.0, half).unwrap();
        assert!((a - 0.5).abs() < 1e-6 && (c - Vec2::splat(1.0 / 3.0)).length() < 1e-6);
        // A large triangle covering the whole square: area 1, centroid at its centre, either
        // winding.
        let big = [Vec2::new(-5.0, -5.0), Vec2::new(10.0, -5.0), Vec2::new(-5.0, 10.0)];
        for t in [big, [big[0], big[2], big[1]]] {
            let (a, c) = clip_to_square(
                2.0,
                3.0,
                [
                    t[0] + Vec2::new(2.0, 3.0),
                    t[1] + Vec2::new(2.0, 3.0),
                    t[2] + Vec2::new(2.0, 3.0),
                ],
            )
            .unwrap();
            assert!(
                (a - 1.0).abs() < 1e-5 && (c - Vec2::new(2.5, 3.5)).length() < 1e-5,
                "{a} {c}"
            );
        }
        // A strip y ≤ 0.25 across the square: area ¼, centroid (½, ⅛).
        let strip = [Vec2::new(-4.0, -8.0), Vec2::new(4.0, 0.25), Vec2::new(-4.0, 0.25)];
        let (a, c) = clip_to_square(0.0, 0.0, strip).unwrap();
        let exact = {
            // The part of the square under both y ≤ 0.25 and the triangle's slanted edge.
            let mut n = 0usize;
            let mut sum = Vec2::ZERO;
            for i in 0..400 {
                for j in 0..400 {
                    let p = Vec2::new((i as f32 + 0.5) / 400.0, (j as f32 + 0.5) / 400.0);
                    if barycentric(p, strip).is_some_and(inside) {
                        n += 1;
                        sum += p;
                    }
                }
            }
            (n as f32 / 160_000.0, sum / n as f32)
        };
        assert!(
            (a - exact.0).abs() < 2e-3 && (c - exact.1).length() < 2e-3,
            "{a} {c} {exact:?}"
        );
        // Disjoint: nothing.
        assert!(clip_to_square(5.0, 5.0, half).is_none());
    }

    #[test]
    fn closest_point_of_outside_point_lies_on_edge() {
        let t = [Vec2::new(0.0, 0.0), Vec2::new(2.0, 0.0), Vec2::new(0.0, 2.0)];
        let w = closest_barycentric(Vec2::new(2.0, 2.0), t);
        let p = w.x * t[0] + w.y * t[1] + w.z * t[2];
        assert!((p - Vec2::new(1.0, 1.0)).length() < 1e-6);
        assert!((distance_squared(Vec2::new(2.0, 2.0), t) - 2.0).abs() < 1e-5);
    }
}
