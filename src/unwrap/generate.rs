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

/// Unwraps at the requested density, or the default one (`density`): then every instance
/// with a chart under `--min-chart-texels` texels across is scaled until all its charts meet
/// it where that takes at most 4× its density, else until its largest does (at most 64×),
/// and never further than its layout fits a page; the charts that even so stay under the
/// minimum, too small for a texel to resolve, are dropped: their faces take a neighbour's
/// UVs. The density stays what it was, so the pages follow; a scene that fits one page at the
/// default density is fitted to the page again with its boosts (`meet_min_chart`).
pub fn generate(scene: &Scene, settings: &BakeSettings, repack: bool) -> Result<Atlas> {
    let plain = Layout {
        boost: vec![1.0; scene.instances.len()],
        dropped: BTreeMap::new(),
    };
    let fixed = |texels_per_unit: f32| uvunwrap::Density::Fixed {
        texels_per_unit,
        page_size: Some(settings.resolution),
    };
    let auto = uvunwrap::Density::Auto {
        page_size: settings.resolution,
    };
    // `Some(auto)` where the default density is the one-page fit.
    let (first, capped, one_page) = match settings.texel_density {
        Some(d) => (generate_with(scene, settings, repack, fixed(d), &plain)?, false, None),
        None => {
            let fit = generate_with(scene, settings, repack, auto, &plain)?;
            let derived = super::density::derive(scene, settings.resolution, fit.texels_per_metre);
            if derived.texels_per_metre <= fit.texels_per_metre * 1.0001 {
                (fit, derived.capped, Some(auto))
            } else {
                // An instance's layout may not fit a small page at the objects' density: then
                // the page's fit it is.
                match generate_with(scene, settings, repack, fixed(derived.texels_per_metre), &plain) {
                    Ok(atlas) => (atlas, derived.capped, None),
                    Err(_) => (fit, false, Some(auto)),
                }
            }
        }
    };
    let mut atlas = meet_min_chart(scene, settings, repack, first, (fixed, one_page))?;
    if capped {
        atlas.warnings.push(format!(
            "the default density is held to {:.2} texels per metre, as the scene's objects would need more than {:.0e} texels; pass --texel-density to choose",
            atlas.texels_per_metre,
            super::density::TEXEL_CAP
        ));
    }
    Ok(atlas)
}

/// Per-instance scales and dropped charts of an unwrap.
struct Layout {
    boost: Vec<f32>,
    /// Per glTF mesh, its triangles that get no chart.
    dropped: BTreeMap<usize, Vec<bool>>,
}

/// `generate`'s minimum chart size, over `first`: the boosts, the dropped charts, one more
/// unwrap at `first`'s density, and a warning naming what still falls short. A scene that
/// fits one page (`one_page`, the default density's fit) is fitted to the page again instead.
fn meet_min_chart(
    scene: &Scene,
    settings: &BakeSettings,
    repack: bool,
    first: Atlas,
    (fixed, one_page): (impl Fn(f32) -> uvunwrap::Density, Option<uvunwrap::Density>),
) -> Result<Atlas> {
    let min = settings.min_chart_texels as f32;
    let n = scene.instances.len();
    let charts: Vec<BTreeMap<u32, f32>> = (0..n).map(|i| chart_sizes(&first, i)).collect();

    let smallest = |c: &BTreeMap<u32, f32>| c.values().copied().fold(f32::INFINITY, f32::min);
    if min <= 0.0 || charts.iter().all(|c| smallest(c) >= min) {
        return Ok(first);
    }
    // The page less its padding is the most an instance's layout may span.
    let room = (settings.resolution.saturating_sub(2 * settings.padding)) as f32;
    // Per instance: its boost, and whether it only meets the minimum for its largest chart.
    let (boost, largest_only): (Vec<f32>, Vec<bool>) = (0..n)
        .map(|i| {
            let c = &charts[i];
            let (lo, hi) = (smallest(c), c.values().copied().fold(0.0, f32::max));
            if lo >= min || hi <= 0.0 {
                return (1.0, false);
            }
            // 25% over the need: the second unwrap's charts may come out a little smaller.
            // Every chart is met where that costs the object at most FULL_BOOST× its density;
            // else its largest is, and the rest that fall short are dropped.
            let every = 1.25 * min / lo.max(1e-3);
            let (need, only) = if every <= FULL_BOOST {
                (every, false)
            } else {
                ((1.25 * min / hi).max(1.0), true)
            };
            let fit = room / layout_extent(&first, i).max(1e-3);
            (need.min(MAX_BOOST).min(fit).max(1.0), only)
        })
        .unzip();
    // A chart is dropped where, at its instance's boost, it stays under the minimum; an
    // instance's largest chart never is. The boosted unwrap segments anew and may cut a few
    // more small charts: up to two more rounds drop them at the sizes it gave.
    let mut dropped = BTreeMap::new();
    drop_small(scene, &first, (&boost, &largest_only), &mut dropped, min);
    let mut layout = Layout { boost, dropped };
    // A scene that fits one page is fitted again with its boosts; else its density holds.
    let density = one_page.unwrap_or(fixed(first.texels_per_metre));
    // A boosted layout that no longer fits a page keeps the unboosted one.
    let Ok(mut atlas) = generate_with(scene, settings, repack, density, &layout) else {
        return Ok(warn_short(scene, settings, first));
    };
    for _ in 0..2 {
        if !drop_small(scene, &atlas, (&vec![1.0; n], &largest_only), &mut layout.dropped, min) {
            break;
        }
        match generate_with(scene, settings, repack, density, &layout) {
            Ok(a) => atlas = a,
            Err(_) => break,
        }
    }
    Ok(warn_short(scene, settings, atlas))
}

