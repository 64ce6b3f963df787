//! Lightmap UVs from uvunwrap. Each glTF mesh is unwrapped once in mesh space, and every
//! instance of it gets its own rectangle at its own world scale (uvunwrap's
//! `instance_scales`), which also keeps each instance on a single page, as MOZ_lightmap
//! needs one texture per material.

use std::collections::BTreeMap;

use glam::Vec2;

use super::{Atlas, InstanceAtlas};
use crate::error::{BakeError, Result};
use crate::scene::Scene;
use crate::settings::BakeSettings;

/// Unwraps, then gives every instance whose smallest chart spans fewer than
/// `--min-chart-texels` texels a proportionally larger scale and unwraps again, so small
/// objects get texel centres on them; what still falls short is named in a warning.
pub fn generate(scene: &Scene, settings: &BakeSettings, repack: bool) -> Result<Atlas> {
    let ones = vec![1.0f32; scene.instances.len()];
    let first = generate_with(scene, settings, repack, &ones)?;
    let min = settings.min_chart_texels as f32;
    if min <= 0.0 {
        return Ok(first);
    }
    let short: Vec<f32> = (0..scene.instances.len())
        .map(|i| smallest_chart_texels(&first, i))
        .collect();
    if short.iter().all(|&c| c >= min) {
        return Ok(first);
    }
    // 25% over the need: the second unwrap's density may come out a little lower.
    let boost: Vec<f32> = short
        .iter()
        .map(|&c| {
            if c < min {
                (1.25 * min / c.max(1e-3)).min(MAX_BOOST)
            } else {
                1.0
            }
        })
        .collect();
    let mut atlas = generate_with(scene, settings, repack, &boost)?;
    let still: Vec<String> = (0..scene.instances.len())
        .filter(|&i| smallest_chart_texels(&atlas, i) < min)
        .map(|i| {
            let inst = &scene.instances[i];
            format!(
                "node {} {:?} ({:.1} texels)",
                inst.node,
                inst.node_name,
                smallest_chart_texels(&atlas, i)
            )
        })
        .collect();
    if !still.is_empty() {
        atlas.warnings.push(format!(
            "{} object(s) have a chart under --min-chart-texels {} even at {MAX_BOOST}× their density: {}",
            still.len(),
            settings.min_chart_texels,
            still.join(", ")
        ));
    }
    Ok(atlas)
}

/// The most an instance's density is raised to meet the minimum chart size.
const MAX_BOOST: f32 = 64.0;

/// The smallest chart of instance `i`, as the larger side of its bounding box in texels.
pub fn smallest_chart_texels(atlas: &Atlas, i: usize) -> f32 {
    let ia = &atlas.instances[i];
    let size = Vec2::new(atlas.width as f32, atlas.height as f32);
    let mut boxes: BTreeMap<u32, (Vec2, Vec2)> = BTreeMap::new();
    for (t, tri) in ia.triangles.iter().enumerate() {
        let chart = ia.triangle_chart[t];
        if chart == u32::MAX {
            continue;
        }
        let e = boxes
            .entry(chart)
            .or_insert((Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY)));
        for &v in tri {
            let p = ia.uv[v as usize] * size;
            e.0 = e.0.min(p);
            e.1 = e.1.max(p);
        }
    }
    boxes
        .values()
        .map(|(lo, hi)| (*hi - *lo).max_element())
        .fold(f32::INFINITY, f32::min)
}

