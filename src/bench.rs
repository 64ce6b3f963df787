//! `lightbake bench`: bakes a scene in memory several times and reports each pass's best time,
//! texels per second per pass and RSM gather samples per second. Writes nothing.

use crate::cli::{BenchArgs, load_scene};
use crate::error::Result;

pub fn run(args: &BenchArgs, quiet: bool) -> Result<()> {
    let settings = args.quality.settings(args.scene.scene_index, false);
    settings.validate()?;
    let mut best: Vec<(String, f64)> = Vec::new();
    let mut last = None;
    for _ in 0..args.repeat.max(1) {
        let scene = load_scene(&args.scene)?;
        let baked = crate::bake::bake_with(scene, &settings, &args.run.options(true, None)?)?;
        if best.is_empty() {
            best = baked.timings.clone();
        } else {
            for (b, (_, t)) in best.iter_mut().zip(&baked.timings) {
                b.1 = b.1.min(*t);
            }
        }
        last = Some(baked);
    }
    let baked = last.expect("at least one run");
    let texels = baked.texels.texel_count() as f64;
    let threads = rayon::current_num_threads();
    println!(
        "scene {}: {} triangles, {} lights; {} texels ({} samples) on {} page(s) of {}×{}; {} threads; best of {}",
        baked.scene.stem,
        baked.scene.triangle_count(),
        baked.scene.lights.len(),
        baked.texels.texel_count(),
        baked.texels.sample_count(),
        baked.atlas.page_count,
        baked.atlas.width,
        baked.atlas.height,
        threads,
        args.repeat.max(1)
    );
    if let Some(a) = &baked.backends.adapter {
        println!("adapter: {} ({}, {})", a.name, a.backend, a.device_type);
    }
    let stages: Vec<String> = baked.backends.stages.iter().map(|(s, b)| format!("{s}={b}")).collect();
    println!("backends: {}", stages.join(" "));
    for w in &baked.warnings {
        println!("note: {w}");
    }
    println!("{:<8} {:>10} {:>16}", "pass", "ms", "texels/s");
    for (stage, t) in &best {
        println!("{:<8} {:>10.2} {:>16.0}", stage, t * 1e3, texels / t.max(1e-9));
    }
    let gather_t = best.iter().find(|(s, _)| s == "gather").map(|(_, t)| *t).unwrap_or(0.0);
    println!(
        "gather: {} samples ({} per texel and face), {:.1} M samples/s",
        baked.gather_samples,
        settings.samples,
        baked.gather_samples as f64 / gather_t.max(1e-9) / 1e6
    );
    let _ = quiet;
    Ok(())
}
