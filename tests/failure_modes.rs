//! Known weak spots of a baker, each a generated scene: no NaN, Inf or negative texel, indirect
//! light within its physical bound, and the analytic value where the scene has one. Plus scale
//! invariance: the same room in metres, kilometres and millimetres.

mod common;

use glam::{Mat4, Quat, Vec3};
use lightbake::BakeSettings;
use lightbake::bake::Baked;
use lightbake::settings::Method;
use lightbake::testing::{self as synth, MeshData, SceneBuilder, SynthLight};

fn settings(method: Method) -> BakeSettings {
    BakeSettings {
        resolution: 64,
        samples: 64,
        rsm_size: 32,
        method,
        // One bounce: E₁ ≤ ρ·E_max is the first bounce's bound.
        bounces: lightbake::settings::Bounces::Fixed(1),
        ..BakeSettings::default()
    }
}

fn floor(b: &mut SceneBuilder, albedo: f32) {
    let m = b.material("floor", Vec3::splat(albedo), false);
    b.object(
        "floor",
        MeshData::quad(Vec3::ZERO, Vec3::new(0.0, 0.0, 2.0), Vec3::new(2.0, 0.0, 0.0)),
        m,
    );
}

fn point(position: Vec3, intensity: f32) -> SynthLight {
    SynthLight::Point {
        position,
        intensity,
        color: Vec3::ONE,
        range: None,
    }
}

/// Bakes with `rsm` and `vpl` and checks what must hold for any scene. One bounce cannot give
/// more than ρ_max × the largest direct irradiance anywhere, which visibility-aware `vpl`
/// respects; `rsm` ignores occlusion, so it is only held to finite and non-negative.
fn check(name: &str, b: &SceneBuilder) -> Baked {
    let mut last = None;
    for method in [Method::Rsm, Method::Vpl] {
        let baked = common::bake_scene(common::load_builder(b, &format!("{name}.glb")), &settings(method));
        for (what, v) in [("direct", &baked.direct), ("indirect", &baked.indirect)] {
            for e in v.iter() {
                assert!(
                    e.is_finite() && e.min_element() >= 0.0,
                    "{name} ({method:?}): {what} {e}"
                );
            }
        }
        for p in &baked.pages {
            assert!(
                p.direct
                    .iter()
                    .chain(&p.indirect)
                    .all(|e| e.is_finite() && e.min_element() >= 0.0),
                "{name}: page values"
            );
        }
        if method == Method::Vpl {
            let rho = baked
                .scene
                .materials
                .iter()
                .map(|m| m.base_color.max_element())
                .fold(0.0f32, f32::max);
            let e_max = baked.direct.iter().map(|e| e.max_element()).fold(0.0f32, f32::max);
            let worst = baked.indirect.iter().map(|e| e.max_element()).fold(0.0f32, f32::max);
            assert!(
                worst <= rho * e_max * 1.001 + 1e-6,
                "{name}: indirect {worst} above ρ·E_max = {}",
                rho * e_max
            );
        }
        last = Some(baked);
    }
    last.unwrap()
}