fn generate_with(scene: &Scene, settings: &BakeSettings, repack: bool, boost: &[f32]) -> Result<Atlas> {
    // Instances grouped by glTF mesh, in mesh order.
    let mut by_mesh: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (i, inst) in scene.instances.iter().enumerate() {
        by_mesh.entry(inst.mesh).or_default().push(i);
    }
    let groups: Vec<(usize, Vec<usize>)> = by_mesh.into_iter().collect();
    let mut warnings = Vec::new();

    let indices: Vec<Vec<u32>> = groups
        .iter()
        .map(|(_, insts)| {
            let inst = &scene.instances[insts[0]];
            (0..inst.triangles.len()).flat_map(|t| inst.gltf_triangle(t)).collect()
        })
        .collect();
    let scales: Vec<Vec<f32>> = groups
        .iter()
        .map(|(_, insts)| {
            insts
                .iter()
                .map(|&i| scene.instances[i].scale * scene.instances[i].lightmap_scale * boost[i])
                .collect()
        })
        .collect();
    let existing: Vec<Option<Vec<[f32; 2]>>> = groups
        .iter()
        .map(|(mesh, insts)| {
            let inst = &scene.instances[insts[0]];
            match (&inst.uv1, repack) {
                (Some(uv), true) => Some(uv.iter().map(|u| u.to_array()).collect()),
                (None, true) => {
                    warnings.push(format!(
                        "mesh {mesh} has no TEXCOORD_1 to repack; unwrapped from scratch"
                    ));
                    None
                }
                _ => None,
            }
        })
        .collect();
    let inputs: Vec<uvunwrap::MeshInput> = groups
        .iter()
        .enumerate()
        .map(|(g, (_, insts))| {
            let inst = &scene.instances[insts[0]];
            uvunwrap::MeshInput {
                face_materials: Some(&inst.triangle_material),
                instance_scales: &scales[g],
                existing_uvs: existing[g].as_deref(),
                ..uvunwrap::MeshInput::new(&inst.local_positions, &indices[g])
            }
        })
        .collect();
    let density = match settings.texel_density {
        Some(d) => uvunwrap::Density::Fixed {
            texels_per_unit: d,
            page_size: Some(settings.resolution),
        },
        None => uvunwrap::Density::Auto {
            page_size: settings.resolution,
        },
    };
    let options = uvunwrap::Options {
        density,
        padding: settings.padding,
        ..uvunwrap::Options::default()
    };
    let out = crate::error::guard(
        || Ok(uvunwrap::generate(&inputs, &options)),
        |msg| BakeError::input(&scene.path, format!("cannot unwrap (uvunwrap failed: {msg}); check the scene's scale and degenerate geometry")),
    )?
    .map_err(|e| match e {
        uvunwrap::Error::ChartTooLarge { .. } => BakeError::setting(format!(
            "a chart does not fit a {0}×{0} page at the requested texel density ({e}); lower --texel-density or raise --resolution",
            settings.resolution
        )),
        uvunwrap::Error::InvalidOption { .. } => BakeError::setting(format!("unwrap: {e}")),
        other => BakeError::input(&scene.path, format!("cannot unwrap: {other}")),
    })?;

    let mut instances: Vec<Option<InstanceAtlas>> = vec![None; scene.instances.len()];
    let mut chart_base = 0u32;
    for ((_, insts), mesh_out) in groups.iter().zip(&out.meshes) {
        let layout_charts = mesh_out
            .vertices
            .iter()
            .filter_map(|v| v.chart)
            .max()
            .map_or(0, |c| c + 1);
        let layout_min = mesh_out.vertices.iter().filter_map(|v| v.chart).min().unwrap_or(0);
        for (k, &i) in insts.iter().enumerate() {
            let rect = mesh_out.instances[k];
            let lo = Vec2::from(rect.min);
            let span = Vec2::from(rect.max) - lo;
            let uv = mesh_out.vertices.iter().map(|v| lo + Vec2::from(v.uv) * span).collect();
            let xref = mesh_out.vertices.iter().map(|v| v.xref).collect();
            let triangles: Vec<[u32; 3]> = mesh_out.indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
            let triangle_chart = triangles
                .iter()
                .map(|t| {
                    t.iter()
                        .find_map(|&v| mesh_out.vertices[v as usize].chart)
                        .map_or(u32::MAX, |c| chart_base + c - layout_min)
                })
                .collect();
            instances[i] = Some(InstanceAtlas {
                density_scale: scene.instances[i].lightmap_scale * boost[i],
                page: rect.page,
                xref,
                uv,
                triangles,
                triangle_chart,
                remapped: true,
            });
            chart_base += layout_charts - layout_min;
        }
    }
    let instances = instances
        .into_iter()
        .collect::<Option<Vec<_>>>()
        .ok_or_else(|| BakeError::Internal("an instance got no lightmap layout".into()))?;
    Ok(Atlas {
        width: out.width,
        height: out.height,
        page_count: out.page_count,
        texels_per_metre: out.texels_per_unit,
        padding: settings.padding,
        chart_count: chart_base,
        utilization: out.utilization,
        instances,
        warnings,
    })
}
