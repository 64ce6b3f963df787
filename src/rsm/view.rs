//! RSM cameras. A spot light gets one perspective face covering its cone, a directional light
//! one orthographic face fitted to the scene bounds, a point light (or a spot wider than 60°)
//! the six faces of a cube. Pixel (i, j) has image-plane coordinates
//! a = (2(i + ½)/N − 1)·s along `right` and b = (1 − 2(j + ½)/N)·s along `up`, row 0 at the top;
//! s is tan(half angle) for perspective faces and the half extent for orthographic ones.

use glam::{Vec2, Vec3};

use crate::light::{Light, LightKind};
use crate::scene::Bounds;

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Projection {
    Perspective { tan_half: f32 },
    Orthographic { half_extent: f32 },
}

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RsmFace {
    /// Light position (perspective) or the centre of the plane rays start from (orthographic).
    pub origin: Vec3,
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    pub projection: Projection,
    pub size: u32,
}

impl RsmFace {
    fn scale(&self) -> f32 {
        match self.projection {
            Projection::Perspective { tan_half } => tan_half,
            Projection::Orthographic { half_extent } => half_extent,
        }
    }

    /// Image-plane coordinates (a, b) of continuous pixel coordinates (px, py).
    pub fn plane_coords(&self, px: f32, py: f32) -> Vec2 {
        let n = self.size as f32;
        let s = self.scale();
        Vec2::new((2.0 * px / n - 1.0) * s, (1.0 - 2.0 * py / n) * s)
    }

    /// Ray through the continuous pixel position (px, py): origin and unit direction.
    pub fn ray(&self, px: f32, py: f32) -> (Vec3, Vec3) {
        let ab = self.plane_coords(px, py);
        match self.projection {
            Projection::Perspective { .. } => {
                let d = self.forward + ab.x * self.right + ab.y * self.up;
                (self.origin, d.normalize())
            }
            Projection::Orthographic { .. } => (self.origin + ab.x * self.right + ab.y * self.up, self.forward),
        }
    }

    /// Continuous pixel coordinates of world point `x`, `None` when it is not in front of a
    /// perspective face. The result may lie outside the image.
    pub fn project(&self, x: Vec3) -> Option<Vec2> {
        let d = x - self.origin;
        let (a, b) = match self.projection {
            Projection::Perspective { tan_half } => {
                let z = d.dot(self.forward);
                if z <= 1e-12 * d.length() {
                    return None;
                }
                (d.dot(self.right) / (z * tan_half), d.dot(self.up) / (z * tan_half))
            }
            Projection::Orthographic { half_extent } => (d.dot(self.right) / half_extent, d.dot(self.up) / half_extent),
        };
        let n = self.size as f32;
        Some(Vec2::new((a + 1.0) * 0.5 * n, (1.0 - b) * 0.5 * n))
    }

    /// A_p/π of the disc that regularises pixel `p` ([physics](crate::physics), "Near field"):
    /// A_p = A⊥/max(cos θ_p, 0.1), its footprint A⊥ spread over the surface it lies on, θ_p
    /// between the surface's normal and the light's ray.
    pub fn disc(&self, p: &super::RsmPixel) -> f32 {
        let ray = match self.projection {
            Projection::Perspective { .. } => (p.position - self.origin).normalize_or_zero(),
            Projection::Orthographic { .. } => self.forward,
        };
        p.footprint / (std::f32::consts::PI * p.normal.dot(ray).abs().max(0.1))
    }

    /// Area of one pixel perpendicular to the light, for orthographic faces.
    pub fn ortho_pixel_area(&self) -> f32 {
        let side = 2.0 * self.scale() / self.size as f32;
        side * side
    }
}

/// The six faces of a cube around `origin`.
pub fn cube_faces(origin: Vec3, size: u32) -> Vec<RsmFace> {
    [
        (Vec3::X, Vec3::Y),
        (Vec3::NEG_X, Vec3::Y),
        (Vec3::Y, Vec3::Z),
        (Vec3::NEG_Y, Vec3::NEG_Z),
        (Vec3::Z, Vec3::Y),
        (Vec3::NEG_Z, Vec3::Y),
    ]
    .into_iter()
    .map(|(forward, up)| RsmFace {
        origin,
        forward,
        right: forward.cross(up),
        up,
        projection: Projection::Perspective { tan_half: 1.0 },
        size,
    })
    .collect()
}

/// Widest spot cone still rendered as a single perspective face.
pub const MAX_PERSPECTIVE_HALF_ANGLE: f32 = std::f32::consts::FRAC_PI_3;

/// The RSM faces of `light` for a scene with `bounds`.
pub fn faces_for_light(light: &Light, bounds: &Bounds, size: u32) -> Vec<RsmFace> {
    match light.kind {
        LightKind::Spot { outer_cone_angle, .. } if outer_cone_angle <= MAX_PERSPECTIVE_HALF_ANGLE => {
            let forward = light.direction;
            let (right, up) = basis(forward);
            vec![RsmFace {
                origin: light.position,
                forward,
                right,
                up,
                projection: Projection::Perspective {
                    tan_half: outer_cone_angle.tan(),
                },
                size,
            }]
        }
        LightKind::Spot { .. } | LightKind::Point => cube_faces(light.position, size),
        LightKind::Cosine { two_sided } => {
            // A cube turned to the emitter's normal; one-sided emitters skip the face behind.
            let n = light.direction;
            let (t, b) = basis(n);
            let mut faces = Vec::new();
            for (forward, up) in [(n, b), (t, n), (-t, n), (b, n), (-b, n), (-n, b)] {
                if forward == -n && !two_sided {
                    continue;
                }
                faces.push(RsmFace {
                    origin: light.position,
                    forward,
                    right: forward.cross(up),
                    up,
                    projection: Projection::Perspective { tan_half: 1.0 },
                    size,
                });
            }
            faces
        }
        LightKind::Directional => {
            let forward = light.direction;
            let (right, up) = basis(forward);
            let c = bounds.center();
            let half_extent = bounds
                .corners()
                .iter()
                .map(|p| (p - c).dot(right).abs().max((p - c).dot(up).abs()))
                .fold(0.0f32, f32::max)
                .max(1e-6)
                * 1.000_1;
            vec![RsmFace {
                origin: c - forward * bounds.diagonal().max(1e-6),
                forward,
                right,
                up,
                projection: Projection::Orthographic { half_extent },
                size,
            }]
        }
    }
}

/// The orthographic face of directional `light` fitted to `fit` (the lit geometry), its rays
/// starting outside the whole scene (`scene`) so nothing in front of the fitted region is missed.
pub fn fit_directional(light: &Light, fit: &Bounds, scene: &Bounds, size: u32) -> Vec<RsmFace> {
    let mut faces = faces_for_light(light, fit, size);
    if let Some(f) = faces.first_mut() {
        let c = fit.center();
        f.origin = c - f.forward * (scene.diagonal() + (c - scene.center()).length()).max(1e-6);
    }
    faces
}

/// A right-handed (right, up) pair perpendicular to `forward`, with up as close to +Y as it can be.
fn basis(forward: Vec3) -> (Vec3, Vec3) {
    let helper = if forward.y.abs() < 0.999 { Vec3::Y } else { Vec3::Z };
    let right = forward.cross(helper).normalize();
    let up = right.cross(forward);
    (right, up)
}
