// One bounce in lightmap space (src/physics.md, "More bounces"), the GPU half of
// src/bounce/cpu.rs with the same rays, seeds and lookups: from each face of a tile's texel
// samples, `rays` cosine-distributed rays (a host-computed R2 set under a Cranley–Patterson
// rotation hashed from seed, bounce and receiver) find the closest surface, and each adds the
// radiosity ρ·E of the previous bounce read bilinearly from the texels of the hit's own chart:
//   E_{k+1}(x) ≈ (1/N)·Σ_i ρ(y_i)·E_k(y_i).
// With `source` 1 (`rsm-rays`' first bounce, src/bounce/rsm.rs) a hit reads the RSMs' pixels
// instead: B_p where it projects into pixel p, faces the way p's surface does and lies on it.

struct Params {
    first: u32,
    count: u32,
    epsilon: f32,
    rays: u32,
    bounce: u32,
    seed: u32,
    width: u32,
    height: u32,
    // 0: the lightmap's radiosity; 1: the RSMs' surfels
    source: u32,
    face_count: u32,
    // points of each sample's footprint the rays leave from; 0: the sample's own position
    footprint_points: u32,
    _pad0: u32,
}

// One scene triangle's place in the lightmap.
struct BounceTriangle {
    uv0: vec2f,
    uv1: vec2f,
    uv2: vec2f,
    page: u32,
    chart: u32,
    double_sided: u32,
    _pad: u32,
}

// src/bounce/rsm.rs `SurfelFace`: one RSM face, its surfels from `first` on, row-major.
struct SurfelFace {
    origin: vec3f,
    projection: u32,
    forward: vec3f,
    scale: f32,
    right: vec3f,
    size: u32,
    up: vec3f,
    first: u32,
}

