// The operator's picture of the world: the head camera's RGB-D frame turned into a
// coloured surface on the GPU. `cs_classify` decides, once per camera frame, which
// triangles of the depth mesh over the pixel centres survive (cut where depth jumps or
// is missing) and which pixels need a skirt (on a cut or the image border), writing two
// index buffers in pixel order (dropped triangles are degenerate, so the draw order and
// hence the picture is deterministic) and the mesh's vertices (world point and colour);
// `vs_mesh` then only projects a vertex, once per use of the vertex cache, not six
// times, and `vs_skirt` covers the full footprint of
// every skirt pixel so silhouettes keep their true extent; `vs_points` is the naive
// one-pixel point cloud, for comparison. Pixel (i, j) has its centre at (i + 0.5,
// j + 0.5); camera frame optical (x right, y down, z forward).

struct Cloud {
    world_from_camera: mat4x4<f32>,
    // fx, fy, cx, cy in pixels.
    intrinsics: vec4<f32>,
    // x: width, y: height (pixels), z: relative depth jump that cuts the mesh, w: the
    // grid stride (pixels between the samples drawn).
    size: vec4<f32>,
    // x: the largest flat block drawn as one fan, in quads a side (1: none; 2, 4
    // or 8).
    merge: vec4<f32>,
};

@group(1) @binding(0) var<uniform> cloud: Cloud;
// The camera's colour as stored: sRGB-encoded values (a UNORM view, no decoding).
@group(1) @binding(1) var colour_tex: texture_2d<f32>;
@group(1) @binding(2) var depth_tex: texture_2d<f32>;
// Written by `cs_classify`, read as index buffers by the draws.
@group(2) @binding(0) var<storage, read_write> mesh_indices: array<u32>;
@group(2) @binding(1) var<storage, read_write> skirt_indices: array<u32>;
// Also written by `cs_classify`, read as the mesh draw's vertex buffer: per grid sample
// 16 bytes, its world point (x, y, z as f32) and its colour as the camera stored it
// (sRGB RGBA8, alpha 255 where the sample has a return, else 0).
@group(2) @binding(2) var<storage, read_write> mesh_vertices: array<u32>;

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
// than the cut fraction of the nearer one per pixel between them (samples `stride`
// pixels apart on a slanted surface differ `stride` times as much).
fn connected(a: f32, b: f32) -> bool {
    return a > 0.0 && b > 0.0 && abs(a - b) <= cloud.size.z * f32(stride()) * min(a, b);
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
    out.colour = target_from_srgb(textureLoad(colour_tex, p, 0).rgb);
    return out;
}

// The cloud is drawn from a grid of samples `stride` pixels apart (1: every pixel; 2 on
// slow rasterisers); sample (gx, gy) stands for the stride x stride block of pixels
// starting at (gx, gy) * stride.
fn stride() -> u32 {
    return max(u32(cloud.size.w), 1u);
}

fn grid_size() -> vec2<u32> {
    let s = stride();
    return (vec2<u32>(u32(cloud.size.x), u32(cloud.size.y)) + vec2<u32>(s - 1u)) / s;
}

// The pixel that stands for grid sample `g`: the first of its block. (Taking the
// block's nearest return instead, to keep thin foreground, measured no better on the
// hole metric and cost a third more per frame.)
fn block_pixel(g: vec2<i32>) -> vec2<i32> {
    return g * i32(stride());
}

fn sample_depth(g: vec2<i32>) -> f32 {
    return depth_at(block_pixel(g));
}

// `cs_classify` works on 8 x 8 samples per workgroup with their depths, and a one-sample
// halo, loaded once into workgroup memory: each depth is read from the texture about
// 1.6 times instead of 16 (a software rasteriser's texel fetch is the pass's cost).
const TILE: i32 = 8;
const HALO: i32 = 10;
var<workgroup> tile: array<f32, 100>;
// Per sample (1, r, g, b) / depth, with the colour as the camera stored it (sRGB): over a
// plane of one colour gradient each is an affine function of the image position (what
// a perspective-correct rasteriser interpolates), so its second differences vanish.
// Zero where there is no return.
var<workgroup> tile_q: array<vec4<f32>, 100>;
// Whether each flat block of the tile is still flat: the 16 blocks of 2 x 2 quads
// (row-major), then the 4 of 4 x 4, then the one of 8 x 8. Every invocation clears the
// blocks its own checks fail (an AND: the order they run in does not matter).
var<workgroup> flat: array<atomic<u32>, 21>;