/// `atlas` with a warning naming the instances whose smallest chart is still under the minimum.
fn warn_short(scene: &Scene, settings: &BakeSettings, mut atlas: Atlas) -> Atlas {
    let (min, n) = (settings.min_chart_texels as f32, scene.instances.len());
    let still: Vec<String> = (0..n)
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
            "{} object(s) have a chart under --min-chart-texels {} even at up to {MAX_BOOST}× their density: {}",
            still.len(),
            settings.min_chart_texels,
            still.join(", ")
        ));
    }
    atlas
}

/// Marks in `dropped` (per glTF mesh, per triangle) the detail charts of `atlas`: those that
/// at `boost` span fewer than `min` texels and, unless their instance was only scaled for its
/// largest chart (`largest_only`), under a quarter of that chart; in every instance of their
/// mesh (a mesh's instances share its charts, and a mirrored twin must not lose a face its
/// original keeps). True when it marked any.
fn drop_small(
    scene: &Scene,
    atlas: &Atlas,
    (boost, largest_only): (&[f32], &[bool]),
    dropped: &mut BTreeMap<usize, Vec<bool>>,
    min: f32,
) -> bool {
    // Per mesh, per triangle: droppable in every instance seen so far.
    let mut droppable: BTreeMap<usize, Vec<bool>> = BTreeMap::new();
    for (i, inst) in scene.instances.iter().enumerate() {
        let charts = chart_sizes(atlas, i);
        let largest = charts.values().copied().fold(0.0, f32::max);
        let small: std::collections::BTreeSet<u32> = charts
            .iter()
            .filter(|&(_, &size)| size * boost[i] < min && size < largest && (largest_only[i] || size < 0.25 * largest))
            .map(|(&c, _)| c)
            .collect();
        let flags = droppable
            .entry(inst.mesh)
            .or_insert_with(|| vec![true; inst.triangles.len()]);
        for (t, chart) in atlas.instances[i].triangle_chart.iter().enumerate() {
            flags[t] &= small.contains(chart);
        }
    }
    let mut any = false;
    for (mesh, flags) in droppable {
        // Never a whole mesh: uvunwrap needs a chart to collapse dropped faces onto.
        if flags.iter().all(|&f| f) {
            continue;
        }
        let out = dropped.entry(mesh).or_insert_with(|| vec![false; flags.len()]);
        for (o, f) in out.iter_mut().zip(flags) {
            if f && !*o {
                *o = true;
                any = true;
            }
        }
    }
    any
}

/// The most an instance's density is raised so that all its charts meet the minimum chart
/// size; beyond it only its largest chart is made to, at most `MAX_BOOST`×.
const FULL_BOOST: f32 = 4.0;

/// The most an instance's density is raised to meet the minimum chart size.
const MAX_BOOST: f32 = 64.0;

/// The smallest chart of instance `i`, as the larger side of its bounding box in texels.
pub fn smallest_chart_texels(atlas: &Atlas, i: usize) -> f32 {
    chart_sizes(atlas, i).values().copied().fold(f32::INFINITY, f32::min)
}

/// The side of the square instance `i`'s charts would fill, packed with no gap, or its largest
/// chart's side where that is more: what a boost must keep within a page.
fn layout_extent(atlas: &Atlas, i: usize) -> f32 {
    let boxes = chart_boxes(atlas, i);
    let area: f32 = boxes.values().map(|d| d.x * d.y).sum();
    let largest = boxes.values().map(|d| d.max_element()).fold(0.0, f32::max);
    area.sqrt().max(largest)
}

/// Every chart of instance `i`, as the larger side of its bounding box in texels.
pub fn chart_sizes(atlas: &Atlas, i: usize) -> BTreeMap<u32, f32> {
    chart_boxes(atlas, i)
        .into_iter()
        .map(|(c, d)| (c, d.max_element()))
        .collect()
}

/// Every chart of instance `i`, as its bounding box's size in texels.
fn chart_boxes(atlas: &Atlas, i: usize) -> BTreeMap<u32, Vec2> {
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
        .into_iter()
        .map(|(c, (lo, hi))| (c, (hi - lo).max(Vec2::ZERO)))
        .collect()
}

fn generate_with(
    scene: &Scene,
    settings: &BakeSettings,
    repack: bool,
    density: uvunwrap::Density,
    layout: &Layout,
) -> Result<Atlas> {
    let boost = &layout.boost;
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
                ignored_faces: layout.dropped.get(&inst.mesh).map(Vec::as_slice),
                instance_scales: &scales[g],
                existing_uvs: existing[g].as_deref(),
                ..uvunwrap::MeshInput::new(&inst.local_positions, &indices[g])
            }
        })
        .collect();
    let options = uvunwrap::Options {
        density,
        padding: settings.padding,
        // No chart spans more than a page: a larger one is scaled down instead.
        max_chart_size: settings.resolution.saturating_sub(2 * settings.padding),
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
