//! Named synthetic scenes: the point-lit room of scenes/cornell_point, the two-room leak scene,
//! the occluder scenes (a sphere on a sunlit plane, a box between two walls), and the
//! closed-form scenes whose answers `closed_form` gives.

use glam::{Mat4, Quat, Vec3};

use super::load_builder;
use super::mesh::MeshData;
use super::writer::{SceneBuilder, SynthLight};
use crate::scene::Scene;

/// The point-lit room of scenes/cornell_point: a 2 m Cornell-box-like room (white floor, ceiling and back wall,
/// red left and green right wall, open front) with two white boxes, lit by a point light under
/// the ceiling.
pub fn point_lit_room() -> SceneBuilder {
    cornell_box(Vec3::new(0.0, 1.8, 0.0), 40.0)
}

/// The default scene's room with a point light of `intensity` candela at `light`.
pub fn cornell_box(light: Vec3, intensity: f32) -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let white = b.material("white", Vec3::splat(0.73), false);
    let red = b.material("red", Vec3::new(0.63, 0.065, 0.05), false);
    let green = b.material("green", Vec3::new(0.14, 0.45, 0.091), false);
    let s = 1.0;
    b.object(
        "floor",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, s), Vec3::new(s, 0.0, 0.0)),
        white,
    );
    b.object(
        "ceiling",
        MeshData::quad(
            Vec3::new(0.0, 2.0 * s, 0.0),
            Vec3::new(s, 0.0, 0.0),
            Vec3::new(0.0, 0.0, s),
        ),
        white,
    );
    b.object(
        "back",
        MeshData::quad(Vec3::new(0.0, s, -s), Vec3::new(s, 0.0, 0.0), Vec3::new(0.0, s, 0.0)),
        white,
    );
    b.object(
        "left",
        MeshData::quad(Vec3::new(-s, s, 0.0), Vec3::new(0.0, s, 0.0), Vec3::new(0.0, 0.0, s)),
        red,
    );
    b.object(
        "right",
        MeshData::quad(Vec3::new(s, s, 0.0), Vec3::new(0.0, 0.0, s), Vec3::new(0.0, s, 0.0)),
        green,
    );
    let tall = b.mesh(
        MeshData::cuboid(Vec3::new(-0.3, 0.0, -0.3), Vec3::new(0.3, 1.2, 0.3), false),
        white,
    );
    b.node(
        "tall box",
        tall,
        Mat4::from_rotation_translation(Quat::from_rotation_y(0.3), Vec3::new(-0.35, 0.0, -0.35)),
    );
    let short = b.mesh(
        MeshData::cuboid(Vec3::new(-0.3, 0.0, -0.3), Vec3::new(0.3, 0.6, 0.3), false),
        white,
    );
    b.node(
        "short box",
        short,
        Mat4::from_rotation_translation(Quat::from_rotation_y(-0.3), Vec3::new(0.35, 0.0, 0.35)),
    );
    b.light(SynthLight::Point {
        position: light,
        intensity,
        color: Vec3::ONE,
        range: None,
    });
    b
}

/// A floor (albedo 0.5) and a wall (0.7) meeting at a right angle, lit by a slanted sun of
/// 1000 lx: an open scene, where most reflected light escapes.
pub fn two_quads() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let floor = b.material("floor", Vec3::splat(0.5), false);
    let wall = b.material("wall", Vec3::splat(0.7), false);
    b.object(
        "floor",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 2.0), Vec3::new(2.0, 0.0, 0.0)),
        floor,
    );
    b.object(
        "wall",
        MeshData::quad(
            Vec3::new(0.0, 1.0, -2.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ),
        wall,
    );
    b.light(SynthLight::Directional {
        direction: Vec3::new(0.3, -1.0, -0.4).normalize(),
        illuminance: 1000.0,
        color: Vec3::ONE,
    });
    b
}

