//! Tetrahedra against boxes and triangles, by the separating axis theorem: two convex bodies are
//! apart exactly when their projections onto some axis are, and for a tetrahedron and a
//! triangle the axes to try are the four face normals, the triangle's normal and the 6 × 3
//! cross products of their edges. Every test is conservative: bodies closer than `margin` on
//! every axis count as touching.

use glam::Vec3;

#[derive(Clone, Copy, Debug)]
pub struct Tetrahedron {
    vertices: [Vec3; 4],
    /// Outward unit face normals n and offsets n·v of the face's vertices.
    faces: [(Vec3, f32); 4],
    lo: Vec3,
    hi: Vec3,
}

const EDGES: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

impl Tetrahedron {
    /// The tetrahedron with these corners, or `None` where it is flat.
    pub fn new(vertices: [Vec3; 4]) -> Option<Self> {
        let [e1, e2, e3] = [1, 2, 3].map(|i| vertices[i] - vertices[0]);
        if e1.dot(e2.cross(e3)).abs() <= 1e-6 * e1.length() * e2.length() * e3.length() {
            return None;
        }
        let centroid = vertices.iter().sum::<Vec3>() / 4.0;
        let mut faces = [(Vec3::ZERO, 0.0); 4];
        for (f, face) in faces.iter_mut().enumerate() {
            // Face f leaves out vertex f.
            let [a, b, c] = [(f + 1) % 4, (f + 2) % 4, (f + 3) % 4].map(|i| vertices[i]);
            let mut n = (b - a).cross(c - a).try_normalize()?;
            if n.dot(centroid - a) > 0.0 {
                n = -n;
            }
            *face = (n, n.dot(a));
        }
        let lo = vertices.iter().fold(Vec3::splat(f32::INFINITY), |m, &v| m.min(v));
        let hi = vertices.iter().fold(Vec3::splat(f32::NEG_INFINITY), |m, &v| m.max(v));
        Some(Tetrahedron {
            vertices,
            faces,
            lo,
            hi,
        })
    }

    /// True when the box [lo, hi] lies farther than `margin` outside one of the tetrahedron's
    /// faces or its bounds.
    pub fn misses_box(&self, lo: Vec3, hi: Vec3, margin: f32) -> bool {
        if (lo - self.hi).max_element() > margin || (self.lo - hi).max_element() > margin {
            return true;
        }
        self.faces.iter().any(|&(n, d)| {
            // The box corner deepest along −n.
            let p = Vec3::select(n.cmpgt(Vec3::ZERO), lo, hi);
            n.dot(p) - d > margin
        })
    }

    /// True when triangle `t` lies farther than `margin` from the tetrahedron.
    pub fn misses_triangle(&self, t: [Vec3; 3], margin: f32) -> bool {
        // The tetrahedron's faces.
        if self
            .faces
            .iter()
            .any(|&(n, d)| t.iter().all(|&p| n.dot(p) - d > margin))
        {
            return true;
        }
        let edges = [t[1] - t[0], t[2] - t[1], t[0] - t[2]];
        // The triangle's plane.
        if let Some(m) = edges[0].cross(edges[1]).try_normalize()
            && self.apart(m, &t, margin)
        {
            return true;
        }
        // Edge against edge.
        EDGES.iter().any(|&(i, j)| {
            let e = self.vertices[j] - self.vertices[i];
            edges.iter().any(|f| {
                e.cross(*f)
                    .try_normalize()
                    .is_some_and(|axis| self.apart(axis, &t, margin))
            })
        })
    }

