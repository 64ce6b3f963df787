//! The default texel density: one that holds as a scene grows.
//!
//! Fitting everything on one page gives a density that falls with the scene's extent: a level
//! of 36 rooms gets a 36th of one room's texels per square metre. Instead the density follows
//! the scene's objects. With A_w the area-weighted median of the instances' surface areas (the
//! size of the object that holds the middle of the scene's surface, so a few large or many
//! small objects do not move it), the default gives such an object a 25th of a page:
//!
//!   d_obj = page · √(OBJECT_SHARE / A_w),  d = min(max(d_obj, d_fit), d_cap),
//!
//! raised to the one-page density d_fit where that is higher (a scene whose median object
//! holds more than about a fifteenth of its surface, such as a single room, fills one page), and at most d_cap = √(TEXEL_CAP / A), A the whole surface, so the texel count,
//! and with it time and memory, stays bounded. Tiling a scene leaves A_w, and so the density,
//! unchanged; the pages follow the texels. There is no floor in texels per metre: glTF's unit
//! is the metre, but scenes drawn in other units (the default scene's room is 555 across) are
//! common, and a floor would give them millions of texels.

use crate::scene::Scene;

/// The share of a page the median object's charts get at the default density.
pub const OBJECT_SHARE: f32 = 0.04;

/// The most texels the default density lays out.
pub const TEXEL_CAP: f32 = 4.0e6;

/// World surface area of each instance, scaled by its lightmap scale² (the area its charts
/// take at a given density).
pub fn charted_areas(scene: &Scene) -> Vec<f64> {
    scene
        .instances
        .iter()
        .map(|inst| {
            let area: f64 = (0..inst.triangles.len())
                .map(|t| {
                    let [a, b, c] = inst.triangle_positions(t);
                    0.5 * (b - a).cross(c - a).length() as f64
                })
                .sum();
            area * (inst.lightmap_scale as f64).powi(2)
        })
        .collect()
}

/// A_w: the area of the instance at which half of the scene's surface lies in instances no
/// larger (0 for an empty scene).
pub fn median_object_area(areas: &[f64]) -> f64 {
    let mut sorted: Vec<f64> = areas.iter().copied().filter(|a| *a > 0.0).collect();
    sorted.sort_by(f64::total_cmp);
    let total: f64 = sorted.iter().sum();
    let mut acc = 0.0;
    for a in &sorted {
        acc += a;
        if acc >= 0.5 * total {
            return *a;
        }
    }
    0.0
}

/// What the default density is and what set it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Derived {
    pub texels_per_metre: f32,
    /// True where the texel cap held it under d_obj.
    pub capped: bool,
}

/// The default density for pages of `page` texels, given the one-page density `fit`.
pub fn derive(scene: &Scene, page: u32, fit: f32) -> Derived {
    let areas = charted_areas(scene);
    let median = median_object_area(&areas);
    let total: f64 = areas.iter().sum();
    if median <= 0.0 || total <= 0.0 {
        return Derived {
            texels_per_metre: fit,
            capped: false,
        };
    }
    let object = page as f32 * (OBJECT_SHARE / median as f32).sqrt();
    let cap = (TEXEL_CAP as f64 / total).sqrt() as f32;
    let wanted = object.max(fit);
    Derived {
        texels_per_metre: wanted.min(cap).max(fit.min(cap)),
        capped: cap < object,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The area-weighted median is the size of the object that holds the middle of the
    /// surface: one big floor among many small props sets it, and copies of a scene keep it.
    #[test]
    fn the_median_object_is_the_one_holding_the_middle_of_the_surface() {
        assert_eq!(median_object_area(&[0.01, 0.02, 0.03, 10.0]), 10.0);
        assert_eq!(median_object_area(&[1.0, 1.0, 2.0, 2.0]), 2.0);
        let one = [3.0, 9.6];
        let grid: Vec<f64> = one.iter().cycle().take(72).copied().collect();
        assert_eq!(median_object_area(&one), median_object_area(&grid));
        assert_eq!(median_object_area(&[]), 0.0);
    }
}
