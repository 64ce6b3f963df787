// What every pass shares, included first in each (src/gpu/contract.rs is the Rust half and
// checks these structs and constants against naga's reading of them): the codes, the texel
// sample, the light and its emission as src/light.rs computes it, and the counter-based hash
// of src/sampling.rs.

const LIGHT_POINT: u32 = 0u;
const LIGHT_SPOT: u32 = 1u;
const LIGHT_DIRECTIONAL: u32 = 2u;
const LIGHT_COSINE: u32 = 3u;

const METHOD_RSM: u32 = 0u;
const METHOD_RSM_FULL: u32 = 1u;
const METHOD_VPL: u32 = 2u;

const PROJECTION_PERSPECTIVE: u32 = 0u;
const PROJECTION_ORTHOGRAPHIC: u32 = 1u;

const WRAP_REPEAT: u32 = 0u;
const WRAP_MIRRORED_REPEAT: u32 = 1u;
const WRAP_CLAMP: u32 = 2u;

// Sampling purposes (src/sampling.rs `purpose`).
const GATHER_ROTATION: u32 = 2u;
const VPL_SELECT: u32 = 3u;
const BOUNCE_ROTATION: u32 = 10u;

// Texel-sample faces (src/texels `FRONT`, `BACK`).
const FACE_FRONT: u32 = 1u;
const FACE_BACK: u32 = 2u;

// src/texels/mod.rs `Texels::footprint`: a sample's 2×2 strata on the surface.
struct Footprint {
    points: array<vec4f, 4>,
}

struct Sample {
    // lifted off the surface
    position: vec3f,
    // receiving faces: FACE_FRONT | FACE_BACK
    faces: u32,
    normal: vec4f,
    geometric_normal: vec4f,
}

// An RSM pixel as a small diffuse emitter (flux pre-divided by π; disc = A_p/π, its area on
// the surface over π), as the RSM pass leaves it on the device for the gather.
struct PixelLight {
    position: vec3f,
    disc: f32,
    normal: vec3f,
    _pad0: f32,
    flux_over_pi: vec3f,
    _pad1: f32,
}

// Punctual light emission: I(ω) with the spot cone t², the cosine lobe of emitter virtual
// lights, and the glTF range window W(d) = clamp(1 − (d/range)⁴, 0, 1).

struct Light {
    position: vec3f,
    // LIGHT_POINT, LIGHT_SPOT, LIGHT_DIRECTIONAL or LIGHT_COSINE (a virtual light)
    kind: u32,
    direction: vec3f,
    intensity: f32,
    color: vec3f,
    // 0 when the light has no range
    range: f32,
    cos_outer: f32,
    cos_inner: f32,
    two_sided: u32,
    _pad: u32,
}

fn cone_factor(l: Light, to_point: vec3f) -> f32 {
    if l.kind != LIGHT_SPOT {
        return 1.0;
    }
    let cos_theta = dot(to_point, l.direction);
    var t = 0.0;
    if l.cos_inner - l.cos_outer > 1e-6 {
        t = clamp((cos_theta - l.cos_outer) / (l.cos_inner - l.cos_outer), 0.0, 1.0);
    } else if cos_theta >= l.cos_outer {
        t = 1.0;
    }
    return t * t;
}

fn range_window(l: Light, d: f32) -> f32 {
    if l.range > 0.0 {
        let q = d / l.range;
        return clamp(1.0 - q * q * q * q, 0.0, 1.0);
    }
    return 1.0;
}

fn intensity_toward(l: Light, to_point: vec3f) -> vec3f {
    var factor = cone_factor(l, to_point);
    if l.kind == LIGHT_COSINE {
        let c = dot(l.direction, to_point);
        factor = select(max(c, 0.0), abs(c), l.two_sided != 0u);
    }
    return l.color * (l.intensity * factor);
}

// pcg_hash (Jarzynski & Olano 2020) and the keyed streams built on it, as src/sampling.rs.
fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn hash4(a: u32, b: u32, c: u32, d: u32) -> u32 {
    var h = pcg(a);
    h = pcg(h ^ b);
    h = pcg(h ^ c);
    return pcg(h ^ d);
}

fn stream_key(seed: u32, purpose: u32, light: u32, item: u32) -> u32 {
    return hash4(seed, purpose, light, item);
}

fn stream_get(key: u32, index: u32, dim: u32) -> f32 {
    return f32(hash4(key, index, dim, 0x9e3779b9u) >> 8u) * (1.0 / 16777216.0);
}

// Adds `v` to an output slot the invocation owns, or overwrites it; w keeps the most loop
// iterations any dispatch into the slot made (see bvh.wgsl).
fn accumulated(old: vec4f, v: vec3f, iterations: f32, accumulate: u32) -> vec4f {
    if accumulate != 0u {
        return vec4f(old.xyz + v, max(old.w, iterations));
    }
    return vec4f(v, iterations);
}

const PI: f32 = 3.14159265358979323846;

// glam's any_orthonormal_pair (Duff et al. 2017): tangent and bitangent of unit n.
fn orthonormal_pair(n: vec3f) -> array<vec3f, 2> {
    // Rust's signum reads the sign bit: −0.0 gives −1.
    let sign = select(1.0, -1.0, (bitcast<u32>(n.z) & 0x80000000u) != 0u);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    return array<vec3f, 2>(vec3f(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x), vec3f(b, sign + n.y * n.y * a, -n.y));
}
