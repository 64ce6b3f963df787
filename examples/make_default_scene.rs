//! Writes the built-in default scene, scenes/cornell_point/CornellPoint.glb.
//! Run: cargo run --example make_default_scene
fn main() {
    let glb = lightbake::scene::synth::default_scene().to_glb();
    std::fs::write("scenes/cornell_point/CornellPoint.glb", glb).expect("write scenes/cornell_point/CornellPoint.glb");
}
