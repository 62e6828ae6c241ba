// The operator's picture of the world: the head camera's RGB-D frame turned into a
// coloured surface on the GPU. `vs_mesh` draws a depth mesh over the pixel centres with
// triangles cut where depth jumps (or is missing); `vs_skirt` covers the full footprint
// of every pixel on a cut or image border so silhouettes keep their true extent;
// `vs_points` is the naive one-pixel point cloud, for comparison. Pixel (i, j) has its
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
    // x: width, y: height (pixels), z: relative depth jump that cuts the mesh, w: unused.
    size: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var<uniform> cloud: Cloud;
@group(1) @binding(1) var colour_tex: texture_2d<f32>;
@group(1) @binding(2) var depth_tex: texture_2d<f32>;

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

// Two triangles per quad of neighbouring pixel centres, six vertices per quad.
@vertex
fn vs_mesh(@builtin(vertex_index) vi: u32) -> VertexOut {
    let w = u32(cloud.size.x);
    let quad = vi / 6u;
    let corner = vi % 6u;
    let q = vec2<i32>(i32(quad % (w - 1u)), i32(quad / (w - 1u)));
    var tri = array<vec2<i32>, 3>(vec2<i32>(0, 0), vec2<i32>(1, 0), vec2<i32>(0, 1));
    if corner >= 3u {
        tri = array<vec2<i32>, 3>(vec2<i32>(1, 0), vec2<i32>(1, 1), vec2<i32>(0, 1));
    }
    let d0 = depth_at(q + tri[0]);
    let d1 = depth_at(q + tri[1]);
    let d2 = depth_at(q + tri[2]);
    if !(connected(d0, d1) && connected(d1, d2) && connected(d0, d2)) {
        return culled();
    }
    let p = q + tri[corner % 3u];
    let d = depth_at(p);
    return emit(p, vec2<f32>(p) + vec2<f32>(0.5), d);
}

// A quad over the whole footprint of each pixel on a cut or on the image border.
@vertex
fn vs_skirt(@builtin(vertex_index) vi: u32) -> VertexOut {
    let w = i32(cloud.size.x);
    let h = i32(cloud.size.y);
    let pixel = i32(vi / 6u);
    let corner = vi % 6u;
    let p = vec2<i32>(pixel % w, pixel / w);
    let d = depth_at(p);
    if d <= 0.0 {
        return culled();
    }
    var boundary = p.x == 0 || p.y == 0 || p.x == w - 1 || p.y == h - 1;
    if !boundary {
        for (var dy = -1; dy <= 1; dy++) {
            for (var dx = -1; dx <= 1; dx++) {
                if !connected(d, depth_at(p + vec2<i32>(dx, dy))) {
                    boundary = true;
                }
            }
        }
    }
    if !boundary {
        return culled();
    }
    var offsets = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(0.0, 1.0),
        vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0), vec2<f32>(0.0, 1.0),
    );
    return emit(p, vec2<f32>(p) + offsets[corner], d);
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
