// Direct irradiance from one punctual light at a tile of texel samples, with BVH shadow rays
// (src/physics.md, "Direct irradiance"): E = I·c·[n·l]₊·V·W(d)/d², E = E⊥·c·[n·(−dir)]₊·V.
// Each sample stores the sum over its receiving faces, each the mean over the sample's
// footprint points where they are bound, as src/direct/mod.rs does.

struct Params {
    light: Light,
    first: u32,
    count: u32,
    epsilon: f32,
    // 1: add to the output, 0: overwrite it
    accumulate: u32,
    // points of each sample's footprint in `footprint`; 0: the sample's own position
    footprint_points: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> samples: array<Sample>;
@group(0) @binding(2) var<storage, read> bvh_nodes: array<BvhNode>;
@group(0) @binding(3) var<storage, read> bvh_tris: array<BvhTri>;
// rgb: irradiance; a: loop iterations made (see bvh.wgsl)
@group(0) @binding(4) var<storage, read_write> irradiance: array<vec4f>;
// per sample, its footprint's points (src/texels/mod.rs `Texels::footprint`)
@group(0) @binding(5) var<storage, read> footprint: array<Footprint>;

fn one_side(l: Light, x: vec3f, n: vec3f, ng: vec3f) -> vec3f {
    if l.kind == LIGHT_DIRECTIONAL {
        let dir = -l.direction;
        if dot(ng, dir) <= 0.0 {
            return vec3f(0.0);
        }
        let c = dot(n, dir);
        if c <= 0.0 || occluded(x, dir, 3.4028235e38) {
            return vec3f(0.0);
        }
        return l.color * (l.intensity * c);
    }
    let to_light = l.position - x;
    let d2 = dot(to_light, to_light);
    if d2 <= 0.0 {
        return vec3f(0.0);
    }
    let d = sqrt(d2);
    let dir = to_light / d;
    if dot(ng, dir) <= 0.0 {
        return vec3f(0.0);
    }
    let c = dot(n, dir);
    let window = range_window(l, d);
    if c <= 0.0 || window <= 0.0 {
        return vec3f(0.0);
    }
    let intensity = intensity_toward(l, -dir);
    if all(intensity == vec3f(0.0)) || occluded(x, dir, d * (1.0 - 1e-5)) {
        return vec3f(0.0);
    }
    return intensity * (c * window / d2);
}

// src/direct/mod.rs `irradiance_face`: the mean over the footprint's points of a face lying
// `offset` along `ng` from them.
fn face(l: Light, i: u32, x: vec3f, n: vec3f, ng: vec3f, offset: f32) -> vec3f {
    if params.footprint_points == 0u {
        return one_side(l, x + offset * ng, n, ng);
    }
    var e = vec3f(0.0);
    for (var k = 0u; k < params.footprint_points; k++) {
        e += one_side(l, footprint[i].points[k].xyz + offset * ng, n, ng);
    }
    return e / f32(params.footprint_points);
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3u) {
    if id.x >= params.count {
        return;
    }
    // `samples` and `irradiance` are bound at the tile's window; `first` numbers it globally.
    let s = samples[id.x];
    let faces = s.faces;
    var e = vec3f(0.0);
    if (faces & FACE_FRONT) != 0u {
        e += face(params.light, id.x, s.position, s.normal.xyz, s.geometric_normal.xyz, 0.0);
    }
    if (faces & FACE_BACK) != 0u {
        e += face(params.light, id.x, s.position, -s.normal.xyz, -s.geometric_normal.xyz, 2.0 * params.epsilon);
    }
    irradiance[id.x] = accumulated(irradiance[id.x], e, f32(iterations), params.accumulate);
}
