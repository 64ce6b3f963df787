// One-bounce indirect irradiance at a tile of texel samples from every RSM (src/physics.md,
// "One-bounce indirect irradiance"), the GPU half of src/gather/{rsm,vpl}.rs with the same
// patterns, seeds, weights and clamps:
//   g(p) = (Φ_p/π)·[n_p·(x − x_p)]₊·[n·(x_p − x)]₊ / max(‖x − x_p‖², A⊥)²
// method 0 `rsm`: the polar pattern, Cranley–Patterson rotated per (light, receiver, face);
// method 1 `rsm-full`: every lit pixel; method 2 `vpl`: flux-importance-sampled pixels with
// BVH shadow rays.

struct Params {
    method: u32,
    first: u32,
    count: u32,
    entry_count: u32,
    // texel lift (face points) and scene epsilon (shadow-ray shortening)
    epsilon: f32,
    scene_epsilon: f32,
    seed: u32,
    // r_max as a fraction of the width; 0 is `cover` (the disc reaches every lit pixel)
    radius: f32,
    // 1: add to the output (later batches), 0: overwrite it
    accumulate: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}


struct Face {
    origin: vec3f,
    projection: u32,
    forward: vec3f,
    scale: f32,
    right: vec3f,
    size: u32,
    up: vec3f,
    first_pixel: u32,
    lo: vec3f,
    first_lit: u32,
    hi: vec3f,
    lit_count: u32,
    // the lit pixels' rectangle x0, y0, x1, y1, for `cover`
    lit_rect: vec4u,
}

