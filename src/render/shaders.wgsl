// The dance scene: a sky gradient, a floor with a grid and soft blob shadows, and the dancers as
// shaded capsules (cylinders and spheres, instanced).

struct Camera {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    // xyz: direction the key light travels; w: fog distance (metres).
    light: vec4<f32>,
    // Sky colours: top, horizon.
    sky_top: vec4<f32>,
    sky_horizon: vec4<f32>,
    // x: grid spacing (m), y: floor fade start (m), z: floor fade end (m), w: horizon (NDC y).
    floor: vec4<f32>,
};

@group(0) @binding(0) var<uniform> cam: Camera;

// All colours here are linear light (the CPU converts sRGB inputs); `encode` turns them into
// display values for the 8-bit target.
// sRGB 0.80 -> 0.604, 0.76 -> 0.539, 0.55 -> 0.262, 0.42 -> 0.147.
fn encode(c: vec3<f32>) -> vec3<f32> {
    // x^(1/2.2) ~ 0.875 x^(1/2) + 0.125 x^(1/4): within 0.007 over [0, 1], two square roots.
    let s = sqrt(max(c, vec3<f32>(0.0)));
    return min(s * 0.875 + sqrt(s) * 0.125, vec3<f32>(1.0));
}

// ---------- sky: a full-screen triangle ----------
struct SkyOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) v: f32,
};

@vertex
fn vs_sky(@builtin(vertex_index) i: u32) -> SkyOut {
    // Only the band above the horizon (cam.floor.w, in NDC y): the floor covers the rest.
    let h = clamp(cam.floor.w - 0.01, -1.0, 1.0);
    var p = array<vec2<f32>, 6>(vec2<f32>(-1.0, h), vec2<f32>(1.0, h), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, h), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0));
    var o: SkyOut;
    o.pos = vec4<f32>(p[i], 1.0, 1.0);
    o.v = (p[i].y - h) / max(1.0 - h, 1e-3);
    return o;
}

@fragment
fn fs_sky(i: SkyOut) -> @location(0) vec4<f32> {
    let t = clamp(i.v, 0.0, 1.0);
    return vec4<f32>(encode(mix(cam.sky_horizon.rgb, cam.sky_top.rgb, t)), 1.0);
}

// ---------- floor ----------
struct FloorOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) world: vec3<f32>,
};

@vertex
fn vs_floor(@builtin(vertex_index) i: u32) -> FloorOut {
    let s = cam.floor.z * 1.5;
    var p = array<vec2<f32>, 6>(vec2<f32>(-s, -s), vec2<f32>(s, -s), vec2<f32>(s, s), vec2<f32>(-s, -s), vec2<f32>(s, s), vec2<f32>(-s, s));
    let c = vec2<f32>(cam.eye.x, cam.eye.z);
    let w = vec3<f32>(p[i].x + c.x, 0.0, p[i].y + c.y);
    var o: FloorOut;
    o.pos = cam.view_proj * vec4<f32>(w, 1.0);
    o.world = w;
    return o;
}

// Distance-to-line coverage of grid lines, antialiased by the screen-space footprint `fw`.
fn grid_line(coord: f32, fw: f32, spacing: f32, width: f32) -> f32 {
    let g = abs(fract(coord / spacing + 0.5) - 0.5) * spacing;
    return clamp((width + fw * 1.5 - g) / (fw * 1.5), 0.0, 1.0);
}

@fragment
fn fs_floor(i: FloorOut) -> @location(0) vec4<f32> {
    let spacing = cam.floor.x;
    let fx = max(fwidth(i.world.x), 1e-4);
    let fz = max(fwidth(i.world.z), 1e-4);
    let major = max(grid_line(i.world.x, fx, spacing * 4.0, 0.012), grid_line(i.world.z, fz, spacing * 4.0, 0.012));
    let minor = max(grid_line(i.world.x, fx, spacing, 0.006), grid_line(i.world.z, fz, spacing, 0.006));
    // A faint checkerboard of 4 x 4 cells: two half-period tests instead of integer maths.
    let cx = fract(i.world.x / (spacing * 8.0)) < 0.5;
    let cz = fract(i.world.z / (spacing * 8.0)) < 0.5;
    let checker = select(0.0, 1.0, cx == cz);
    var base = mix(vec3<f32>(0.604, 0.604, 0.571), vec3<f32>(0.539, 0.539, 0.508), checker);
    base = mix(base, vec3<f32>(0.262, 0.272, 0.283), minor * 0.55);
    base = mix(base, vec3<f32>(0.147, 0.154, 0.175), major * 0.75);
    // Light falloff away from the dancers (a spotlight on the stage), then fade into the sky.
    let d = distance(vec2<f32>(i.world.x, i.world.z), vec2<f32>(cam.eye.x, cam.eye.z));
    let fade = smoothstep(cam.floor.y, cam.floor.z, d);
    let lit = base * (1.0 - 0.25 * smoothstep(2.0, cam.floor.y, d));
    return vec4<f32>(encode(mix(lit, cam.sky_horizon.rgb, fade)), 1.0);
}

