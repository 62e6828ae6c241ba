// The operator's picture of the world: the head camera's RGB-D frame turned into a
// coloured surface on the GPU. `cs_classify` decides, once per frame, which triangles of
// the depth mesh over the pixel centres survive (cut where depth jumps or is missing)
// and which pixels need a skirt (on a cut or the image border), writing two index
// buffers in pixel order (dropped triangles are degenerate, so the draw order and hence
// the picture is deterministic); `vs_mesh` then shades each pixel's vertex once per use
// of the vertex cache, not six times, and `vs_skirt` covers the full footprint of every
// skirt pixel so silhouettes keep their true extent; `vs_points` is the naive one-pixel
// point cloud, for comparison. Pixel (i, j) has its
// centre at (i + 0.5, j + 0.5); camera frame optical (x right, y down, z forward).

struct View {
    clip_from_world: mat4x4<f32>,
    view_from_world: mat4x4<f32>,
    light_dir_world: vec4<f32>,
    params: vec4<f32>,
    screen: vec4<f32>,
};

struct Cloud {
    world_from_camera: mat4x4<f32>,
    // fx, fy, cx, cy in pixels.
    intrinsics: vec4<f32>,
    // x: width, y: height (pixels), z: relative depth jump that cuts the mesh, w: the
    // grid stride (pixels between the samples drawn).
    size: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var<uniform> cloud: Cloud;
@group(1) @binding(1) var colour_tex: texture_2d<f32>;
@group(1) @binding(2) var depth_tex: texture_2d<f32>;
// Written by `cs_classify`, read as index buffers by the draws.
@group(2) @binding(0) var<storage, read_write> mesh_indices: array<u32>;
@group(2) @binding(1) var<storage, read_write> skirt_indices: array<u32>;

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec3<f32>,
};

fn depth_at(p: vec2<i32>) -> f32 {
    return textureLoad(depth_tex, p, 0).r;
}

// World point of a camera-image position (pixels) at a depth (m).
fn unproject(uv: vec2<f32>, depth_m: f32) -> vec4<f32> {
    let k = cloud.intrinsics;
    let x = (uv.x - k.z) / k.x * depth_m;
    let y = (uv.y - k.w) / k.y * depth_m;
    return cloud.world_from_camera * vec4<f32>(x, y, depth_m, 1.0);
}

// Two depths belong to one surface when both are returns and they differ by less
// than the cut fraction of the nearer one.
fn connected(a: f32, b: f32) -> bool {
    return a > 0.0 && b > 0.0 && abs(a - b) <= cloud.size.z * min(a, b);
}

fn culled() -> VertexOut {
    var out: VertexOut;
    // Outside the clip volume: the whole primitive is discarded.
    out.clip = vec4<f32>(2.0, 2.0, 2.0, 1.0);
    out.colour = vec3<f32>(0.0);
    return out;
}

fn emit(p: vec2<i32>, uv: vec2<f32>, depth_m: f32) -> VertexOut {
    var out: VertexOut;
    out.clip = view.clip_from_world * unproject(uv, depth_m);
    out.colour = textureLoad(colour_tex, p, 0).rgb;
    return out;
}

// The cloud is drawn from a grid of samples `stride` pixels apart (1: every pixel; 2 on
// slow rasterisers); sample (gx, gy) is pixel (gx, gy) * stride and stands for the
// stride x stride block of pixels it starts.
fn stride() -> u32 {
    return max(u32(cloud.size.w), 1u);
}

fn grid_size() -> vec2<u32> {
    let s = stride();
    return (vec2<u32>(u32(cloud.size.x), u32(cloud.size.y)) + vec2<u32>(s - 1u)) / s;
}

fn sample_depth(g: vec2<i32>) -> f32 {
    return depth_at(g * i32(stride()));
}

// Whether grid sample `g` (with a return at depth `d`) borders a cut or the image.
fn on_boundary(g: vec2<i32>, d: f32) -> bool {
    let n = vec2<i32>(grid_size());
    if g.x == 0 || g.y == 0 || g.x == n.x - 1 || g.y == n.y - 1 {
        return true;
    }
    for (var dy = -1; dy <= 1; dy++) {
        for (var dx = -1; dx <= 1; dx++) {
            if !connected(d, sample_depth(g + vec2<i32>(dx, dy))) {
                return true;
            }
        }
    }
    return false;
}