// src/bounce/rsm.rs `Surfel`: x_p, τ_p, n_p and B_p of one RSM pixel.
struct Surfel {
    position: vec3f,
    tolerance: f32,
    normal: vec3f,
    _pad: f32,
    radiosity: vec3f,
    _pad2: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> samples: array<Sample>;
@group(0) @binding(2) var<storage, read> bvh_nodes: array<BvhNode>;
@group(0) @binding(3) var<storage, read> bvh_tris: array<BvhTri>;
// the scene triangle of each BVH leaf triangle
@group(0) @binding(4) var<storage, read> leaf_triangle: array<u32>;
@group(0) @binding(5) var<storage, read> triangles: array<BounceTriangle>;
// the texel of every page pixel (0xffffffff where none), and every texel's chart
@group(0) @binding(6) var<storage, read> texel_of: array<u32>;
@group(0) @binding(7) var<storage, read> texel_chart: array<u32>;
// per texel, the front and back faces' radiosity ρ·E_k
@group(0) @binding(8) var<storage, read> radiosity_front: array<vec4f>;
@group(0) @binding(9) var<storage, read> radiosity_back: array<vec4f>;
@group(0) @binding(10) var<storage, read> pattern: array<vec2f>;
@group(0) @binding(11) var<storage, read_write> irradiance: array<vec4f>;
@group(0) @binding(12) var<storage, read_write> irradiance_back: array<vec4f>;
@group(0) @binding(13) var<storage, read> surfel_faces: array<SurfelFace>;
@group(0) @binding(14) var<storage, read> surfels: array<Surfel>;
// per sample, its footprint's points (src/texels/mod.rs `Texels::footprint`)
@group(0) @binding(15) var<storage, read> footprint: array<Footprint>;

const TAU: f32 = 6.28318530717958647692;
const NO_TEXEL: u32 = 0xffffffffu;

// src/sampling.rs `cosine_direction`, in glam's any_orthonormal_pair frame.
fn cosine_direction(n: vec3f, u: vec2f) -> vec3f {
    let r = sqrt(u.x);
    // cos, sin of 2π·u.y from an angle in [−π, π), where the driver's sin and cos are accurate.
    let phi = TAU * (u.y - 0.5);
    let frame = orthonormal_pair(n);
    return normalize(frame[0] * (-r * cos(phi)) + frame[1] * (-r * sin(phi)) + n * sqrt(max(1.0 - u.x, 0.0)));
}

// src/bvh.rs `barycentric`: the hit point's weights, from the point.
fn barycentric(p: vec3f, a: vec3f, b: vec3f, c: vec3f) -> vec3f {
    let e0 = b - a;
    let e1 = c - a;
    let ep = p - a;
    let d00 = dot(e0, e0);
    let d01 = dot(e0, e1);
    let d11 = dot(e1, e1);
    let d20 = dot(ep, e0);
    let d21 = dot(ep, e1);
    let denom = d00 * d11 - d01 * d01;
    if abs(denom) < F32_MIN_POSITIVE {
        return vec3f(1.0, 0.0, 0.0);
    }
    let v = clamp((d11 * d20 - d01 * d21) / denom, 0.0, 1.0);
    let w = clamp((d00 * d21 - d01 * d20) / denom, 0.0, 1.0 - v);
    return vec3f(1.0 - v - w, v, w);
}

fn radiosity(t: u32, back_face: bool) -> vec3f {
    if back_face {
        return radiosity_back[t].xyz;
    }
    return radiosity_front[t].xyz;
}

// src/bounce/lookup.rs `bilinear`: the four nearest texels of `chart`, renormalised; else the
// texel under `uv`.
fn bilinear(page: u32, uv: vec2f, chart: u32, back_face: bool) -> vec3f {
    let w = params.width;
    let h = params.height;
    let p = vec2f(uv.x * f32(w) - 0.5, uv.y * f32(h) - 0.5);
    let f = floor(p);
    let fx = p.x - f.x;
    let fy = p.y - f.y;
    let x0 = i32(f.x);
    let y0 = i32(f.y);
    let base = page * w * h;
    var sum = vec3f(0.0);
    var weight = 0.0;
    for (var k = 0u; k < 4u; k++) {
        iterations += 1u;
        let dx = i32(k & 1u);
        let dy = i32(k >> 1u);
        let wx = select(1.0 - fx, fx, dx == 1);
        let wy = select(1.0 - fy, fy, dy == 1);
        let wt = wx * wy;
        let x = x0 + dx;
        let y = y0 + dy;
        if x < 0 || y < 0 || x >= i32(w) || y >= i32(h) || wt <= 0.0 {
            continue;
        }
        let t = texel_of[base + u32(y) * w + u32(x)];
        if t != NO_TEXEL && texel_chart[t] == chart {
            sum += wt * radiosity(t, back_face);
            weight += wt;
        }
    }
    if weight > 0.0 {
        return sum / weight;
    }
    let nx = u32(clamp(i32(uv.x * f32(w)), 0, i32(w) - 1));
    let ny = u32(clamp(i32(uv.y * f32(h)), 0, i32(h) - 1));
    let t = texel_of[base + ny * w + nx];
    if t == NO_TEXEL {
        return vec3f(0.0);
    }
    return radiosity(t, back_face);
}

// src/bounce/rsm.rs `RsmRadiosity::at`: B(y) of hit `y`, reached along `dir`, on a surface
// of unit normal `facing` on the side the ray arrives at.
fn rsm_radiosity(y: vec3f, dir: vec3f, facing: vec3f) -> vec3f {
    var b = vec3f(0.0);
    for (var i = 0u; i < params.face_count; i++) {
        iterations += 1u;
        let f = surfel_faces[i];
        let d = y - f.origin;
        var a = dot(d, f.right) / f.scale;
        var c = dot(d, f.up) / f.scale;
        if f.projection == PROJECTION_PERSPECTIVE {
            let z = dot(d, f.forward);
            if z <= 1e-12 * length(d) {
                continue;
            }
            a = dot(d, f.right) / (z * f.scale);
            c = dot(d, f.up) / (z * f.scale);
        }
        let n = f32(f.size);
        let px = (a + 1.0) * 0.5 * n;
        let py = (1.0 - c) * 0.5 * n;
        if !(px >= 0.0 && py >= 0.0 && px < n && py < n) {
            continue;
        }
        let s = surfels[f.first + u32(py) * f.size + u32(px)];
        if dot(s.normal, facing) >= 0.5 && dot(s.normal, dir) < 0.0 && abs(dot(s.normal, y - s.position)) <= s.tolerance {
            b += s.radiosity;
        }
    }
    return b;
}

// Ray i of N leaves from footprint point ⌊i·M/N⌋ of M, `offset` along `ng` from it (src/bounce/cpu.rs
// `origins`); else from `x`.
fn origin(index: u32, i: u32, x: vec3f, ng: vec3f, offset: f32) -> vec3f {
    if params.footprint_points == 0u {
        return x;
    }
    return footprint[index].points[i * params.footprint_points / max(params.rays, 1u)].xyz + offset * ng;
}

fn receiver(key: u32, index: u32, x: vec3f, n: vec3f, ng: vec3f, offset: f32) -> vec3f {
    let stream = stream_key(params.seed, BOUNCE_ROTATION, params.bounce, key);
    let shift = vec2f(stream_get(stream, 0u, 0u), stream_get(stream, 0u, 1u));
    var sum = vec3f(0.0);
    for (var i = 0u; i < params.rays; i++) {
        iterations += 1u;
        let u = fract(pattern[i] + shift);
        let dir = cosine_direction(n, u);
        if dot(dir, ng) <= 0.0 {
            continue;
        }
        // Hits nearer than the texel lift are a touching surface's (src/bounce/cpu.rs).
        let o = origin(index, i, x, ng, offset);
        let hit = trace(o, dir, params.epsilon, 3.4e38, false);
        if hit.t < 0.0 {
            continue;
        }
        let tri = bvh_tris[hit.leaf];
        let gn = cross(tri.v1.xyz - tri.v0.xyz, tri.v2.xyz - tri.v0.xyz);
        let back_face = dot(gn, dir) >= 0.0;
        let info = triangles[leaf_triangle[hit.leaf]];
        if back_face && info.double_sided == 0u {
            continue;
        }
        if params.source == 1u {
            let facing = normalize(select(gn, -gn, back_face));
            sum += rsm_radiosity(o + hit.t * dir, dir, facing);
            continue;
        }
        let w = barycentric(o + hit.t * dir, tri.v0.xyz, tri.v1.xyz, tri.v2.xyz);
        let uv = w.x * info.uv0 + w.y * info.uv1 + w.z * info.uv2;
        sum += bilinear(info.page, uv, info.chart, back_face);
    }
    return sum / f32(max(params.rays, 1u));
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3u) {
    if id.x >= params.count {
        return;
    }
    let s = params.first + id.x;
    // `samples` and the outputs are bound at the tile's window; `first` numbers it globally.
    let smp = samples[id.x];
    var e = vec3f(0.0);
    var back = vec3f(0.0);
    var k = 0u;
    if (smp.faces & FACE_FRONT) != 0u {
        e += receiver(2u * s + k, id.x, smp.position, smp.normal.xyz, smp.geometric_normal.xyz, 0.0);
        k += 1u;
    }
    if (smp.faces & FACE_BACK) != 0u {
        let x = smp.position - 2.0 * params.epsilon * smp.geometric_normal.xyz;
        back = receiver(2u * s + k, id.x, x, -smp.normal.xyz, -smp.geometric_normal.xyz, 2.0 * params.epsilon);
        e += back;
    }
    irradiance[id.x] = vec4f(e, f32(iterations));
    irradiance_back[id.x] = vec4f(back, 0.0);
}
