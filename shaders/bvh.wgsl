// Ray queries through the obvhs BVH2 (src/gpu/scene.rs uploads it), shadow rays and closest
// hits, with the same closed-edge Möller–Trumbore test as src/bvh.rs, so GPU and CPU rays agree
// ray for ray.
// Prepended to the passes that trace rays; they declare bindings `bvh_nodes` and `bvh_tris`.

// obvhs::bvh2::node::Bvh2Node: an Aabb of two Vec3A (16 bytes each), then the counts.
struct BvhNode {
    lo: vec3f,
    _pad0: u32,
    hi: vec3f,
    _pad1: u32,
    // 0 for inner nodes, whose children are nodes first_index and first_index + 1
    prim_count: u32,
    first_index: u32,
    meta1: u32,
    meta2: u32,
}

struct BvhTri {
    v0: vec4f,
    v1: vec4f,
    v2: vec4f,
}

const BVH_STACK: u32 = 128u;

// Loop iterations this invocation has made, in every loop: llvmpipe silently ends all loops of
// an invocation after 65 535 in all, so the passes report the count and the host reruns
// smaller pieces of work when it comes close.
var<private> iterations: u32 = 0u;
// src/bvh/wide `EDGE`, the CPU triangle test's barycentric slack (gpu::contract checks it).
const EDGE: f32 = 1e-6;
const F32_MIN_POSITIVE: f32 = 1.17549435e-38;
const F32_EPSILON: f32 = 1.1920929e-7;

// The hit in [t_min, t_max), or −1.
fn ray_triangle(t: BvhTri, o: vec3f, d: vec3f, t_min: f32, t_max: f32) -> f32 {
    let e1 = t.v1.xyz - t.v0.xyz;
    let e2 = t.v2.xyz - t.v0.xyz;
    let pvec = cross(d, e2);
    let det = dot(e1, pvec);
    if abs(det) < F32_MIN_POSITIVE {
        return -1.0;
    }
    let inv = 1.0 / det;
    let tvec = o - t.v0.xyz;
    let u = dot(tvec, pvec) * inv;
    if u < -EDGE || u > 1.0 + EDGE {
        return -1.0;
    }
    let qvec = cross(tvec, e1);
    let v = dot(d, qvec) * inv;
    if v < -EDGE || u + v > 1.0 + EDGE {
        return -1.0;
    }
    let hit_t = dot(e2, qvec) * inv;
    if hit_t >= t_min && hit_t < t_max {
        return hit_t;
    }
    return -1.0;
}

fn ray_box(lo: vec3f, hi: vec3f, o: vec3f, inv_d: vec3f, t_max: f32) -> bool {
    let t0 = (lo - o) * inv_d;
    let t1 = (hi - o) * inv_d;
    let near = max(max(min(t0.x, t1.x), min(t0.y, t1.y)), min(t0.z, t1.z));
    let far = min(min(max(t0.x, t1.x), max(t0.y, t1.y)), max(t0.z, t1.z));
    return near <= far && far >= 0.0 && near <= t_max;
}

struct Closest {
    t: f32,
    // the BVH leaf triangle hit (an index into bvh_tris)
    leaf: u32,
}

// The closest triangle on the ray within [t_min, t_max) (t < 0 for a miss); with `any_hit`, the
// first one found.
fn trace(o: vec3f, d: vec3f, t_min: f32, t_max_in: f32, any_hit: bool) -> Closest {
    var best = Closest(-1.0, 0u);
    if t_max_in <= 0.0 {
        return best;
    }
    // obvhs's safe inverse: near-zero components become ±1/ε, never ±∞ (whose products with a
    // zero distance are NaN).
    let small = abs(d) <= vec3f(F32_EPSILON);
    let inv_d = select(1.0 / d, select(vec3f(1.0), vec3f(-1.0), d < vec3f(0.0)) / F32_EPSILON, small);
    var t_max = t_max_in;
    var stack: array<u32, BVH_STACK>;
    var top = 1u;
    stack[0] = 0u;
    while top > 0u {
        iterations += 1u;
        top -= 1u;
        let node = bvh_nodes[stack[top]];
        if !ray_box(node.lo, node.hi, o, inv_d, t_max) {
            continue;
        }
        if node.prim_count > 0u {
            for (var k = 0u; k < node.prim_count; k++) {
                iterations += 1u;
                let hit_t = ray_triangle(bvh_tris[node.first_index + k], o, d, t_min, t_max);
                if hit_t >= 0.0 {
                    best = Closest(hit_t, node.first_index + k);
                    if any_hit {
                        return best;
                    }
                    t_max = hit_t;
                }
            }
        } else if top + 2u <= BVH_STACK {
            stack[top] = node.first_index;
            stack[top + 1u] = node.first_index + 1u;
            top += 2u;
        }
    }
    return best;
}

// True when something lies on the ray within [0, t_max).
fn occluded(o: vec3f, d: vec3f, t_max: f32) -> bool {
    return trace(o, d, 0.0, t_max, true).t >= 0.0;
}