fn write_triangle(base: u32, a: vec2<i32>, b: vec2<i32>, c: vec2<i32>, n: i32) {
    let da = sample_depth(a);
    let db = sample_depth(b);
    let dc = sample_depth(c);
    if connected(da, db) && connected(db, dc) && connected(da, dc) {
        mesh_indices[base] = u32(a.y * n + a.x);
        mesh_indices[base + 1u] = u32(b.y * n + b.x);
        mesh_indices[base + 2u] = u32(c.y * n + c.x);
    } else {
        mesh_indices[base] = 0u;
        mesh_indices[base + 1u] = 0u;
        mesh_indices[base + 2u] = 0u;
    }
}

// One invocation per grid sample: the two triangles of the quad whose top-left it is,
// and its skirt. Index layout: quad q's triangles at 6q (over the grid minus its last
// row and column), sample i's skirt at 6i, referring to skirt vertices 4i + corner.
@compute @workgroup_size(64)
fn cs_classify(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = grid_size();
    let i = gid.x;
    if i >= n.x * n.y {
        return;
    }
    let g = vec2<i32>(i32(i % n.x), i32(i / n.x));
    let nx = i32(n.x);
    if u32(g.x) < n.x - 1u && u32(g.y) < n.y - 1u {
        let q = u32(g.y) * (n.x - 1u) + u32(g.x);
        write_triangle(6u * q, g, g + vec2<i32>(1, 0), g + vec2<i32>(0, 1), nx);
        write_triangle(6u * q + 3u, g + vec2<i32>(1, 0), g + vec2<i32>(1, 1), g + vec2<i32>(0, 1), nx);
    }
    let d = sample_depth(g);
    let s = 6u * i;
    if d > 0.0 && on_boundary(g, d) {
        skirt_indices[s] = 4u * i;
        skirt_indices[s + 1u] = 4u * i + 1u;
        skirt_indices[s + 2u] = 4u * i + 2u;
        skirt_indices[s + 3u] = 4u * i + 1u;
        skirt_indices[s + 4u] = 4u * i + 3u;
        skirt_indices[s + 5u] = 4u * i + 2u;
    } else {
        for (var k = 0u; k < 6u; k++) {
            skirt_indices[s + k] = 0u;
        }
    }
}

// The mesh's vertex of grid sample `vi` (indexed by `mesh_indices`), at the centre of
// its block.
@vertex
fn vs_mesh(@builtin(vertex_index) vi: u32) -> VertexOut {
    let n = grid_size();
    let st = i32(stride());
    let p = vec2<i32>(i32(vi % n.x), i32(vi / n.x)) * st;
    let d = depth_at(p);
    if d <= 0.0 {
        return culled();
    }
    return emit(p, vec2<f32>(p) + vec2<f32>(0.5 * f32(st)), d);
}

// Corner `vi % 4` of the block of grid sample `vi / 4` (indexed by `skirt_indices`).
@vertex
fn vs_skirt(@builtin(vertex_index) vi: u32) -> VertexOut {
    let n = grid_size();
    let st = i32(stride());
    let sample = vi / 4u;
    let corner = vi % 4u;
    let p = vec2<i32>(i32(sample % n.x), i32(sample / n.x)) * st;
    let d = depth_at(p);
    if d <= 0.0 {
        return culled();
    }
    let offset = vec2<f32>(f32(corner & 1u), f32(corner >> 1u)) * f32(st);
    return emit(p, vec2<f32>(p) + offset, d);
}

// One point per pixel centre (one output pixel each): the naive cloud.
@vertex
fn vs_points(@builtin(vertex_index) vi: u32) -> VertexOut {
    let w = i32(cloud.size.x);
    let p = vec2<i32>(i32(vi) % w, i32(vi) / w);
    let d = depth_at(p);
    if d <= 0.0 {
        return culled();
    }
    return emit(p, vec2<f32>(p) + vec2<f32>(0.5), d);
}

@fragment
fn fs_cloud(in: VertexOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.colour, 1.0);
}