// ---------- blob shadows: instanced quads on the floor ----------
struct ShadowIn {
    @location(0) a: vec4<f32>, // xz of one end, zw: xz of the other end
    @location(1) p: vec4<f32>, // x: radius, y: strength, z: blur, w: unused
};

struct ShadowOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) xz: vec2<f32>,
    @location(1) a: vec4<f32>,
    @location(2) p: vec4<f32>,
};

@vertex
fn vs_shadow(@builtin(vertex_index) vi: u32, s: ShadowIn) -> ShadowOut {
    let a = s.a.xy;
    let b = s.a.zw;
    let r = s.p.x + s.p.z;
    // A quad along the segment (a capsule's footprint), not its bounding box.
    let ab = b - a;
    let l = length(ab);
    let u = select(vec2<f32>(1.0, 0.0), ab / max(l, 1e-6), l > 1e-6);
    let n = vec2<f32>(-u.y, u.x);
    var c = array<vec2<f32>, 6>(vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0));
    let k = c[vi];
    let along = select(a - u * r, b + u * r, k.x > 0.0);
    let xz = along + n * (k.y * r);
    var o: ShadowOut;
    o.pos = cam.view_proj * vec4<f32>(xz.x, 0.002, xz.y, 1.0);
    o.xz = xz;
    o.a = s.a;
    o.p = s.p;
    return o;
}

@fragment
fn fs_shadow(i: ShadowOut) -> @location(0) vec4<f32> {
    let a = i.a.xy;
    let b = i.a.zw;
    let ab = b - a;
    let t = clamp(dot(i.xz - a, ab) / max(dot(ab, ab), 1e-8), 0.0, 1.0);
    let d = distance(i.xz, a + t * ab);
    let alpha = i.p.y * (1.0 - smoothstep(i.p.x * 0.3, i.p.x + i.p.z, d));
    return vec4<f32>(0.0, 0.0, 0.0, alpha);
}

// ---------- body: instanced cylinders and spheres ----------
struct BodyIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    @location(6) color: vec4<f32>,
};

struct BodyOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
};

@vertex
fn vs_body(v: BodyIn) -> BodyOut {
    let m = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    let world = m * vec4<f32>(v.position, 1.0);
    // Columns are orthogonal with per-axis scale: the inverse transpose divides by scale^2.
    let c0 = v.m0.xyz;
    let c1 = v.m1.xyz;
    let c2 = v.m2.xyz;
    let n = c0 * (v.normal.x / max(dot(c0, c0), 1e-12)) + c1 * (v.normal.y / max(dot(c1, c1), 1e-12)) + c2 * (v.normal.z / max(dot(c2, c2), 1e-12));
    var o: BodyOut;
    o.pos = cam.view_proj * world;
    o.world = world.xyz;
    o.normal = normalize(n);
    o.color = v.color;
    return o;
}