/// The leak scene: two closed 2 m rooms side by side that share a 2 cm wall, with a point light
/// in the left room only. Without visibility, light bounced in the left room leaks into the
/// right one; with it, the right room stays dark.
pub fn two_rooms() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let white = b.material("white", Vec3::splat(0.7), false);
    let wall = b.material("wall", Vec3::splat(0.7), false);
    // One room box spanning both rooms, faces inward; the floor and ceiling are shared.
    b.object(
        "rooms",
        MeshData::cuboid(Vec3::new(-2.0, 0.0, -1.0), Vec3::new(2.0, 2.0, 1.0), true),
        white,
    );
    b.object(
        "dividing wall",
        MeshData::cuboid(Vec3::new(-0.01, 0.0, -1.0), Vec3::new(0.01, 2.0, 1.0), false),
        wall,
    );
    b.light(SynthLight::Point {
        position: Vec3::new(-1.0, 1.2, 0.0),
        intensity: 10.0,
        color: Vec3::ONE,
        range: None,
    });
    b
}

/// A unit point light 1 m over a white 10 m plane: `closed_form::point_over_plane`.
pub fn point_plane_scene() -> Scene {
    let mut b = SceneBuilder::new();
    let white = b.material("white", Vec3::ONE, false);
    b.object(
        "plane",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 10.0), Vec3::new(10.0, 0.0, 0.0)),
        white,
    );
    b.light(SynthLight::Point {
        position: Vec3::new(0.0, 1.0, 0.0),
        intensity: 1.0,
        color: Vec3::ONE,
        range: None,
    });
    load_builder(&b, "point_plane.glb")
}

/// The integrating sphere of src/physics.md: a closed sphere of radius 1 m, uniform albedo `rho`,
/// facing inward, with a point light of `intensity` cd at its centre. Returns the scene and the
/// tessellated mesh's area A, so that E₁ = ρ·4πI/A.
pub fn integrating_sphere(rho: f32, intensity: f32) -> (Scene, f64) {
    let mesh = MeshData::sphere(Vec3::ZERO, 1.0, 48, 24, true);
    let p = |i: u32| Vec3::from(mesh.positions[i as usize]).as_dvec3();
    let area: f64 = mesh
        .indices
        .as_ref()
        .unwrap()
        .chunks(3)
        .map(|t| 0.5 * (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0])).length())
        .sum();
    let mut b = SceneBuilder::new();
    let m = b.material("wall", Vec3::splat(rho), false);
    b.object("sphere", mesh, m);
    b.light(SynthLight::Point {
        position: Vec3::ZERO,
        intensity,
        color: Vec3::ONE,
        range: None,
    });
    (load_builder(&b, "integrating_sphere.glb"), area)
}

/// A 2 m square reflector of albedo 0.5 in the plane y = 0 under a 1 lx sun straight down, and
/// a `side` m receiver quad at height 1 m over its centre facing down: src/physics.md's square,
/// E₁ = 4·B·F(1, 1, 1) = 0.277063 at the centre. The receiver's own shadow on the reflector is
/// a `side` square under it.
pub fn sun_over_square(side: f32) -> Scene {
    let mut b = SceneBuilder::new();
    let grey = b.material("reflector", Vec3::splat(0.5), false);
    let white = b.material("receiver", Vec3::splat(0.5), false);
    b.object(
        "reflector",
        MeshData::grid(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 0.0), 8),
        grey,
    );
    let h = 0.5 * side;
    b.object(
        "receiver",
        MeshData::quad(Vec3::new(0.0, 1.0, 0.0), Vec3::new(h, 0.0, 0.0), Vec3::new(0.0, 0.0, h)),
        white,
    );
    b.light(SynthLight::Directional {
        direction: Vec3::NEG_Y,
        illuminance: 1.0,
        color: Vec3::ONE,
    });
    load_builder(&b, "sun_over_square.glb")
}

/// A sphere of radius 0.5 m (albedo 0.6) resting on a 6 m plane (albedo 0.7) under a slanted
/// 1000 lx sun: the sphere's underside sees the sunlit plane around it, and every point of
/// its side sees the plane's far side only where the sphere itself does not hide it (the
/// chair scene's sphere, reduced).
pub fn sphere_on_plane() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let plane = b.material("plane", Vec3::splat(0.7), false);
    let ball = b.material("sphere", Vec3::splat(0.6), false);
    b.object(
        "plane",
        MeshData::grid(Vec3::ZERO, Vec3::new(0.0, 0.0, 3.0), Vec3::new(3.0, 0.0, 0.0), 8),
        plane,
    );
    b.object(
        "sphere",
        MeshData::sphere(Vec3::new(0.0, 0.5, 0.0), 0.5, 32, 16, false),
        ball,
    );
    b.light(SynthLight::Directional {
        direction: Vec3::new(0.4, -1.0, 0.25).normalize(),
        illuminance: 1000.0,
        color: Vec3::ONE,
    });
    b
}

