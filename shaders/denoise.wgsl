// One level of the lightmap denoiser (src/denoise/mod.rs), the GPU half of src/denoise/cpu.rs
// with the same weights: each texel blends its 3×3 chart neighbours at `step` texels with
//   w = h_x·h_y · max(0, n_p·n_q)^σ_n · exp(−(n_p·(x_q − x_p)/t)²)
//       · exp(−|l_p − l_q|/(σ_l·√Var_p + ε·max(l_p, l_q))) · exp(−Δ_q/(σ_l·√Var_p + ε·l_p)) · V(p, q),
// Δ_q = l_p·(min(κ·r², 1) + [q one-sided]·r), r = ‖x_q − x_p‖/R_p, one-sided where q's mirror
// image across p is missing (src/denoise/mod.rs, `predicted_change`);
// V from a shadow ray between the two texels; `prefilter` averages the variance alone.

struct Params {
    step: i32,
    prefilter: u32,
    layers: u32,
    texel_count: u32,
    width: u32,
    height: u32,
    epsilon: f32,
    _pad: u32,
}

// One texel as the filter reads it.
struct DenoiseTexel {
    position: vec3f,
    size: f32,
    normal: vec3f,
    chart: u32,
    page: u32,
    pixel: u32,
    instance: u32,
    // R_p, Ward's harmonic mean distance (src/reach.rs)
    reach: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> texels: array<DenoiseTexel>;
@group(0) @binding(2) var<storage, read> bvh_nodes: array<BvhNode>;
@group(0) @binding(3) var<storage, read> bvh_tris: array<BvhTri>;
// the texel of every page pixel (0xffffffff where none)
@group(0) @binding(4) var<storage, read> texel_of: array<u32>;
// layer-major: layer k of texel t at k·texel_count + t
@group(0) @binding(5) var<storage, read> values_in: array<vec4f>;
@group(0) @binding(6) var<storage, read> variance_in: array<f32>;
@group(0) @binding(7) var<storage, read_write> values_out: array<vec4f>;
@group(0) @binding(8) var<storage, read_write> variance_out: array<f32>;

const SIGMA_L: f32 = 4.0;
const CURVATURE: f32 = 4.0;
const SIGMA_N: f32 = 32.0;
const EPSILON_L: f32 = 1e-3;
const MAX_LAYERS: u32 = 4u;

fn luminance(c: vec3f) -> f32 {
    return 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
}

fn value(t: u32) -> vec3f {
    var sum = vec3f(0.0);
    for (var k = 0u; k < params.layers; k++) {
        sum += values_in[k * params.texel_count + t].xyz;
    }
    return sum;
}

const NONE: u32 = 0xffffffffu;

// The texel of p's chart at offset (i − 1, j − 1)·step on its page, or NONE.
fn neighbour(tp: DenoiseTexel, px: i32, py: i32, i: i32, j: i32) -> u32 {
    let x = px + (i - 1) * params.step;
    let y = py + (j - 1) * params.step;
    if x < 0 || y < 0 || x >= i32(params.width) || y >= i32(params.height) {
        return NONE;
    }
    let q = texel_of[tp.page * params.width * params.height + u32(y) * params.width + u32(x)];
    if q == NONE {
        return NONE;
    }
    let tq = texels[q];
    if tq.chart != tp.chart || tq.instance != tp.instance {
        return NONE;
    }
    return q;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3u) {
    let p = id.x;
    if p >= params.texel_count {
        return;
    }
    let tp = texels[p];
    let px = i32(tp.pixel % params.width);
    let py = i32(tp.pixel / params.width);
    let lp = luminance(value(p));
    let var_p = variance_in[p];
    let h = array<f32, 3>(0.25, 0.5, 0.25);
    var w_sum = 0.0;
    var var_sum = 0.0;
    var var_mean = 0.0;
    var v_sum: array<vec3f, 4>;
    for (var j = 0; j < 3; j++) {
        for (var i = 0; i < 3; i++) {
            let q = neighbour(tp, px, py, i, j);
            if q == NONE {
                continue;
            }
            let tq = texels[q];
            var w = h[i] * h[j];
            if q != p {
                let c = max(dot(tp.normal, tq.normal), 0.0);
                let plane = dot(tp.normal, tq.position - tp.position) / max(tp.size, 1e-12);
                w *= pow(c, SIGMA_N) * exp(-plane * plane);
                if params.prefilter == 0u {
                    let lq = luminance(value(q));
                    // The noise of l_p − l_q, the same from either side.
                    let noise = SIGMA_L * sqrt(max(var_p, 0.0) + max(variance_in[q], 0.0));
                    let scale = noise + EPSILON_L * max(lp, lq);
                    w *= select(0.0, exp(-abs(lp - lq) / scale), scale > 0.0);
                    // Ward's predicted change: the curve a symmetric pair averages in, and the
                    // slope where q's mirror image across p is missing, weighed against the noise.
                    // Nothing around (R_p at f32's largest value): no change.
                    let r = select(length(tq.position - tp.position) / tp.reach, 0.0, tp.reach >= 3.40282347e38);
                    let one_sided = neighbour(tp, px, py, 2 - i, 2 - j) == NONE;
                    let change = lp * (min(CURVATURE * r * r, 1.0) + select(0.0, r, one_sided));
                    let s = noise + EPSILON_L * lp;
                    w *= select(0.0, exp(-change / s), s > 0.0);
                }
                if w > 0.0 {
                    // Each pair is traced one way, as the CPU does: from the texel whose
                    // neighbour the other is at offset (1, 0), (−1, 1), (0, 1) or (1, 1).
                    let forward = 3 * j + i > 4;
                    let origin = select(tq.position, tp.position, forward);
                    let d = select(tp.position, tq.position, forward) - origin;
                    let len = length(d);
                    if len > 0.0 && occluded(origin, d / len, len - params.epsilon) {
                        w = 0.0;
                    }
                }
            }
            w_sum += w;
            for (var k = 0u; k < min(params.layers, MAX_LAYERS); k++) {
                v_sum[k] += w * values_in[k * params.texel_count + q].xyz;
            }
            var_sum += w * w * variance_in[q];
            var_mean += w * variance_in[q];
        }
    }
    for (var k = 0u; k < min(params.layers, MAX_LAYERS); k++) {
        let i = k * params.texel_count + p;
        if params.prefilter != 0u {
            values_out[i] = vec4f(values_in[i].xyz, f32(iterations));
        } else {
            values_out[i] = vec4f(v_sum[k] / w_sum, f32(iterations));
        }
    }
    if params.prefilter != 0u {
        variance_out[p] = var_mean / w_sum;
    } else {
        variance_out[p] = var_sum / (w_sum * w_sum);
    }
}
