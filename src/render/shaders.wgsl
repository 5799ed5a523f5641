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
    // Alpha 0: no geometry here (see render::post::fxaa).
    return vec4<f32>(encode(mix(cam.sky_horizon.rgb, cam.sky_top.rgb, t)), 0.0);
}

// ---------- floor ----------
// The floor is most of every frame, so its fragment shader is kept short: grid coordinates come
// interpolated from the vertices, and one reciprocal of the screen footprint serves all four
// line tests (a CPU rasterizer pays for every operation here on most pixels).
struct FloorOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) world: vec3<f32>,
    // World x and z in grid cells.
    @location(1) cells: vec2<f32>,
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
    o.cells = w.xz / cam.floor.x;
    return o;
}

// Coverage of grid lines (half-width `half_w`, in cells) by distance to the nearest line,
// antialiased over 1.5 times the screen-space footprint; `rcp` is 1 / (1.5 footprint).
fn grid_lines(cells: vec2<f32>, rcp: vec2<f32>, half_w: f32) -> f32 {
    let g = abs(fract(cells + 0.5) - 0.5);
    let cover = clamp((half_w - g) * rcp + 1.0, vec2<f32>(0.0), vec2<f32>(1.0));
    return max(cover.x, cover.y);
}

@fragment
fn fs_floor(i: FloorOut) -> @location(0) vec4<f32> {
    let inv_spacing = 1.0 / cam.floor.x;
    let rcp = 1.0 / (max(fwidth(i.cells), vec2<f32>(1e-4 * inv_spacing)) * 1.5);
    // Minor lines every cell (6 mm half-width), major lines every 4 cells (12 mm).
    let minor = grid_lines(i.cells, rcp, 0.006 * inv_spacing);
    let major = grid_lines(i.cells * 0.25, rcp * 4.0, 0.012 * 0.25 * inv_spacing);
    // A faint checkerboard of 4 x 4 cells: two half-period tests instead of integer maths.
    let half = fract(i.cells * 0.125) < vec2<f32>(0.5);
    let checker = select(0.0, 1.0, half.x == half.y);
    var base = mix(vec3<f32>(0.604, 0.604, 0.571), vec3<f32>(0.539, 0.539, 0.508), checker);
    base = mix(base, vec3<f32>(0.262, 0.272, 0.283), minor * 0.55);
    base = mix(base, vec3<f32>(0.147, 0.154, 0.175), major * 0.75);
    // Light falloff away from the dancers (a spotlight on the stage), then fade into the sky.
    let d = distance(i.world.xz, cam.eye.xz);
    let fade = smoothstep(cam.floor.y, cam.floor.z, d);
    let lit = base * (1.0 - 0.25 * smoothstep(2.0, cam.floor.y, d));
    // Alpha 0: the floor's lines are filtered here already; FXAA leaves them alone.
    return vec4<f32>(encode(mix(lit, cam.sky_horizon.rgb, fade)), 0.0);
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
