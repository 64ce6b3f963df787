//! What a plan asks of the passes: which RSMs to draw, which gathers to run over them, and
//! whether the first bounce is traced from the direct light's lightmap instead.

use glam::Vec3;

use super::{Choice, LightPlan, ScenePlan, below_noise_floor, plan_sizes};
use crate::gather::GatherParams;
use crate::rsm::Rsm;
use crate::rsm::plan::RsmPlan;
use crate::scene::Scene;
use crate::settings::{BakeSettings, Method, SampleRadius};
use crate::source::{Numbering, SourceId};
use crate::texels::Texels;
use crate::unwrap::Atlas;

/// `auto`'s per-source plans and the RSMs they ask for.
pub fn plan_rsms(
    scene: &Scene,
    texels: &Texels,
    direct_per_light: &[Vec<Vec3>],
    atlas: &Atlas,
    settings: &BakeSettings,
) -> (Vec<LightPlan>, RsmPlan) {
    let (plans, fits) = plan_sizes(scene, texels, direct_per_light, atlas.texels_per_metre, settings);
    let sizes = plans.iter().map(|p| (!p.skipped).then_some(p.rsm_size)).collect();
    (plans, RsmPlan { sizes, fits })
}

/// A fixed preset's RSMs: every source at the preset's size, but those below the noise floor,
/// each named in a warning.
pub fn fixed_rsms(
    scene: &Scene,
    direct_per_light: &[Vec<Vec3>],
    settings: &BakeSettings,
    warnings: &mut Vec<String>,
) -> RsmPlan {
    let skipped = below_noise_floor(direct_per_light, settings.target_error);
    let numbering = Numbering::of(scene);
    for (i, why) in skipped.iter().enumerate() {
        if let Some(why) = why {
            warnings.push(format!("{}: {why}", numbering.direct_source(i).name(scene)));
        }
    }
    RsmPlan {
        sizes: skipped
            .iter()
            .map(|s| s.is_none().then_some(settings.rsm_size))
            .collect(),
        fits: Vec::new(),
    }
}

/// What the bake planned: under auto its per-source and scene plans, under a fixed preset the
/// sources `fixed_methods` moved to a cheaper estimator; and the RSMs drawn for them.
pub struct Planned<'a> {
    pub rsms: &'a [Rsm],
    pub plans: &'a [LightPlan],
    pub scene_plan: Option<&'a ScenePlan>,
    pub methods: &'a [(SourceId, Method)],
}

/// One gather per (method, samples, radius) group: every light under fixed quality, or auto's
/// plans, or auto's one reference gather for every light.
pub fn gather_groups(settings: &BakeSettings, planned: &Planned) -> Vec<(GatherParams, Vec<Rsm>)> {
    let (rsms, plans, scene_plan) = (planned.rsms, planned.plans, planned.scene_plan);
    let base = gather_params(settings);
    if traces_first_bounce(settings, scene_plan) {
        return Vec::new();
    }
    if let Some(reference) = scene_plan
        .filter(|p| p.chosen == Choice::Reference)
        .and_then(|p| p.reference.as_ref())
    {
        let params = GatherParams {
            method: Method::Reference,
            samples: reference.samples,
            ..base
        };
        return vec![(params, Vec::new())];
    }
    if scene_plan.is_none() && base.method == Method::Reference {
        return vec![(base, Vec::new())];
    }
    let mut groups: Vec<(GatherParams, Vec<Rsm>)> = Vec::new();
    for r in rsms {
        let params = if scene_plan.is_none() {
            match planned.methods.iter().find(|(s, _)| *s == r.owner) {
                // `fixed_methods`: `rsm` over the lit pixels' whole spread, as `vpl` samples it.
                Some((_, method)) => GatherParams {
                    method: *method,
                    radius: SampleRadius::COVER,
                    ..base
                },
                None => base,
            }
        } else {
            let Some(plan) = plans.iter().find(|p| p.source == r.owner) else {
                continue;
            };
            GatherParams {
                method: plan.method,
                samples: plan.samples,
                radius: plan.radius,
                ..base
            }
        };
        match groups
            .iter_mut()
            .find(|(p, _)| p.method == params.method && p.samples == params.samples && p.radius == params.radius)
        {
            Some((_, g)) => g.push(r.clone()),
            None => groups.push((params, vec![r.clone()])),
        }
    }
    groups
}

/// Whether the bounce pass traces the first bounce (`--method lightmap` or `rsm-rays`, or
/// auto's choice of either) rather than a gather.
pub fn traces_first_bounce(settings: &BakeSettings, scene_plan: Option<&ScenePlan>) -> bool {
    match scene_plan {
        Some(plan) => matches!(plan.chosen, Choice::Lightmap | Choice::RsmRays),
        None => matches!(settings.method, Method::Lightmap | Method::RsmRays),
    }
}

/// The first bounce's rays a texel sample face where the bounce pass traces it: auto's plan,
/// or the preset's.
pub fn first_bounce_rays(settings: &BakeSettings, scene_plan: Option<&ScenePlan>) -> u32 {
    let planned = scene_plan.and_then(|p| match p.chosen {
        Choice::RsmRays => p.rsm_rays.as_ref(),
        _ => p.lightmap.as_ref(),
    });
    match planned {
        Some(plan) if settings.bounce_rays.is_none() => plan.samples,
        _ => settings.rays_for_bounce(1),
    }
}

/// Whether the first bounce's rays read the RSMs (`--method rsm-rays`, or auto's choice of it).
pub fn reads_rsms(settings: &BakeSettings, scene_plan: Option<&ScenePlan>) -> bool {
    match scene_plan {
        Some(plan) => plan.chosen == Choice::RsmRays,
        None => settings.method == Method::RsmRays,
    }
}

/// The gather a fixed preset runs over every light.
pub fn gather_params(settings: &BakeSettings) -> GatherParams {
    GatherParams {
        bounces: settings.bounces,
        method: settings.method,
        samples: settings.samples,
        radius: settings.sample_radius,
        seed: settings.seed,
    }
}
