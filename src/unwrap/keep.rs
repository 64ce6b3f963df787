//! `--uv keep`: the scene's TEXCOORD_1 as it is. Instances whose UVs would claim the same
//! texels (an instanced mesh, or per-object 0..1 layouts such as Bevy's) go onto separate pages;
//! overlap inside one instance is reported, since it cannot be fixed without new UVs.

use glam::Vec2;

use super::{Atlas, InstanceAtlas};
use crate::error::{BakeError, Result};
use crate::scene::Scene;
use crate::settings::BakeSettings;
use crate::texels::raster;

pub fn keep(scene: &Scene, settings: &BakeSettings) -> Result<Atlas> {
    let (w, h) = (settings.resolution, settings.resolution);
    let size = Vec2::new(w as f32, h as f32);
    let mut warnings = Vec::new();
    let mut pages: Vec<Vec<bool>> = Vec::new();
    let mut instances = Vec::new();
    let (mut uv_area, mut world_area) = (0.0f64, 0.0f64);
    for inst in &scene.instances {
        let uv1 = inst.uv1.as_ref().ok_or_else(|| {
            BakeError::input(
                &scene.path,
                format!(
                    "--uv keep: mesh {} (node {} {:?}) has no TEXCOORD_1; use --uv generate",
                    inst.mesh, inst.node, inst.node_name
                ),
            )
        })?;
        if uv1.iter().any(|u| u.x < 0.0 || u.y < 0.0 || u.x > 1.0 || u.y > 1.0) {
            warnings.push(format!(
                "node {} {:?}: TEXCOORD_1 leaves [0, 1]; texels outside the page are not baked",
                inst.node, inst.node_name
            ));
        }
        let triangles: Vec<[u32; 3]> = (0..inst.triangles.len()).map(|t| inst.gltf_triangle(t)).collect();
        // Texels this instance claims, with how many of its triangles contain each centre.
        let mut claimed = vec![0u8; (w * h) as usize];
        for (t, tri) in triangles.iter().enumerate() {
            let tuv = [
                uv1[tri[0] as usize] * size,
                uv1[tri[1] as usize] * size,
                uv1[tri[2] as usize] * size,
            ];
            uv_area += raster::cross2(tuv[0], tuv[1], tuv[2]).abs() as f64 * 0.5;
            let [a, b, c] = inst.triangle_positions(t);
            world_area += (b - a).cross(c - a).length() as f64 * 0.5;
            raster::for_each_texel(tuv, w, h, |x, y| {
                let k = (y * w + x) as usize;
                let centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                let strictly_inside = raster::barycentric(centre, tuv).is_some_and(|b| b.min_element() > 1e-4);
                if strictly_inside {
                    claimed[k] = claimed[k].saturating_add(2);
                } else if claimed[k] == 0 {
                    claimed[k] = 1;
                }
            });
        }
        // A centre strictly inside two triangles (claim value 4 or more) is a real overlap.
        let own_overlap = claimed.iter().filter(|&&c| c >= 4).count();
        if own_overlap > 0 {
            warnings.push(format!(
                "node {} {:?}: TEXCOORD_1 charts overlap on {own_overlap} texels; those texels mix several surfaces (use --uv generate or --uv repack)",
                inst.node, inst.node_name
            ));
        }
        let page = match pages
            .iter()
            .position(|p| p.iter().zip(&claimed).all(|(a, &b)| !(*a && b > 0)))
        {
            Some(p) => p,
            None => {
                pages.push(vec![false; (w * h) as usize]);
                pages.len() - 1
            }
        };
        for (dst, &c) in pages[page].iter_mut().zip(&claimed) {
            *dst |= c > 0;
        }
        let chart = instances.len() as u32;
        instances.push(InstanceAtlas {
            density_scale: 1.0,
            page: page as u32,
            xref: (0..uv1.len() as u32).collect(),
            uv: uv1.clone(),
            triangle_chart: vec![chart; triangles.len()],
            triangles,
            remapped: false,
        });
    }
    if pages.len() > 1 {
        warnings.push(format!(
            "--uv keep: TEXCOORD_1 layouts of different instances overlap, so they were spread over {} pages",
            pages.len()
        ));
    }
    let covered: usize = pages.iter().map(|p| p.iter().filter(|&&c| c).count()).sum();
    Ok(Atlas {
        width: w,
        height: h,
        page_count: pages.len().max(1) as u32,
        texels_per_metre: if world_area > 0.0 {
            (uv_area / world_area).sqrt() as f32
        } else {
            0.0
        },
        padding: settings.padding,
        chart_count: instances.len() as u32,
        utilization: covered as f32 / (pages.len().max(1) as f32 * (w * h) as f32),
        instances,
        warnings,
    })
}
