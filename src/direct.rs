//! Direct irradiance at texel samples from punctual lights, with BVH shadow rays.
//! PHYSICS.md, "Direct irradiance": E = I·c·[n·l]₊·V·W(d)/d² (point, spot × cone t²) and
//! E = E⊥·c·[n·(−dir)]₊·V (directional).

use glam::Vec3;
use rayon::prelude::*;

use crate::bvh::SceneBvh;
use crate::light::Light;
use crate::texels::Texels;

/// Irradiance from `light` on the front side of a surface at `x` (already lifted off the
/// surface) with shading normal `n` and geometric normal `ng`.
pub fn irradiance_one_side(light: &Light, bvh: &SceneBvh, x: Vec3, n: Vec3, ng: Vec3) -> Vec3 {
    if light.is_directional() {
        let l = -light.direction;
        // Light arriving from behind the face is received by the back face, not this one.
        if ng.dot(l) <= 0.0 {
            return Vec3::ZERO;
        }
        let cos = n.dot(l);
        if cos <= 0.0 || bvh.occluded(x, l, f32::INFINITY) {
            return Vec3::ZERO;
        }
        return light.color() * (light.intensity * cos);
    }
    let to_light = light.position - x;
    let d2 = to_light.length_squared();
    if d2 <= 0.0 {
        return Vec3::ZERO;
    }
    let d = d2.sqrt();
    let l = to_light / d;
    if ng.dot(l) <= 0.0 {
        return Vec3::ZERO;
    }
    let cos = n.dot(l);
    let window = light.range_window(d);
    if cos <= 0.0 || window <= 0.0 {
        return Vec3::ZERO;
    }
    let intensity = light.intensity_toward(-l);
    if intensity == Vec3::ZERO || bvh.occluded(x, l, d * (1.0 - 1e-5)) {
        return Vec3::ZERO;
    }
    intensity * (cos * window / d2)
}

/// Irradiance stored by a texel sample: the front side, plus the back side for double-sided
/// materials (engines read one lightmap for both faces).
pub fn irradiance(light: &Light, bvh: &SceneBvh, texels: &Texels, s: usize, epsilon: f32) -> Vec3 {
    let (x, n, ng) = (texels.position[s], texels.normal[s], texels.geometric_normal[s]);
    let mut e = irradiance_one_side(light, bvh, x, n, ng);
    if texels.double_sided[s] {
        e += irradiance_one_side(light, bvh, x - 2.0 * epsilon * ng, -n, -ng);
    }
    e
}

/// Direct irradiance of every sample, summed over lights, and each light's share.
pub fn bake_direct(lights: &[Light], bvh: &SceneBvh, texels: &Texels, progress: &dyn Fn(u64)) -> Vec<Vec<Vec3>> {
    lights
        .iter()
        .map(|light| {
            let out: Vec<Vec3> = (0..texels.sample_count())
                .into_par_iter()
                .with_min_len(256)
                .map(|s| irradiance(light, bvh, texels, s, texels.epsilon))
                .collect();
            progress(texels.sample_count() as u64);
            out
        })
        .collect()
}