fn tile_depth(l: vec2<i32>) -> f32 {
    return tile[(l.y + 1) * HALO + (l.x + 1)];
}

fn tile_at(l: vec2<i32>) -> vec4<f32> {
    return tile_q[(l.y + 1) * HALO + (l.x + 1)];
}

// A block of quads is flat when every quad's triangles exist and (1, r, g, b) / depth is
// one affine function over its samples. It is then drawn as a fan of 4 size triangles
// from its centre sample to its border samples, where it had 2 size^2 (an 8 x 8 block:
// 32 for 128); every border sample stays a vertex, so neighbours meet it without a
// T-junction. Each second difference may stray FLAT_DEPTH_STEP (relative to 1 / depth)
// and FLAT_COLOUR_STEP (sRGB, times depth); over an 8 x 8 block that keeps every sample
// within 32 steps of the fan's plane: 0.0064 % of its depth (0.06 mm at 1 m) and half a
// level of colour. That is one plane of one colour, within rounding: a colour gradient,
// which an sRGB target would interpolate in linear space, does not merge. On a software
// rasteriser the triangle count is most of the view's cost.
const FLAT_DEPTH_STEP: f32 = 0.000064 / 32.0;
const FLAT_COLOUR_STEP: f32 = 0.5 / 255.0 / 32.0;

fn flat_slot(size: i32, block: vec2<i32>) -> u32 {
    if size == 2 {
        return u32(block.y * 4 + block.x);
    }
    if size == 4 {
        return u32(16 + block.y * 2 + block.x);
    }
    return 20u;
}

fn not_flat(size: i32, block: vec2<i32>) {
    atomicAnd(&flat[flat_slot(size, block)], 0u);
}

// Whether second difference `d` of the quantity, at a sample where it is `q`, is small
// enough for a flat block.
fn affine(d: vec4<f32>, q: vec4<f32>) -> bool {
    return abs(d.x) <= FLAT_DEPTH_STEP * q.x && all(abs(d.yzw) <= vec3<f32>(FLAT_COLOUR_STEP * q.x));
}

// The quad with top-left sample `l` (tile position 0..7) cannot be in a flat block.
fn quad_not_flat(l: vec2<i32>) {
    for (var size = 2; size <= 8; size *= 2) {
        not_flat(size, l / size);
    }
}

// The second difference across sample `p` along `along` (x or y) fails: the blocks in
// which `p` is not on an edge across that direction cannot be flat. `p` may be on the
// tile's far edge (position 8), the near edge of no block of the tile.
fn difference_not_flat(p: vec2<i32>, along: vec2<i32>) {
    let across = vec2<i32>(1, 1) - along;
    let a = dot(p, along);
    let c = dot(p, across);
    for (var size = 2; size <= 8; size *= 2) {
        if a % size != 0 {
            if c < 8 {
                not_flat(size, along * (a / size) + across * (c / size));
            }
            if c % size == 0 && c > 0 {
                not_flat(size, along * (a / size) + across * (c / size - 1));
            }
        }
    }
}

// Checks the second difference across `p` along `along`; the samples' returns are the
// quads' checks.
fn check_difference(p: vec2<i32>, along: vec2<i32>) {
    let q = tile_at(p);
    let before = tile_at(p - along);
    let after = tile_at(p + along);
    if q.x > 0.0 && before.x > 0.0 && after.x > 0.0 && !affine(before - 2.0 * q + after, q) {
        difference_not_flat(p, along);
    }
}

// Border sample `m` (0 .. 4 size) of a block of `size` quads a side, from its top-left
// corner: along the top, down the right side, back along the bottom, up the left side.
fn fan_border(m: i32, size: i32) -> vec2<i32> {
    if m < size {
        return vec2<i32>(m, 0);
    }
    if m < 2 * size {
        return vec2<i32>(size, m - size);
    }
    if m < 3 * size {
        return vec2<i32>(3 * size - m, size);
    }
    return vec2<i32>(0, 4 * size - m);
}

fn mesh_index(g: vec2<i32>, n: i32) -> u32 {
    return u32(g.y * n + g.x);
}