    /// True when the projections of the tetrahedron and `t` onto unit `axis` are more than
    /// `margin` apart.
    fn apart(&self, axis: Vec3, t: &[Vec3; 3], margin: f32) -> bool {
        let span = |points: &mut dyn Iterator<Item = f32>| {
            points.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)))
        };
        let (a_lo, a_hi) = span(&mut self.vertices.iter().map(|v| axis.dot(*v)));
        let (b_lo, b_hi) = span(&mut t.iter().map(|v| axis.dot(*v)));
        b_lo - a_hi > margin || a_lo - b_hi > margin
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit() -> Tetrahedron {
        Tetrahedron::new([Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z]).unwrap()
    }

    /// The tests against a dense grid of points: a triangle or box that holds a point inside
    /// the tetrahedron is never missed, and one far from every such point is.
    #[test]
    fn misses_exactly_what_lies_apart() {
        let tet = unit();
        let inside = |p: Vec3| p.min_element() >= 0.0 && p.x + p.y + p.z <= 1.0;
        // A small triangle around c: it overlaps where c is inside (it is 0.02 across).
        let around = |c: Vec3| {
            [
                c + Vec3::new(0.01, 0.0, 0.0),
                c + Vec3::new(0.0, 0.01, 0.0),
                c - Vec3::new(0.0, 0.0, 0.01),
            ]
        };
        let mut apart = 0;
        for i in 0..24 {
            for j in 0..24 {
                for k in 0..24 {
                    let c = Vec3::new(i as f32, j as f32, k as f32) / 16.0 - Vec3::splat(0.2);
                    let t = around(c);
                    if inside(c) {
                        assert!(!tet.misses_triangle(t, 0.0), "{c}");
                        assert!(!tet.misses_box(c - 0.01, c + 0.01, 0.0), "{c}");
                    }
                    // Farther than the triangle's size from the tetrahedron (the distance to
                    // the slanted face is (x + y + z − 1)/√3).
                    let far = c.min_element() < -0.05 || (c.x + c.y + c.z - 1.0) / 3f32.sqrt() > 0.05;
                    if far {
                        apart += 1;
                        assert!(tet.misses_triangle(t, 0.0), "{c}");
                        assert!(tet.misses_box(c - 0.01, c + 0.01, 0.0), "{c}");
                    }
                }
            }
        }
        assert!(apart > 5000, "{apart}");
    }

    /// Random triangles around the tetrahedron: none that holds a point inside it is missed,
    /// and the edge-against-edge axes separate some that the face and plane axes cannot.
    #[test]
    fn no_overlapping_triangle_is_missed() {
        let tet = unit();
        let strictly_inside = |p: Vec3| p.min_element() > 1e-4 && p.x + p.y + p.z < 1.0 - 1e-4;
        let mut rand = crate::testing::uniforms(5);
        let (mut by_edges, mut overlapping) = (0, 0);
        for _ in 0..4000 {
            let c = Vec3::new(rand(), rand(), rand()) * 1.6 - Vec3::splat(0.3);
            let mut corner = || c + (Vec3::new(rand(), rand(), rand()) - 0.5) * 0.8;
            let t = [corner(), corner(), corner()];
            let overlaps = (0..=40).any(|i| {
                (0..=40 - i).any(|j| {
                    let (u, v) = (i as f32 / 40.0, j as f32 / 40.0);
                    strictly_inside(t[0] + u * (t[1] - t[0]) + v * (t[2] - t[0]))
                })
            });
            let missed = tet.misses_triangle(t, 0.0);
            assert!(!(overlaps && missed), "{t:?} overlaps but is missed");
            overlapping += usize::from(overlaps);
            let m = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
            let by_faces =
                tet.faces.iter().any(|&(n, d)| t.iter().all(|&p| n.dot(p) - d > 0.0)) || tet.apart(m, &t, 0.0);
            by_edges += usize::from(missed && !by_faces);
        }
        assert!(overlapping > 500, "{overlapping}");
        assert!(by_edges > 10, "edge axes separated {by_edges}");
    }

    /// A margin makes a nearby triangle count as touching.
    #[test]
    fn a_margin_counts_near_triangles_as_touching() {
        let tet = unit();
        let below = [
            Vec3::new(0.2, 0.2, -0.01),
            Vec3::new(0.4, 0.2, -0.01),
            Vec3::new(0.2, 0.4, -0.01),
        ];
        assert!(tet.misses_triangle(below, 0.005));
        assert!(!tet.misses_triangle(below, 0.02));
        assert!(Tetrahedron::new([Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0)]).is_none());
    }
}
