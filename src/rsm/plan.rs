//! Which RSMs a bake draws: one per punctual light that emits anything, then one per virtual
//! light of each emissive surface, each at its planned size and, for directional lights,
//! optionally fitted to the lit geometry.

use super::{Rsm, RsmRenderer, faces_for_light};
use crate::error::Result;
use crate::light::Light;
use crate::scene::{Bounds, Scene};
use crate::source::{Numbering, SourceId};
use crate::texels::Texels;

/// A virtual light on an emissive surface, with its share 1/M of its surface's budget.
pub struct VirtualLight {
    pub light: Light,
    pub share: f32,
    /// The emissive surface (`SourceId::Emitter`).
    pub owner: SourceId,
    pub flux: Flux,
}

/// Where a virtual light's RSM pixels get their flux.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flux {
    /// From the virtual light itself, a cosine point light: Φ_p = ρ_p·I(ω_p)·Δω_p. For curved or
    /// textured emitters, split into M lights over the surface.
    Point,
    /// From the whole emitter by Lambert's formula (`area_flux`): the single view of one side
    /// of a flat, uniformly emitting surface.
    Area,
}

/// What to draw for each direct source (`Numbering::direct_sources` order).
#[derive(Clone, Debug, Default)]
pub struct RsmPlan {
    /// Face size per source; `None`: no RSM.
    pub sizes: Vec<Option<u32>>,
    /// Per punctual light, the bounds to fit a directional light's face to.
    pub fits: Vec<Option<Bounds>>,
}

impl RsmPlan {
    /// Every source at one size.
    pub fn uniform(scene: &Scene, size: u32) -> Self {
        RsmPlan {
            sizes: vec![Some(size); Numbering::of(scene).direct_count()],
            fits: Vec::new(),
        }
    }
}

/// One RSM per punctual light that emits anything, then one per virtual light, every source at
/// `size`.
pub fn render_rsms(renderer: &dyn RsmRenderer, scene: &Scene, texels: &Texels, size: u32) -> Result<Vec<Rsm>> {
    render_planned(renderer, scene, texels, &RsmPlan::uniform(scene, size))
}

/// The RSMs `source` owns in `rsms`: `render_planned` draws each source's side by side.
pub fn owned_by(rsms: &[Rsm], source: SourceId) -> &[Rsm] {
    &rsms[owned_range(rsms, source)]
}

/// Where `owned_by`'s RSMs lie in `rsms` (empty at the end where there are none).
pub fn owned_range(rsms: &[Rsm], source: SourceId) -> std::ops::Range<usize> {
    let start = rsms.iter().position(|r| r.owner == source).unwrap_or(rsms.len());
    let len = rsms[start..].iter().take_while(|r| r.owner == source).count();
    debug_assert_eq!(
        len,
        rsms.iter().filter(|r| r.owner == source).count(),
        "{source:?}'s RSMs apart"
    );
    start..start + len
}

/// The RSMs of `plan`.
pub fn render_planned(renderer: &dyn RsmRenderer, scene: &Scene, texels: &Texels, plan: &RsmPlan) -> Result<Vec<Rsm>> {
    let numbering = Numbering::of(scene);
    let size_of = |id: SourceId| numbering.direct_index(id).and_then(|i| plan.sizes[i]);
    let mut rsms = Vec::new();
    for (l, light) in scene.lights.iter().enumerate() {
        let Some(size) = size_of(SourceId::Punctual(l)) else {
            continue;
        };
        if !light.is_black() {
            let faces = match plan.fits.get(l).copied().flatten() {
                Some(b) => super::view::fit_directional(light, &b, &scene.bounds, size),
                None => faces_for_light(light, &scene.bounds, size),
            };
            rsms.push(renderer.render(scene, l, &faces)?);
        }
    }
    // Each emitter's views drawn by Lambert's formula: (index in `rsms`, emitter).
    let mut area_views: Vec<(usize, usize)> = Vec::new();
    for (v, vl) in virtual_lights(scene, texels).into_iter().enumerate() {
        let Some(size) = size_of(vl.owner) else {
            continue;
        };
        // M virtual lights split the gather samples of one light; each RSM keeps size·M^(−1/4)
        // per side (√M times the pixels in all), since much coarser faces darken contacts
        // through the near-field clamp (measured: −9% on the floor of the panel test).
        let vpl_size = ((size as f32 * vl.share.sqrt().sqrt()).round() as u32).max(16);
        let faces = faces_for_light(&vl.light, &scene.bounds, vpl_size);
        let id = SourceId::Virtual(v);
        let mut images = renderer.render_faces(scene, &vl.light, &faces)?;
        if let (Flux::Area, SourceId::Emitter(e)) = (vl.flux, vl.owner) {
            super::area_flux::relight(scene, &scene.emitters[e], &mut images);
            area_views.push((rsms.len(), e));
        }
        rsms.push(Rsm {
            light: id,
            owner: vl.owner,
            key: numbering.key(id),
            faces: images,
            share: vl.share,
        });
    }
    // The samples follow the light: the view of an emitter's side that sends the most light to
    // the receivers keeps the budget, and the other side's view gets N·Φ_v/Φ_max of it (the
    // default scene's panel sends up into the 0.9 mm gap under the ceiling 3.5·10⁻⁶ of what it
    // sends down, and that view cost as much as the room's).
    let escaping: Vec<f64> = area_views
        .iter()
        .map(|&(i, _)| super::area_flux::escaping_flux(&rsms[i].faces))
        .collect();
    let mut most = vec![0.0f64; scene.emitters.len()];
    for (&(_, e), &f) in area_views.iter().zip(&escaping) {
        most[e] = most[e].max(f);
    }
    for (&(i, e), &f) in area_views.iter().zip(&escaping) {
        if most[e] > 0.0 {
            rsms[i].share *= (f / most[e]) as f32;
        }
    }
    Ok(rsms)
}

/// Every emissive surface's virtual lights, counted from the surface's size against the
/// distance of its nearer receivers (the 10th percentile of the distances to the texel samples).
pub fn virtual_lights(scene: &Scene, texels: &Texels) -> Vec<VirtualLight> {
    let step = (texels.sample_count() / 4096).max(1);
    scene
        .emitters
        .iter()
        .enumerate()
        .flat_map(|(e, em)| {
            let mut d: Vec<f32> = texels
                .position
                .iter()
                .step_by(step)
                .map(|p| (*p - em.centroid).length())
                .collect();
            d.sort_by(f32::total_cmp);
            let near = d.get(d.len() / 10).copied().unwrap_or_else(|| scene.bounds.diagonal());
            // A flat, uniform emitter is one view per side lit by Lambert's formula; any other
            // is M point lights, as many as its nearer receivers need.
            let (m, flux) = if em.is_analytic(scene) && em.is_flat(scene) {
                (1, Flux::Area)
            } else {
                (em.virtual_light_count(near), Flux::Point)
            };
            em.virtual_lights(scene, m, 2.0 * scene.surface_epsilon())
                .into_iter()
                .map(move |light| VirtualLight {
                    light,
                    share: 1.0 / m as f32,
                    owner: SourceId::Emitter(e),
                    flux,
                })
        })
        .collect()
}