fn write_triangle(base: u32, la: vec2<i32>, lb: vec2<i32>, lc: vec2<i32>, ga: vec2<i32>, gb: vec2<i32>, gc: vec2<i32>, n: i32) {
    let da = tile_depth(la);
    let db = tile_depth(lb);
    let dc = tile_depth(lc);
    if connected(da, db) && connected(db, dc) && connected(da, dc) {
        mesh_indices[base] = u32(ga.y * n + ga.x);
        mesh_indices[base + 1u] = u32(gb.y * n + gb.x);
        mesh_indices[base + 2u] = u32(gc.y * n + gc.x);
    } else {
        mesh_indices[base] = 0u;
        mesh_indices[base + 1u] = 0u;
        mesh_indices[base + 2u] = 0u;
    }
}

// One invocation per grid sample: the two triangles of the quad whose top-left it is
// (or, in a flat block, its share of the block's fan), and its skirt. Index layout: quad q's triangles at 6q (over the grid
// minus its last row and column), sample i's skirt at 6i, referring to skirt vertices
// 4i + corner. Flat blocks are aligned to the tile, so the result does not depend on
// the order anything runs in.
@compute @workgroup_size(8, 8)
fn cs_classify(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(local_invocation_index) li: u32,
    @builtin(local_invocation_id) lid: vec3<u32>,
) {
    let n = vec2<i32>(grid_size());
    let origin = vec2<i32>(wg.xy) * TILE - vec2<i32>(1);
    for (var k = i32(li); k < HALO * HALO; k += TILE * TILE) {
        let g = origin + vec2<i32>(k % HALO, k / HALO);
        var d = 0.0;
        var q = vec4<f32>(0.0);
        if g.x >= 0 && g.y >= 0 && g.x < n.x && g.y < n.y {
            d = sample_depth(g);
            if d > 0.0 {
                q = vec4<f32>(1.0, textureLoad(colour_tex, block_pixel(g), 0).rgb) / d;
            }
        }
        tile[k] = d;
        tile_q[k] = q;
    }
    // Blocks up to the largest allowed start flat; the checks below clear them.
    let largest = u32(cloud.merge.x);
    if li < 21u {
        let size = select(select(2u, 4u, li >= 16u), 8u, li == 20u);
        atomicStore(&flat[li], select(0u, 1u, size <= largest));
    }
    workgroupBarrier();
    let l = vec2<i32>(lid.xy);
    let x = vec2<i32>(1, 0);
    let y = vec2<i32>(0, 1);
    // This invocation's quad (samples off the grid have no return, so a block reaching
    // past it is not flat) and the second differences across its sample, and across the
    // tile's far edge from the last row and column.
    let triangles = connected(tile_depth(l), tile_depth(l + x))
        && connected(tile_depth(l), tile_depth(l + y))
        && connected(tile_depth(l + x), tile_depth(l + y))
        && connected(tile_depth(l + x), tile_depth(l + x + y))
        && connected(tile_depth(l + y), tile_depth(l + x + y));
    if !triangles || !affine(tile_at(l) - tile_at(l + x) - tile_at(l + y) + tile_at(l + x + y), tile_at(l)) {
        quad_not_flat(l);
    }
    if l.x > 0 {
        check_difference(l, x);
        if l.y == TILE - 1 {
            check_difference(l + y, x);
        }
    }
    if l.y > 0 {
        check_difference(l, y);
        if l.x == TILE - 1 {
            check_difference(l + x, y);
        }
    }
    workgroupBarrier();
    let g = vec2<i32>(wg.xy) * TILE + l;
    if g.x >= n.x || g.y >= n.y {
        return;
    }
    let i = u32(g.y * n.x + g.x);
    if g.x < n.x - 1 && g.y < n.y - 1 {
        let q = u32(g.y * (n.x - 1) + g.x);
        // The largest flat block this quad is in.
        var size = 1;
        if atomicLoad(&flat[20]) != 0u {
            size = 8;
        } else if atomicLoad(&flat[flat_slot(4, l / 4)]) != 0u {
            size = 4;
        } else if atomicLoad(&flat[flat_slot(2, l / 2)]) != 0u {
            size = 2;
        }
        if size == 1 {
            write_triangle(6u * q, l, l + x, l + y, g, g + x, g + y, n.x);
            write_triangle(6u * q + 3u, l + x, l + x + y, l + y, g + x, g + x + y, g + y, n.x);
        } else {
            // The block is a fan from its centre sample over its 4 size border samples,
            // two triangles in each of its first 2 size quads (row-major), none in the
            // rest. Every border sample is a vertex, so a finer neighbour's edge meets
            // the block vertex to vertex: no T-junction, no crack.
            let within = l - (l / size) * size;
            let origin = g - within;
            let k = within.y * size + within.x;
            let centre = mesh_index(origin + vec2<i32>(size / 2), n.x);
            for (var t = 0; t < 2; t++) {
                let f = 2 * k + t;
                let base = 6u * q + 3u * u32(t);
                if f < 4 * size {
                    mesh_indices[base] = centre;
                    mesh_indices[base + 1u] = mesh_index(origin + fan_border(f, size), n.x);
                    mesh_indices[base + 2u] =
                        mesh_index(origin + fan_border((f + 1) % (4 * size), size), n.x);
                } else {
                    mesh_indices[base] = 0u;
                    mesh_indices[base + 1u] = 0u;
                    mesh_indices[base + 2u] = 0u;
                }
            }
        }
    }
    let d = tile_depth(l);
    // The sample's mesh vertex, once per camera frame here rather than once per use of
    // the vertex cache in every frame's draw (where a software rasteriser shades
    // vertices on one thread).
    let world = unproject(vec2<f32>(block_pixel(g)) + vec2<f32>(0.5), d);
    let srgb = textureLoad(colour_tex, block_pixel(g), 0).rgb;
    let v = 4u * i;
    mesh_vertices[v] = bitcast<u32>(world.x);
    mesh_vertices[v + 1u] = bitcast<u32>(world.y);
    mesh_vertices[v + 2u] = bitcast<u32>(world.z);
    mesh_vertices[v + 3u] = pack4x8unorm(vec4<f32>(srgb, select(0.0, 1.0, d > 0.0)));
    var boundary = g.x == 0 || g.y == 0 || g.x == n.x - 1 || g.y == n.y - 1;
    for (var dy = -1; dy <= 1; dy++) {
        for (var dx = -1; dx <= 1; dx++) {
            if !connected(d, tile_depth(l + vec2<i32>(dx, dy))) {
                boundary = true;
            }
        }
    }
    let s = 6u * i;
    if d > 0.0 && boundary {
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

// The mesh's vertex of a grid sample (indexed by `mesh_indices`), at the centre of the
// pixel that stands for it, as `cs_classify` wrote it.
struct MeshVertex {
    @location(0) world: vec3<f32>,
    // The camera's sRGB colour; alpha 0: no return.
    @location(1) srgb: vec4<f32>,
};

@vertex
fn vs_mesh(v: MeshVertex) -> VertexOut {
    if v.srgb.a < 0.5 {
        return culled();
    }
    var out: VertexOut;
    out.clip = view.clip_from_world * vec4<f32>(v.world, 1.0);
    out.colour = target_from_srgb(v.srgb.rgb);
    return out;
}

// Corner `vi % 4` of the block of grid sample `vi / 4` (indexed by `skirt_indices`).
@vertex
fn vs_skirt(@builtin(vertex_index) vi: u32) -> VertexOut {
    let n = grid_size();
    let st = i32(stride());
    let sample = vi / 4u;
    let corner = vi % 4u;
    let g = vec2<i32>(i32(sample % n.x), i32(sample / n.x));
    let p = block_pixel(g);
    let d = depth_at(p);
    if d <= 0.0 {
        return culled();
    }
    let c = vec2<i32>(i32(corner & 1u), i32(corner >> 1u));
    // The corner follows the surface: it takes the depth of the block's pixel in that
    // corner when that pixel is on the same surface (a fronto-parallel quad seen from
    // the side leaves slivers along slanted surfaces at coarse strides).
    let size = vec2<i32>(i32(cloud.size.x), i32(cloud.size.y));
    let q = min(g * st + c * (st - 1), size - vec2<i32>(1));
    let dq = depth_at(q);
    var dc = d;
    if connected(d, dq) {
        dc = dq;
    }
    return emit(p, vec2<f32>(g * st + c * st), dc);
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
