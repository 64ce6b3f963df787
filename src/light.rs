//! Punctual light models from KHR_lights_punctual: emission toward a direction, the spot cone and
//! the range window. Formulas: [physics](crate::physics), "Direct irradiance".

use glam::Vec3;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum LightKind {
    Point,
    Spot {
        inner_cone_angle: f32,
        outer_cone_angle: f32,
    },
    Directional,
    /// A Lambertian emitter element (a virtual light on an emissive surface): intensity
    /// I·cosθ about `direction`, on both sides when `two_sided`.
    Cosine {
        two_sided: bool,
    },
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Light {
    pub name: String,
    pub kind: LightKind,
    /// World position (unused for directional lights).
    #[serde(skip)]
    pub position: Vec3,
    /// Unit direction the light points in (world −Z of its node). Directional light travels along it.
    #[serde(skip)]
    pub direction: Vec3,
    /// Linear RGB colour.
    pub color: [f32; 3],
    /// Candela for point and spot lights, lux for directional lights.
    pub intensity: f32,
    pub range: Option<f32>,
    /// Its index in the glTF's `KHR_lights_punctual` lights (`None` for an emitter's VPLs).
    #[serde(skip)]
    pub gltf_light: Option<usize>,
}

impl Light {
    pub fn color(&self) -> Vec3 {
        Vec3::from(self.color)
    }

    /// Spot cone factor t² for a unit direction `to_point` leaving the light, t = clamp((cos θ − cos θ_outer)/(cos θ_inner − cos θ_outer), 0, 1).
    pub fn cone_factor(&self, to_point: Vec3) -> f32 {
        match self.kind {
            LightKind::Spot {
                inner_cone_angle,
                outer_cone_angle,
            } => {
                let cos_outer = outer_cone_angle.cos();
                let cos_inner = inner_cone_angle.cos();
                let cos_theta = to_point.dot(self.direction);
                let t = if cos_inner - cos_outer > 1e-6 {
                    ((cos_theta - cos_outer) / (cos_inner - cos_outer)).clamp(0.0, 1.0)
                } else if cos_theta >= cos_outer {
                    1.0
                } else {
                    0.0
                };
                t * t
            }
            _ => 1.0,
        }
    }

    /// Range window W(d) = clamp(1 − (d/range)⁴, 0, 1), only when range is set (glTF's recommended window).
    pub fn range_window(&self, distance: f32) -> f32 {
        match self.range {
            Some(r) if r > 0.0 => {
                let q = distance / r;
                (1.0 - q * q * q * q).clamp(0.0, 1.0)
            }
            _ => 1.0,
        }
    }

    /// Radiant intensity I·c·cone (candela, RGB) toward unit direction `to_point`; I·c·cosθ for
    /// a cosine emitter.
    pub fn intensity_toward(&self, to_point: Vec3) -> Vec3 {
        let factor = match self.kind {
            LightKind::Cosine { two_sided } => {
                let c = self.direction.dot(to_point);
                if two_sided { c.abs() } else { c.max(0.0) }
            }
            _ => self.cone_factor(to_point),
        };
        self.color() * (self.intensity * factor)
    }

    pub fn is_directional(&self) -> bool {
        matches!(self.kind, LightKind::Directional)
    }

    /// Light whose emission is zero everywhere contributes nothing and is skipped.
    pub fn is_black(&self) -> bool {
        self.intensity <= 0.0 || self.color().max_element() <= 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spot() -> Light {
        Light {
            name: "s".into(),
            kind: LightKind::Spot {
                inner_cone_angle: 0.2,
                outer_cone_angle: 0.5,
            },
            position: Vec3::ZERO,
            direction: Vec3::NEG_Y,
            color: [1.0; 3],
            intensity: 1.0,
            range: Some(10.0),
            gltf_light: None,
        }
    }

    #[test]
    fn cone_is_one_inside_zero_outside_and_squared_between() {
        let l = spot();
        assert_eq!(l.cone_factor(Vec3::NEG_Y), 1.0);
        let outside = Vec3::new(0.6f32.sin(), -0.6f32.cos(), 0.0);
        assert_eq!(l.cone_factor(outside), 0.0);
        let a = 0.35f32;
        let mid = Vec3::new(a.sin(), -a.cos(), 0.0);
        let t = (a.cos() - 0.5f32.cos()) / (0.2f32.cos() - 0.5f32.cos());
        assert!((l.cone_factor(mid) - t * t).abs() < 1e-6);
    }

    #[test]
    fn range_window_matches_formula() {
        let l = spot();
        assert_eq!(l.range_window(0.0), 1.0);
        assert!((l.range_window(5.0) - (1.0 - 0.0625)).abs() < 1e-6);
        assert_eq!(l.range_window(12.0), 0.0);
    }
}
