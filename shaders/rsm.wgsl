// Reflective shadow map of one light face, rasterized (src/physics.md, "Reflective shadow map").
// The camera follows src/rsm/view.rs: pixel (i, j) has image-plane coordinates
// a = (2(i + ½)/N − 1)·s along `right` and b = (1 − 2(j + ½)/N)·s along `up`, row 0 at the top.
// Depth is reversed (1 near, 0 far; infinite far plane for perspective faces), so Depth32Float
// keeps relative precision at every distance. Large faces are drawn in tiles: `tile_origin`
// and `tile_size` select a square of the N × N image.
// Targets: position + view depth, normal, flux Φ_p = ρ·I(ω)·W(d)·Δω (perspective) or
// ρ·E⊥·A⊥ (orthographic), albedo ρ.

struct Face {
    origin: vec3f,
    // PROJECTION_PERSPECTIVE or PROJECTION_ORTHOGRAPHIC
    projection: u32,
    forward: vec3f,
    // tan(half angle) or half extent
    scale: f32,
    right: vec3f,
    size: f32,
    up: vec3f,
    // reversed-depth constants: near distance (perspective) or far distance (orthographic)
    depth_range: f32,
    tile_origin: vec2f,
    tile_size: f32,
    pixel_area: f32,
    light: Light,
}

struct Material {
    base_color: vec3f,
    texture: i32,
    row0: vec4f,
    row1: vec4f,
    tex_coord: u32,
    double_sided: u32,
    _pad: vec2u,
}

struct TextureInfo {
    offset: u32,
    width: u32,
    height: u32,
    wrap: u32,
}

@group(0) @binding(0) var<uniform> face: Face;
@group(0) @binding(1) var<storage, read> positions: array<vec4f>;
@group(0) @binding(2) var<storage, read> normals: array<vec4f>;
@group(0) @binding(3) var<storage, read> uvs: array<vec4f>;
@group(0) @binding(4) var<storage, read> triangles: array<vec4u>;
@group(0) @binding(5) var<storage, read> materials: array<Material>;
@group(0) @binding(6) var<storage, read> textures: array<TextureInfo>;
@group(0) @binding(7) var<storage, read> texels: array<f32>;
// Δω of every pixel (perspective faces), computed in f64 on the CPU.
@group(0) @binding(8) var<storage, read> solid_angle: array<f32>;
// `lights`: the tile's position, normal and flux targets, copied into buffers (rows of
// `row_texels`), turned into the face's pixel lights for the gather.
@group(0) @binding(9) var<storage, read> target_position: array<vec4f>;
@group(0) @binding(10) var<storage, read> target_normal: array<vec4f>;
@group(0) @binding(11) var<storage, read> target_flux: array<vec4f>;
@group(0) @binding(12) var<storage, read_write> pixel_lights: array<PixelLight>;

struct Varyings {
    @builtin(position) clip: vec4f,
    @location(0) world: vec3f,
    @location(1) normal: vec3f,
    @location(2) uv: vec4f,
    @location(3) @interpolate(flat) triangle: u32,
}

@vertex
fn vs(@builtin(vertex_index) vi: u32) -> Varyings {
    let t = vi / 3u;
    let tri = triangles[t];
    let v = tri[vi % 3u];
    let p = positions[v].xyz;
    let d = p - face.origin;
    let x = dot(d, face.right) / face.scale;
    let y = dot(d, face.up) / face.scale;
    let z = dot(d, face.forward);
    var clip: vec4f;
    if face.projection == PROJECTION_PERSPECTIVE {
        clip = vec4f(x, y, face.depth_range, z);
    } else {
        clip = vec4f(x, y, 1.0 - z / face.depth_range, 1.0);
    }
    // Map the tile [o, o + T) of the N-pixel image onto the whole viewport.
    let k = face.size / face.tile_size;
    let ox = 2.0 * face.tile_origin.x / face.tile_size + 1.0;
    let oy = 2.0 * face.tile_origin.y / face.tile_size + 1.0;
    clip.x = (clip.x + clip.w) * k - ox * clip.w;
    clip.y = (clip.y - clip.w) * k + oy * clip.w;
    var out: Varyings;
    out.clip = clip;
    out.world = p;
    out.normal = normals[v].xyz;
    out.uv = uvs[v];
    out.triangle = t;
    return out;
}

fn wrap_index(i: i32, n: u32, mode: u32) -> u32 {
    let ni = i32(n);
    if mode == WRAP_CLAMP {
        return u32(clamp(i, 0, ni - 1));
    }
    var r = i % ni;
    if r < 0 {
        r += ni;
    }
    if mode == WRAP_REPEAT {
        return u32(r);
    }
    var p = i % (2 * ni);
    if p < 0 {
        p += 2 * ni;
    }
    return u32(select(2 * ni - 1 - p, p, p < ni));
}

fn texel(info: TextureInfo, x: i32, y: i32) -> vec3f {
    let xi = wrap_index(x, info.width, info.wrap & 255u);
    let yi = wrap_index(y, info.height, info.wrap >> 8u);
    let k = 3u * (info.offset + yi * info.width + xi);
    return vec3f(texels[k], texels[k + 1u], texels[k + 2u]);
}