@fragment
fn fs_body(i: BodyOut) -> @location(0) vec4<f32> {
    let n = normalize(i.normal);
    let l = normalize(-cam.light.xyz);
    let v = normalize(cam.eye.xyz - i.world);
    let h = normalize(l + v);
    let key = max(dot(n, l), 0.0);
    let fill = max(dot(n, normalize(vec3<f32>(0.6, 0.3, 0.7))), 0.0) * 0.25;
    // Hemisphere ambient: sky above, warm floor bounce below.
    let hemi = mix(vec3<f32>(0.071, 0.061, 0.052), vec3<f32>(0.173, 0.218, 0.301), n.y * 0.5 + 0.5) * 1.6;
    let spec = pow(max(dot(n, h), 0.0), 48.0) * 0.35;
    let rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * 0.35;
    // Ambient occlusion near the floor (contact darkening).
    let ao = mix(0.55, 1.0, smoothstep(0.0, 0.35, i.world.y));
    var c = i.color.rgb * (hemi * ao + vec3<f32>(1.0, 0.97, 0.92) * key * 0.85 + fill) + vec3<f32>(spec) + vec3<f32>(rim) * 0.6;
    // Distance fog for depth.
    let d = distance(cam.eye.xyz, i.world);
    c = mix(c, cam.sky_horizon.rgb, smoothstep(cam.light.w * 0.6, cam.light.w, d) * 0.6);
    return vec4<f32>(encode(c), 1.0);
}

// ---------- FXAA: one post pass over the finished frame (cheaper than MSAA on a CPU rasterizer) ----------
@group(0) @binding(0) var post_src: texture_2d<f32>;
@group(0) @binding(1) var post_sampler: sampler;

struct PostOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_post(@builtin(vertex_index) i: u32) -> PostOut {
    var p = array<vec2<f32>, 3>(vec2<f32>(-1.0, -1.0), vec2<f32>(3.0, -1.0), vec2<f32>(-1.0, 3.0));
    var o: PostOut;
    o.pos = vec4<f32>(p[i], 0.0, 1.0);
    o.uv = vec2<f32>(p[i].x * 0.5 + 0.5, 0.5 - p[i].y * 0.5);
    return o;
}

fn luma(c: vec3<f32>) -> f32 {
    return dot(c, vec3<f32>(0.299, 0.587, 0.114));
}

fn tap(uv: vec2<f32>) -> vec3<f32> {
    return textureSampleLevel(post_src, post_sampler, uv, 0.0).rgb;
}

fn load(p: vec2<i32>, size: vec2<i32>) -> vec3<f32> {
    return textureLoad(post_src, clamp(p, vec2<i32>(0, 0), size - vec2<i32>(1, 1)), 0).rgb;
}

@fragment
fn fs_fxaa(i: PostOut) -> @location(0) vec4<f32> {
    let size = vec2<i32>(textureDimensions(post_src));
    let px = 1.0 / vec2<f32>(size);
    let uv = i.uv;
    // The edge test reads texels directly (cheap on a CPU rasterizer); only pixels on an edge
    // pay for the filtered taps below.
    let p = vec2<i32>(i.pos.xy);
    let m = load(p, size);
    let l_nw = luma(load(p + vec2<i32>(-1, -1), size));
    let l_ne = luma(load(p + vec2<i32>(1, -1), size));
    let l_sw = luma(load(p + vec2<i32>(-1, 1), size));
    let l_se = luma(load(p + vec2<i32>(1, 1), size));
    let l_m = luma(m);
    let l_min = min(l_m, min(min(l_nw, l_ne), min(l_sw, l_se)));
    let l_max = max(l_m, max(max(l_nw, l_ne), max(l_sw, l_se)));
    // Flat regions (most of the frame) keep their colour.
    if (l_max - l_min < max(0.0312, l_max * 0.125)) {
        return vec4<f32>(m, 1.0);
    }
    var dir = vec2<f32>(-((l_nw + l_ne) - (l_sw + l_se)), (l_nw + l_sw) - (l_ne + l_se));
    let reduce = max((l_nw + l_ne + l_sw + l_se) * (0.25 / 8.0), 1.0 / 128.0);
    let rcp = 1.0 / (min(abs(dir.x), abs(dir.y)) + reduce);
    dir = clamp(dir * rcp, vec2<f32>(-8.0, -8.0), vec2<f32>(8.0, 8.0)) * px;
    let a = 0.5 * (tap(uv + dir * (1.0 / 3.0 - 0.5)) + tap(uv + dir * (2.0 / 3.0 - 0.5)));
    let b = a * 0.5 + 0.25 * (tap(uv - dir * 0.5) + tap(uv + dir * 0.5));
    let l_b = luma(b);
    let c = select(b, a, l_b < l_min || l_b > l_max);
    return vec4<f32>(c, 1.0);
}
