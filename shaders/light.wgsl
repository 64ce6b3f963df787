// Punctual light emission, as src/light.rs computes it (PHYSICS.md, "Lights"): I(ω) with the
// spot cone t², the cosine lobe of emitter virtual lights, and the glTF range window.
// Prepended to the passes that need it.

struct Light {
    position: vec3f,
    // 0 point, 1 spot, 2 directional, 3 cosine (emitter virtual light)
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
    if l.kind != 1u {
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
    if l.kind == 3u {
        let c = dot(l.direction, to_point);
        factor = select(max(c, 0.0), abs(c), l.two_sided != 0u);
    }
    return l.color * (l.intensity * factor);
}
