//! bake.json: what was baked, from what, how, and what came out. `check` compares a scene
//! against it without baking, and CI diffs its statistics.

use glam::Vec3;
use serde_json::{Value, json};

use super::gltf::PageRef;
use crate::bake::Baked;
use crate::settings::BakeSettings;

fn stats(values: impl Iterator<Item = Vec3>) -> Value {
    let (mut lo, mut hi, mut sum, mut n) = (
        Vec3::splat(f32::INFINITY),
        Vec3::splat(f32::NEG_INFINITY),
        [0.0f64; 3],
        0u64,
    );
    for v in values {
        lo = lo.min(v);
        hi = hi.max(v);
        for k in 0..3 {
            sum[k] += v[k] as f64;
        }
        n += 1;
    }
    if n == 0 {
        return json!(null);
    }
    let mean: Vec<f64> = sum.iter().map(|s| s / n as f64).collect();
    json!({"min": lo.to_array(), "mean": mean, "max": hi.to_array()})
}

pub fn build(baked: &Baked, settings: &BakeSettings, outputs: &[(String, String)], pages: &[PageRef]) -> Value {
    let t = &baked.texels;
    let covered = || {
        baked.pages.iter().flat_map(|p| {
            (0..p.coverage.len())
                .filter(move |&i| p.coverage[i] > 0.0)
                .map(move |i| (p, i))
        })
    };
    let lights: Vec<Value> = baked
        .scene
        .lights
        .iter()
        .enumerate()
        .map(|(l, light)| {
            let direct = &baked.direct_per_light[l];
            let lit = direct.iter().filter(|e| e.max_element() > 0.0).count();
            let rsm = baked.rsms.iter().find(|r| r.light == l).map(|r| {
                let pixels: usize = r
                    .faces
                    .iter()
                    .map(|f| f.pixels.iter().filter(|p| !p.is_empty()).count())
                    .sum();
                json!({
                    "faces": r.faces.len(),
                    "faces_with_flux": r.faces.iter().filter(|f| f.has_flux()).count(),
                    "size": r.faces.first().map(|f| f.face.size),
                    "pixels_on_geometry": pixels,
                    "landed_flux_lm": r.landed_flux().to_array(),
                    "reflected_flux_lm": r.reflected_flux().to_array(),
                })
            });
            json!({
                "index": l,
                "light": light,
                "skipped": light.is_black(),
                "direct": {"samples_lit": lit, "irradiance_lux": stats(direct.iter().copied())},
                "rsm": rsm,
            })
        })
        .collect();
    let n_lights = baked.scene.lights.len();
    let emitters: Vec<Value> = baked
        .scene
        .emitters
        .iter()
        .enumerate()
        .map(|(e, em)| {
            let direct = &baked.direct_per_light[n_lights + e];
            let radiance = baked.scene.materials[em.material as usize].emissive;
            json!({
                "name": em.name,
                "area": em.area,
                "two_sided": em.two_sided,
                "radiance": radiance.to_array(),
                "flux_lm": em.flux(radiance).to_array(),
                "direct": {
                    "samples_lit": direct.iter().filter(|e| e.max_element() > 0.0).count(),
                    "irradiance_lux": stats(direct.iter().copied()),
                },
            })
        })
        .collect();
    let virtual_lights = baked
        .rsms
        .iter()
        .filter(|r| r.light >= n_lights + baked.scene.emitters.len())
        .count();
    json!({
        "tool": {"name": "lightbake", "version": env!("CARGO_PKG_VERSION")},
        "settings": settings,
        "seed": settings.seed,
        "scene": {
            "path": baked.scene.path.display().to_string(),
            "stem": baked.scene.stem,
            "instances": baked.scene.instances.len(),
            "triangles": baked.scene.triangle_count(),
            "lights": baked.scene.lights.len(),
        },
        "inputs": baked.scene.sources,
        "atlas": baked.atlas,
        "instances": baked.scene.instances.iter().zip(&baked.atlas.instances).enumerate().map(|(i, (inst, ia))| json!({
            "node": inst.node,
            "name": inst.node_name,
            "page": ia.page,
            "texels_per_metre": baked.atlas.texels_per_metre * ia.density_scale,
            "smallest_chart_texels": crate::unwrap::generate::smallest_chart_texels(&baked.atlas, i),
        })).collect::<Vec<_>>(),
        "backend": baked.backends.stages.iter().map(|(k, v)| (k.clone(), json!(v))).collect::<serde_json::Map<_, _>>(),
        "adapter": baked.backends.adapter,
        "gpu_fallback": baked.backends.fallback,
        "auto": if baked.plans.is_empty() { Value::Null } else { json!({"target_error": settings.target_error, "scene": baked.scene_plan, "lights": baked.plans}) },
        "timings_ms": baked.timings.iter().map(|(k, v)| (k.clone(), json!(v * 1e3))).collect::<serde_json::Map<_, _>>(),
        "texels": {
            "covered": t.texel_count(),
            "samples": t.sample_count(),
            "conflicts": t.conflicts,
            "supersample": settings.supersample,
            "gather_samples": baked.gather_samples,
        },
        "lights": lights,
        "emitters": emitters,
        "emitter_virtual_lights": virtual_lights,
        "channels": {
            "combined": stats(covered().map(|(p, i)| p.combined(i))),
            "direct": stats(covered().map(|(p, i)| p.direct[i])),
            "indirect": stats(covered().map(|(p, i)| p.indirect[i])),
        },
        "pages": pages.iter().zip(&baked.storage).map(|(p, s)| json!({"exr": p.exr, "exr_storage": s, "png": p.png, "png_intensity": p.intensity})).collect::<Vec<_>>(),
        "outputs": outputs.iter().map(|(p, h)| json!({"path": p, "sha256": h})).collect::<Vec<_>>(),
        "warnings": baked.warnings,
    })
}