// One face (or VPL set) and one range begin..end of its pattern, lit pixels or VPLs; the host
// cuts long loops into several entries and batches (src/gather/gpu.rs).
struct Entry {
    light: u32,
    face: u32,
    // the face's index within its RSM: the rotation stream is keyed by it
    face_index: u32,
    cube: u32,
    // N of the normalisation (pattern length, VPL samples; 0: every VPL, unweighted)
    samples: u32,
    begin: u32,
    end: u32,
    first_vpl: u32,
    vpl_count: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> samples: array<Sample>;
@group(0) @binding(2) var<storage, read> entries: array<Entry>;
@group(0) @binding(3) var<storage, read> faces: array<Face>;
@group(0) @binding(4) var<storage, read> pixels: array<PixelLight>;
@group(0) @binding(5) var<storage, read> lit: array<u32>;
// (ξ₁, sin 2πξ₂, cos 2πξ₂, 0) of the R2 pattern, computed on the CPU
@group(0) @binding(6) var<storage, read> pattern: array<vec4f>;
// VPLs with their cdf in x and pdf in y
// each VPL's pixel in `pixels`
@group(0) @binding(7) var<storage, read> vpl_pixel: array<u32>;
@group(0) @binding(8) var<storage, read> vpl_cdf: array<vec2f>;
@group(0) @binding(9) var<storage, read> bvh_nodes: array<BvhNode>;
@group(0) @binding(10) var<storage, read> bvh_tris: array<BvhTri>;
// rgb: irradiance; a: loop iterations made (see bvh.wgsl)
@group(0) @binding(11) var<storage, read_write> irradiance: array<vec4f>;
// the back face's part of `irradiance` (later bounces read back faces apart)
@group(0) @binding(12) var<storage, read_write> irradiance_back: array<vec4f>;

const TAU: f32 = 6.28318530717958647692;

// src/gather/rsm/near.rs `term`: the pixel as a disc of its own area A_p; within d² < NEAR·A_p/π
// its area integrated exactly (`near_term`).
fn term(e: PixelLight, x: vec3f, n: vec3f) -> vec3f {
    let d = x - e.position;
    let d2 = dot(d, d);
    if d2 < NEAR * e.disc {
        return near_term(e, x, n);
    }
    let cos_r = -dot(n, d);
    if cos_r <= 0.0 {
        return vec3f(0.0);
    }
    let cos_p = dot(e.normal, d);
    if cos_p <= 0.0 {
        return vec3f(0.0);
    }
    return e.flux_over_pi * (cos_p * cos_r / (d2 * (d2 + e.disc)));
}

const NEAR: f32 = 32.0;
// src/gather/rsm/near.rs `ROUNDING` (gpu::contract checks it): 8 ulps.
const ROUNDING: f32 = 9.536743e-7;

// src/gather/rsm/near.rs `near_term`: a square of area A_p by Lambert's polygon formula, clipped
// to the receiver's hemisphere.
fn near_term(e: PixelLight, x: vec3f, n: vec3f) -> vec3f {
    let m = max(abs(x), abs(e.position));
    if dot(e.normal, x - e.position) <= ROUNDING * max(m.x, max(m.y, m.z)) || e.disc <= 0.0 {
        return vec3f(0.0);
    }
    let h = 0.5 * sqrt(PI * e.disc);
    let frame = orthonormal_pair(e.normal);
    var square = array<vec3f, 4>(
        e.position - h * frame[0] - h * frame[1] - x,
        e.position + h * frame[0] - h * frame[1] - x,
        e.position + h * frame[0] + h * frame[1] - x,
        e.position - h * frame[0] + h * frame[1] - x,
    );
    var polygon: array<vec3f, 5>;
    var count = 0u;
    for (var i = 0u; i < 4u; i++) {
        let a = square[i];
        let c = square[(i + 1u) % 4u];
        let da = dot(n, a);
        let dc = dot(n, c);
        if da >= 0.0 {
            polygon[count] = a;
            count += 1u;
        }
        if (da >= 0.0) != (dc >= 0.0) {
            polygon[count] = a + (c - a) * (da / (da - dc));
            count += 1u;
        }
    }
    var f = 0.0;
    for (var i = 0u; i < count; i++) {
        let a = polygon[i];
        let c = polygon[(i + 1u) % count];
        let g = cross(a, c);
        let len = length(g);
        if len > 0.0 {
            f += atan2(len, dot(a, c)) * dot(n, g) / len;
        }
    }
    return e.flux_over_pi * (abs(f) / (2.0 * PI * e.disc));
}

fn behind(f: Face, x: vec3f, n: vec3f) -> bool {
    let c = select(f.lo, f.hi, n > vec3f(0.0));
    return dot(n, c - x) <= 0.0;
}

fn disc_centre(f: Face, cube: bool, x: vec3f) -> vec2f {
    let size = f32(f.size);
    let centre = vec2f(size * 0.5);
    let d = x - f.origin;
    if cube && dot(d, f.forward) <= 0.0 {
        return centre;
    }
    var a: f32;
    var b: f32;
    if f.projection == PROJECTION_PERSPECTIVE {
        let z = dot(d, f.forward);
        if z <= 1e-12 * length(d) {
            return centre;
        }
        a = dot(d, f.right) / (z * f.scale);
        b = dot(d, f.up) / (z * f.scale);
    } else {
        a = dot(d, f.right) / f.scale;
        b = dot(d, f.up) / f.scale;
    }
    return vec2f((a + 1.0) * 0.5 * size, (1.0 - b) * 0.5 * size);
}

fn polar_face(f: Face, r: Entry, shift: f32, rot: vec2f, x: vec3f, n: vec3f) -> vec3f {
    let size = i32(f.size);
    var c = disc_centre(f, r.cube != 0u, x);
    var r_pix = params.radius * f32(f.size);
    if params.radius <= 0.0 {
        // `cover`: centre clamped into the face, radius to the lit rectangle's farthest corner.
        c = clamp(c, vec2f(0.0), vec2f(f32(f.size)));
        let lo = vec2f(f.lit_rect.xy);
        let hi = vec2f(f.lit_rect.zw);
        r_pix = length(max(abs(c - lo), abs(hi - c)));
    }
    var sum = vec3f(0.0);
    for (var i = r.begin; i < r.end; i++) {
        iterations += 1u;
        let pt = pattern[i];
        var xi1 = pt.x + shift;
        if xi1 >= 1.0 {
            xi1 -= 1.0;
        }
        let dir = vec2f(pt.y * rot.y + pt.z * rot.x, pt.z * rot.y - pt.y * rot.x);
        let p = c + (r_pix * xi1) * dir;
        let px = i32(floor(p.x));
        let py = i32(floor(p.y));
        if px < 0 || py < 0 || px >= size || py >= size {
            continue;
        }
        sum += xi1 * term(pixels[f.first_pixel + u32(py * size + px)], x, n);
    }
    return sum * (TAU * r_pix * r_pix / f32(r.samples));
}

fn visible_term(v: PixelLight, x: vec3f, n: vec3f) -> vec3f {
    let g = term(v, x, n);
    if all(g == vec3f(0.0)) {
        return g;
    }
    let to = v.position - x;
    let d = length(to);
    if occluded(x, to / d, d - 2.0 * params.scene_epsilon) {
        return vec3f(0.0);
    }
    return g;
}

// First VPL whose cdf exceeds u (partition_point), as src/gather/vpl.rs picks.
fn pick(r: Entry, u: f32) -> u32 {
    var lo = 0u;
    var hi = r.vpl_count;
    while lo < hi {
        iterations += 1u;
        let mid = (lo + hi) / 2u;
        if vpl_cdf[r.first_vpl + mid].x <= u {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return min(lo, r.vpl_count - 1u);
}

fn from_entry(r: Entry, item: u32, x: vec3f, n: vec3f) -> vec3f {
    var e = vec3f(0.0);
    if params.method == METHOD_VPL {
        if r.samples == 0u {
            for (var k = r.begin; k < r.end; k++) {
                iterations += 1u;
                e += visible_term(pixels[vpl_pixel[r.first_vpl + k]], x, n);
            }
            return e;
        }
        let key = stream_key(params.seed, VPL_SELECT, r.light, item);
        for (var i = r.begin; i < r.end; i++) {
            iterations += 1u;
            let u = (f32(i) + stream_get(key, i, 0u)) / f32(r.samples);
            let k = pick(r, u);
            e += visible_term(pixels[vpl_pixel[r.first_vpl + k]], x, n) / vpl_cdf[r.first_vpl + k].y;
        }
        return e / f32(r.samples);
    }
    let f = faces[r.face];
    if behind(f, x, n) {
        return e;
    }
    if params.method == METHOD_RSM_FULL {
        for (var l = r.begin; l < r.end; l++) {
            iterations += 1u;
            e += term(pixels[lit[f.first_lit + l]], x, n);
        }
        return e;
    }
    let key = stream_key(params.seed, GATHER_ROTATION, r.light, item);
    let shift = stream_get(key, r.face_index, 0u);
    let angle = TAU * stream_get(key, r.face_index, 1u);
    return polar_face(f, r, shift, vec2f(sin(angle), cos(angle)), x, n);
}

fn receiver(item: u32, x: vec3f, n: vec3f) -> vec3f {
    var e = vec3f(0.0);
    for (var r = 0u; r < params.entry_count; r++) {
        iterations += 1u;
        e += from_entry(entries[r], item, x, n);
    }
    return e;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3u) {
    if id.x >= params.count {
        return;
    }
    let s = params.first + id.x;
    // `samples` and `irradiance` are bound at the tile's window; `first` numbers it globally.
    let smp = samples[id.x];
    let face_bits = smp.faces;
    var e = vec3f(0.0);
    // `item` numbers the receiving faces present, as `Texels::receivers` keys them.
    var k = 0u;
    if (face_bits & FACE_FRONT) != 0u {
        e += receiver(2u * s + k, smp.position, smp.normal.xyz);
        k += 1u;
    }
    var back = vec3f(0.0);
    if (face_bits & FACE_BACK) != 0u {
        let x = smp.position - 2.0 * params.epsilon * smp.geometric_normal.xyz;
        back = receiver(2u * s + k, x, -smp.normal.xyz);
        e += back;
    }
    irradiance[id.x] = accumulated(irradiance[id.x], e, f32(iterations), params.accumulate);
    irradiance_back[id.x] = accumulated(irradiance_back[id.x], back, 0.0, params.accumulate);
}