/// A warehouse bay: 36 crates of 0.6 m (albedo 0.6) in a 6 × 6 grid on a 6 m floor (albedo 0.5)
/// under a slanted sun; a level's tile, whose median object is small next to the whole.
pub fn warehouse_bay() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let floor = b.material("floor", Vec3::splat(0.5), false);
    let wood = b.material("crate", Vec3::splat(0.6), false);
    b.object(
        "floor",
        MeshData::grid(Vec3::ZERO, Vec3::new(0.0, 0.0, 3.0), Vec3::new(3.0, 0.0, 0.0), 4),
        floor,
    );
    let crate_mesh = b.mesh(MeshData::cuboid(Vec3::splat(-0.3), Vec3::splat(0.3), false), wood);
    for i in 0..6 {
        for j in 0..6 {
            let at = Vec3::new(-2.5 + i as f32, 0.3, -2.5 + j as f32);
            b.node(&format!("crate {i},{j}"), crate_mesh, Mat4::from_translation(at));
        }
    }
    b.light(SynthLight::Directional {
        direction: Vec3::new(0.3, -1.0, 0.2).normalize(),
        illuminance: 1000.0,
        color: Vec3::ONE,
    });
    b
}

/// DepthOfFieldExample's lighting, reduced: an 8 m floor (albedo 0.5) under a slanted 6 830 lx
/// sun, with four emissive spheres of radius 0.08 m and radiance 20 (albedo 0.3) resting on
/// it 3 m apart. Beside a sphere its light is tens of lux; averaged over the floor it is a
/// hundredth of a percent of the sun's, below the noise floor nearly everywhere.
pub fn sun_with_faint_emitters() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let floor = b.material("floor", Vec3::splat(0.5), false);
    let lava = b.material_json(serde_json::json!({
        "name": "lava",
        "pbrMetallicRoughness": {"baseColorFactor": [0.3, 0.3, 0.3, 1.0], "metallicFactor": 0.0},
        "emissiveFactor": [1.0, 0.5, 0.2],
        "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 20.0}},
    }));
    b.object(
        "floor",
        MeshData::grid(Vec3::ZERO, Vec3::new(0.0, 0.0, 4.0), Vec3::new(4.0, 0.0, 0.0), 8),
        floor,
    );
    for (i, (x, z)) in [(-1.5, -1.5), (1.5, -1.5), (-1.5, 1.5), (1.5, 1.5)]
        .into_iter()
        .enumerate()
    {
        b.object(
            &format!("lava {i}"),
            MeshData::sphere(Vec3::new(x, 0.08, z), 0.08, 24, 12, false),
            lava,
        );
    }
    b.light(SynthLight::Directional {
        direction: Vec3::new(0.3, -1.0, 0.2).normalize(),
        illuminance: 6830.0,
        color: Vec3::ONE,
    });
    b
}

/// A 2 m wall (albedo 0.8) lit by a spot light in front of it, a 2 m receiver wall facing it
/// 2 m away (albedo 0.5), and a box (albedo 0.5) between them that hides a third of the lit
/// wall from the receiver's middle. The spot's cone lights the wall alone.
pub fn box_between_walls() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let lit = b.material("lit wall", Vec3::splat(0.8), false);
    let grey = b.material("grey", Vec3::splat(0.5), false);
    b.object(
        "lit wall",
        MeshData::grid(
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
            4,
        ),
        lit,
    );
    b.object(
        "receiver",
        MeshData::grid(
            Vec3::new(2.0, 1.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.0, 1.0, 0.0),
            4,
        ),
        grey,
    );
    b.object(
        "box",
        MeshData::cuboid(Vec3::new(0.8, 0.6, -0.4), Vec3::new(1.2, 1.4, 0.4), false),
        grey,
    );
    b.light(SynthLight::Spot {
        position: Vec3::new(0.7, 1.0, 0.0),
        direction: Vec3::NEG_X,
        intensity: 200.0,
        color: Vec3::ONE,
        inner: 0.9,
        outer: 1.0,
        range: None,
    });
    b
}