// Bilinear, texel centres at (i + ½)/size, as src/scene/texture.rs samples.
fn sample_texture(info: TextureInfo, uv: vec2f) -> vec3f {
    let x = uv.x * f32(info.width) - 0.5;
    let y = uv.y * f32(info.height) - 0.5;
    let x0 = floor(x);
    let y0 = floor(y);
    let fx = x - x0;
    let fy = y - y0;
    let xi = i32(x0);
    let yi = i32(y0);
    let top = mix(texel(info, xi, yi), texel(info, xi + 1, yi), fx);
    let bottom = mix(texel(info, xi, yi + 1), texel(info, xi + 1, yi + 1), fx);
    return mix(top, bottom, fy);
}

fn albedo(m: Material, uv: vec4f) -> vec3f {
    if m.texture < 0 {
        return m.base_color;
    }
    let src = select(uv.xy, uv.zw, m.tex_coord == 1u);
    let st = vec2f(dot(m.row0.xyz, vec3f(src, 1.0)), dot(m.row1.xyz, vec3f(src, 1.0)));
    let info = textures[m.texture];
    return m.base_color * sample_texture(info, st);
}

struct Targets {
    @location(0) position: vec4f,
    @location(1) normal: vec4f,
    @location(2) flux: vec4f,
    @location(3) albedo: vec4f,
}

@fragment
fn fs(in: Varyings) -> Targets {
    let px = in.clip.xy + face.tile_origin;
    let n_px = face.size;
    let a = (2.0 * px.x / n_px - 1.0) * face.scale;
    let b = (1.0 - 2.0 * px.y / n_px) * face.scale;
    var dir = face.forward;
    if face.projection == PROJECTION_PERSPECTIVE {
        dir = normalize(face.forward + a * face.right + b * face.up);
    }
    let tri = triangles[in.triangle];
    let p0 = positions[tri.x].xyz;
    let gn_raw = cross(positions[tri.y].xyz - p0, positions[tri.z].xyz - p0);
    let gn_len = length(gn_raw);
    let gn = select(vec3f(0.0), gn_raw / gn_len, gn_len > 0.0);
    let n_len = length(in.normal);
    var n = select(gn, in.normal / n_len, n_len > 0.0);
    if dot(n, gn) < 0.0 {
        n = gn;
    }
    let m = materials[tri.w];
    let rho = albedo(m, in.uv);
    let front = dot(gn, -dir) > 0.0;
    var normal = n;
    var lit = true;
    if !front {
        if m.double_sided != 0u {
            normal = -n;
        } else {
            lit = false;
        }
    }
    // The hit on the triangle's plane along the pixel's ray, as the CPU's ray cast finds it:
    // the interpolated position is off by the rasterizer's error, which at grazing incidence
    // moves a point by percents of its distance from the plane's nearest point to the light.
    var ray_origin = face.origin;
    if face.projection != PROJECTION_PERSPECTIVE {
        ray_origin = face.origin + a * face.right + b * face.up;
    }
    let along = dot(gn_raw, dir);
    var world = in.world;
    if abs(along) > 1e-6 * gn_len {
        world = ray_origin + (dot(gn_raw, p0 - ray_origin) / along) * dir;
    }
    let d = length(world - face.origin);
    var flux: vec3f;
    if face.projection == PROJECTION_PERSPECTIVE {
        let i = u32(px.x);
        let j = u32(px.y);
        let omega = solid_angle[j * u32(n_px) + i];
        flux = rho * intensity_toward(face.light, dir) * range_window(face.light, d) * omega;
    } else {
        flux = rho * face.light.color * (face.light.intensity * face.pixel_area);
    }
    if !lit {
        flux = vec3f(0.0);
    }
    var out: Targets;
    out.position = vec4f(world, dot(world - face.origin, face.forward));
    out.normal = vec4f(normal, 1.0);
    out.flux = vec4f(flux, 0.0);
    out.albedo = vec4f(rho, 0.0);
    return out;
}


// The tile's pixels as pixel lights, as src/gather/light.rs `PixelLight::from_pixel` makes them
// from src/rsm/gpu.rs `pixel`: empty pixels (w < 0) are all zero; the footprint A⊥ is Δω·r²
// (perspective) or the pixel's area (orthographic), and the disc A_p/π = A⊥/(π·max(|n·ω|, 0.1))
// (src/rsm/view.rs `disc`).
@compute @workgroup_size(8, 8)
fn lights(@builtin(global_invocation_id) id: vec3u) {
    let tile = u32(face.tile_size);
    let n = u32(face.size);
    let i = u32(face.tile_origin.x) + id.x;
    let j = u32(face.tile_origin.y) + id.y;
    if id.x >= tile || id.y >= tile || i >= n || j >= n {
        return;
    }
    // Rows are padded to 256 bytes (COPY_BYTES_PER_ROW_ALIGNMENT), 16 texels of 16 bytes.
    let row_texels = (tile * 16u + 255u) / 256u * 16u;
    let k = id.y * row_texels + id.x;
    let pos = target_position[k];
    var out: PixelLight;
    if pos.w >= 0.0 {
        var footprint = face.pixel_area;
        var ray = face.forward;
        if face.projection == PROJECTION_PERSPECTIVE {
            let d = pos.xyz - face.origin;
            footprint = solid_angle[j * n + i] * dot(d, d);
            ray = select(vec3f(0.0), normalize(d), dot(d, d) > 0.0);
        }
        let normal = target_normal[k].xyz;
        out.position = pos.xyz;
        out.disc = footprint / (PI * max(abs(dot(normal, ray)), 0.1));
        out.normal = normal;
        out.flux_over_pi = target_flux[k].xyz / PI;
    }
    pixel_lights[j * n + i] = out;
}