#[test]
fn contact_corner_thin_wall_and_grazing_light() {
    let mut b = SceneBuilder::new();
    floor(&mut b, 0.8);
    let w = b.material("wall", Vec3::splat(0.8), false);
    b.object(
        "wall",
        MeshData::quad(
            Vec3::new(0.0, 1.0, -2.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ),
        w,
    );
    b.light(point(Vec3::new(0.3, 0.4, -1.6), 5.0));
    check("corner", &b);

    check("two rooms", &synth::two_rooms());

    let mut b = SceneBuilder::new();
    floor(&mut b, 0.5);
    b.light(SynthLight::Directional {
        direction: Vec3::new(1.0, -0.01, 0.0).normalize(),
        illuminance: 100.0,
        color: Vec3::ONE,
    });
    let baked = check("grazing", &b);
    // E = E⊥·cos θ, cos θ = 0.01/|(1, −0.01, 0)|.
    let want = 100.0 * 0.01 / (1.0f32 + 1e-4).sqrt();
    assert!(
        baked.direct.iter().all(|e| (e.x - want).abs() < 1e-3 * want),
        "grazing direct should be {want}"
    );
}

#[test]
fn sub_texel_triangles_degenerate_and_coincident_faces() {
    let mut b = SceneBuilder::new();
    floor(&mut b, 0.5);
    let m = b.material("fine", Vec3::splat(0.6), false);
    // 128×128 cells on a 10 cm quad: many triangles per texel.
    b.object(
        "fine",
        MeshData::grid(
            Vec3::new(0.5, 0.3, 0.5),
            Vec3::new(0.05, 0.0, 0.0),
            Vec3::new(0.0, 0.0, -0.05),
            128,
        ),
        m,
    );
    let mut degenerate = MeshData::quad(
        Vec3::new(-0.5, 0.2, 0.0),
        Vec3::new(0.2, 0.0, 0.0),
        Vec3::new(0.0, 0.0, -0.2),
    );
    // Two more triangles: a repeated vertex and three collinear ones.
    degenerate
        .positions
        .extend([[0.0, 0.5, 0.0], [1.0, 0.5, 0.0], [2.0, 0.5, 0.0]]);
    degenerate.normals.as_mut().unwrap().extend([[0.0, 1.0, 0.0]; 3]);
    degenerate.indices.as_mut().unwrap().extend([0, 0, 1, 4, 5, 6]);
    b.object("degenerate", degenerate, m);
    // Two coincident copies of one quad.
    let twin = MeshData::quad(
        Vec3::new(-0.5, 0.4, 0.5),
        Vec3::new(0.2, 0.0, 0.0),
        Vec3::new(0.0, 0.0, -0.2),
    );
    b.object("twin a", twin.clone(), m);
    b.object("twin b", twin, m);
    b.light(point(Vec3::new(0.0, 1.5, 0.0), 10.0));
    check("small and degenerate", &b);
}

#[test]
fn mirrored_instanced_and_non_indexed_geometry() {
    let mut b = SceneBuilder::new();
    floor(&mut b, 0.5);
    let m = b.material("box", Vec3::splat(0.7), false);
    let cube = b.mesh(MeshData::cuboid(Vec3::splat(-0.2), Vec3::splat(0.2), false), m);
    b.node("a", cube, Mat4::from_translation(Vec3::new(-0.6, 0.2, 0.0)));
    b.node(
        "mirrored",
        cube,
        Mat4::from_scale_rotation_translation(Vec3::new(-1.0, 1.0, 1.0), Quat::IDENTITY, Vec3::new(0.6, 0.2, 0.0)),
    );
    b.object(
        "loose",
        MeshData::cuboid(Vec3::new(-0.1, 0.0, 0.5), Vec3::new(0.1, 0.3, 0.7), false).unindexed(),
        m,
    );
    b.light(point(Vec3::new(0.0, 1.5, 0.3), 10.0));
    let baked = check("instances", &b);
    // The mirrored instance is lit like its twin: its top faces receive the same mean light.
    let top = |name: &str| {
        let s = common::samples_of(&baked, name);
        let tops: Vec<f32> = s
            .iter()
            .filter(|&&i| baked.texels.normal[i].y > 0.99)
            .map(|&i| baked.direct[i].x)
            .collect();
        tops.iter().sum::<f32>() / tops.len() as f32
    };
    assert!(
        common::rel_err(top("mirrored"), top("a")) < 0.02,
        "{} vs {}",
        top("mirrored"),
        top("a")
    );
}

#[test]
fn lights_inside_geometry_black_lights_short_range_and_parallel_sun() {
    // A point light inside a closed box: nothing outside it receives light.
    let mut b = SceneBuilder::new();
    floor(&mut b, 0.5);
    let m = b.material("shell", Vec3::splat(0.5), false);
    b.object(
        "shell",
        MeshData::cuboid(Vec3::new(-0.3, 0.5, -0.3), Vec3::new(0.3, 1.1, 0.3), false),
        m,
    );
    b.light(point(Vec3::new(0.0, 0.8, 0.0), 20.0));
    let baked = check("light in a box", &b);
    assert!(
        common::samples_of(&baked, "floor")
            .iter()
            .all(|&s| baked.direct[s] == Vec3::ZERO && baked.indirect[s].max_element() < 1e-3)
    );

    // A zero-intensity light next to a real one changes nothing.
    let mut b = SceneBuilder::new();
    floor(&mut b, 0.5);
    b.light(point(Vec3::new(0.0, 1.0, 0.0), 3.0));
    let one = check("one light", &b);
    b.light(point(Vec3::new(0.5, 1.0, 0.0), 0.0));
    let two = check("plus a black light", &b);
    assert_eq!(one.direct, two.direct);

    // A spot whose range ends before the floor's far side: nothing beyond the range.
    let mut b = SceneBuilder::new();
    floor(&mut b, 0.5);
    b.light(SynthLight::Spot {
        position: Vec3::new(0.0, 0.5, 0.0),
        direction: Vec3::NEG_Y,
        intensity: 4.0,
        color: Vec3::ONE,
        inner: 1.2,
        outer: 1.5,
        range: Some(1.0),
    });
    let baked = check("short range", &b);
    for (s, e) in baked.direct.iter().enumerate() {
        // A texel holds the mean over its footprint: beyond the range where all of it is.
        let beyond = |p: &Vec3| (*p - Vec3::new(0.0, 0.5, 0.0)).length() > 1.0;
        if baked.texels.footprint_of(s).iter().all(beyond) {
            assert_eq!(*e, Vec3::ZERO, "light beyond the range at {}", baked.texels.position[s]);
        }
    }
    assert!(baked.direct.iter().any(|e| e.x > 0.0));

    // A sun parallel to the only surface: no light at all, and no NaN from the zero cosine.
    let mut b = SceneBuilder::new();
    floor(&mut b, 0.5);
    b.light(SynthLight::Directional {
        direction: Vec3::X,
        illuminance: 1000.0,
        color: Vec3::ONE,
    });
    let baked = check("parallel sun", &b);
    assert!(baked.direct.iter().chain(&baked.indirect).all(|e| *e == Vec3::ZERO));
}

/// The point-lit room scaled by `s`, with intensity scaled by s² so irradiance is unchanged.
fn scaled_room(s: f32) -> SceneBuilder {
    synth::cornell_box(Vec3::new(0.0, 1.2, 0.3) * s, 10.0 * s * s).scaled(s)
}

#[test]
fn the_same_room_in_metres_kilometres_and_millimetres_bakes_the_same() {
    let mean = |s: f32| {
        let b = common::bake_scene(
            common::load_builder(&scaled_room(s), "room.glb"),
            &settings(Method::Rsm),
        );
        let n = b.direct.len() as f64;
        (
            b.direct.iter().map(|e| e.x as f64).sum::<f64>() / n,
            b.indirect.iter().map(|e| e.x as f64).sum::<f64>() / n,
        )
    };
    let (d1, i1) = mean(1.0);
    for s in [1000.0, 0.001] {
        let (d, i) = mean(s);
        assert!((d / d1 - 1.0).abs() < 0.01, "scale {s}: direct {d} vs {d1}");
        assert!((i / i1 - 1.0).abs() < 0.01, "scale {s}: indirect {i} vs {i1}");
    }
}
