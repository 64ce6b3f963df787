// Direct irradiance from one punctual light at a tile of texel samples, with BVH shadow rays
// (src/physics.md, "Direct irradiance"): E = I·c·[n·l]₊·V·W(d)/d², E = E⊥·c·[n·(−dir)]₊·V.
// Each sample stores the sum over its receiving faces, as src/direct/mod.rs does.

struct Params {
    light: Light,
    first: u32,
    count: u32,
    epsilon: f32,
    // 1: add to the output, 0: overwrite it
    accumulate: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> samples: array<Sample>;
@group(0) @binding(2) var<storage, read> bvh_nodes: array<BvhNode>;
@group(0) @binding(3) var<storage, read> bvh_tris: array<BvhTri>;
// rgb: irradiance; a: loop iterations made (see bvh.wgsl)
@group(0) @binding(4) var<storage, read_write> irradiance: array<vec4f>;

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
        e += one_side(params.light, s.position, s.normal.xyz, s.geometric_normal.xyz);
    }
    if (faces & FACE_BACK) != 0u {
        let x = s.position - 2.0 * params.epsilon * s.geometric_normal.xyz;
        e += one_side(params.light, x, -s.normal.xyz, -s.geometric_normal.xyz);
    }
    irradiance[id.x] = accumulated(irradiance[id.x], e, f32(iterations), params.accumulate);
}
