//! The cloud's mesh built on the CPU: what `cs_classify` (shaders/cloud.wgsl) writes,
//! index for index, for an adapter that is itself the CPU. Lavapipe runs a compute
//! dispatch on the thread that submits it, one workgroup after another, and there the
//! classification of a 256x192 frame took longer than drawing its mesh; this loop does
//! the same work in a fraction of the time and leaves the rasteriser's threads free.
//! Both are tested against each other (render's snapshot tests).

use nalgebra::{Matrix4, Vector4};

use crate::operator::DEPTH_CUT_FRACTION;
use crate::target::RgbdFrame;

/// Mirrors `FLAT_DEPTH_STEP` and `FLAT_COLOUR_STEP` in cloud.wgsl.
const FLAT_DEPTH_STEP: f32 = 0.000064 / 32.0;
const FLAT_COLOUR_STEP: f32 = 0.5 / 255.0 / 32.0;

/// The classified mesh of one camera frame at one stride: the three buffers
/// `cs_classify` writes, ready to upload.
#[derive(Clone, Debug, Default)]
pub(crate) struct CloudMesh {
    /// Six per quad of the grid (its two triangles, or its share of a flat block's fan;
    /// zeros where dropped).
    pub mesh_indices: Vec<u32>,
    /// Six per grid sample (its skirt's two triangles, or zeros).
    pub skirt_indices: Vec<u32>,
    /// Four words per grid sample: world x, y, z (f32 bits) and RGBA8 sRGB colour
    /// (alpha 255 where the sample has a return).
    pub vertices: Vec<u32>,
}

/// The grid of samples `stride` camera pixels apart over a frame: each sample's depth and
/// (1, r, g, b) / depth (`tile_q` in cloud.wgsl), gathered once.
struct Grid {
    stride: usize,
    n: (usize, usize),
    depth: Vec<f32>,
    q: Vec<[f32; 4]>,
}

impl Grid {
    fn new(frame: &RgbdFrame, stride: usize) -> Self {
        let (w, h) = (frame.width as usize, frame.height as usize);
        let n = (w.div_ceil(stride), h.div_ceil(stride));
        let mut depth = Vec::with_capacity(n.0 * n.1);
        let mut q = Vec::with_capacity(n.0 * n.1);
        for gy in 0..n.1 {
            for gx in 0..n.0 {
                let p = gy * stride * w + gx * stride;
                let d = frame.depth_m[p];
                depth.push(d);
                q.push(if d > 0.0 {
                    let c = |k: usize| f32::from(frame.rgb[3 * p + k]) / 255.0;
                    [1.0 / d, c(0) / d, c(1) / d, c(2) / d]
                } else {
                    [0.0; 4]
                });
            }
        }
        Self {
            stride,
            n,
            depth,
            q,
        }
    }

    fn at(&self, x: usize, y: usize) -> usize {
        y * self.n.0 + x
    }

    /// Depth of a sample; 0 (no return) off the grid.
    fn depth(&self, x: isize, y: isize) -> f32 {
        if x < 0 || y < 0 || x as usize >= self.n.0 || y as usize >= self.n.1 {
            return 0.0;
        }
        self.depth[self.at(x as usize, y as usize)]
    }

    fn connected(&self, a: f32, b: f32) -> bool {
        a > 0.0 && b > 0.0 && (a - b).abs() <= DEPTH_CUT_FRACTION * self.stride as f32 * a.min(b)
    }
}

/// Whether second difference `d`, at a sample where the quantity is `q`, is small
/// enough for a flat block (`affine` in cloud.wgsl).
fn affine(d: [f32; 4], q: [f32; 4]) -> bool {
    d[0].abs() <= FLAT_DEPTH_STEP * q[0]
        && d[1..].iter().all(|c| c.abs() <= FLAT_COLOUR_STEP * q[0])
}

fn sub(a: [f32; 4], b: [f32; 4]) -> [f32; 4] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3]]
}

fn add(a: [f32; 4], b: [f32; 4]) -> [f32; 4] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]]
}

/// The checks a flat block is made of (`quad_not_flat` and `check_difference` in cloud.wgsl), each
/// made once: per quad, its triangles exist and the mixed second difference is small;
/// per sample, the second differences along x and along y are small (or cannot be taken:
/// a missing return fails the quads instead).
struct FlatChecks {
    quad: Vec<bool>,
    along_x: Vec<bool>,
    along_y: Vec<bool>,
    quads: (usize, usize),
}

impl FlatChecks {
    fn new(grid: &Grid) -> Self {
        let n = grid.n;
        let quads = (n.0.saturating_sub(1), n.1.saturating_sub(1));
        let mut quad = Vec::with_capacity(quads.0 * quads.1);
        for y in 0..quads.1 {
            for x in 0..quads.0 {
                let (i, j) = (grid.at(x, y), grid.at(x, y + 1));
                let (a, b, c, d) = (
                    grid.depth[i],
                    grid.depth[i + 1],
                    grid.depth[j],
                    grid.depth[j + 1],
                );
                let triangles = grid.connected(a, b)
                    && grid.connected(a, c)
                    && grid.connected(b, c)
                    && grid.connected(b, d)
                    && grid.connected(c, d);
                // In cloud.wgsl's order of operations, so both round alike.
                let q = grid.q[i];
                let mixed = add(sub(sub(q, grid.q[i + 1]), grid.q[j]), grid.q[j + 1]);
                quad.push(triangles && affine(mixed, q));
            }
        }
        let second = |i: usize, before: usize, after: usize| {
            let (q, b, a) = (grid.q[i], grid.q[before], grid.q[after]);
            q[0] <= 0.0
                || b[0] <= 0.0
                || a[0] <= 0.0
                || affine(add(sub(b, q.map(|c| 2.0 * c)), a), q)
        };
        let mut along_x = vec![true; n.0 * n.1];
        let mut along_y = vec![true; n.0 * n.1];
        for y in 0..n.1 {
            for x in 0..n.0 {
                let i = grid.at(x, y);
                if x > 0 && x + 1 < n.0 {
                    along_x[i] = second(i, i - 1, i + 1);
                }
                if y > 0 && y + 1 < n.1 {
                    along_y[i] = second(i, i - n.0, i + n.0);
                }
            }
        }
        Self {
            quad,
            along_x,
            along_y,
            quads,
        }
    }

    /// Whether the block of `size` x `size` quads with top-left sample `(ox, oy)` is flat.
    fn flat(&self, n: (usize, usize), ox: usize, oy: usize, size: usize) -> bool {
        (oy..oy + size).all(|y| {
            self.quad[y * self.quads.0 + ox..y * self.quads.0 + ox + size]
                .iter()
                .all(|&ok| ok)
        }) && (oy..=oy + size).all(|y| (ox + 1..ox + size).all(|x| self.along_x[y * n.0 + x]))
            && (oy + 1..oy + size).all(|y| (ox..=ox + size).all(|x| self.along_y[y * n.0 + x]))
    }
}

/// Border sample `m` (0 .. 4 size) of a block of `size` quads a side, from its top-left
/// corner (`fan_border` in cloud.wgsl).
fn fan_border(m: usize, size: usize) -> (usize, usize) {
    match m / size {
        0 => (m, 0),
        1 => (size, m - size),
        2 => (3 * size - m, size),
        _ => (0, 4 * size - m),
    }
}

/// Classifies `frame` at `stride` with flat blocks up to `largest_flat_block` quads a
/// side, into `out` (its buffers reused). `world_from_camera` places the vertices.
pub(crate) fn classify(
    frame: &RgbdFrame,
    intrinsics: &vril_sim::CameraIntrinsics,
    world_from_camera: &Matrix4<f32>,
    stride: u32,
    largest_flat_block: u32,
    out: &mut CloudMesh,
) {
    let stride = stride.max(1) as usize;
    let grid = Grid::new(frame, stride);
    let n = grid.n;
    let index = |x: usize, y: usize| (y * n.0 + x) as u32;
    // Only where a block may merge (with none allowed, the loop below checks nothing).
    let checks = (largest_flat_block >= 2).then(|| FlatChecks::new(&grid));

    // Flat blocks, largest first; a quad takes the largest flat block holding it.
    let quads = (n.0.saturating_sub(1), n.1.saturating_sub(1));
    let mut block_of = vec![1u8; quads.0 * quads.1];
    for size in [8usize, 4, 2] {
        if size > largest_flat_block as usize {
            continue;
        }
        for oy in (0..quads.1).step_by(size) {
            for ox in (0..quads.0).step_by(size) {
                if ox + size >= n.0 || oy + size >= n.1 {
                    continue;
                }
                if block_of[oy * quads.0 + ox] != 1 {
                    continue;
                }
                if checks.as_ref().is_some_and(|c| c.flat(n, ox, oy, size)) {
                    for y in oy..oy + size {
                        for x in ox..ox + size {
                            block_of[y * quads.0 + x] = size as u8;
                        }
                    }
                }
            }
        }
    }

    out.mesh_indices.clear();
    out.mesh_indices.resize(quads.0 * quads.1 * 6, 0);
    for y in 0..quads.1 {
        for x in 0..quads.0 {
            let q = y * quads.0 + x;
            let t = &mut out.mesh_indices[6 * q..6 * q + 6];
            let size = block_of[q] as usize;
            if size == 1 {
                let d = |x: usize, y: usize| grid.depth(x as isize, y as isize);
                let tri = |a: (usize, usize), b: (usize, usize), c: (usize, usize)| {
                    let (da, db, dc) = (d(a.0, a.1), d(b.0, b.1), d(c.0, c.1));
                    if grid.connected(da, db) && grid.connected(db, dc) && grid.connected(da, dc) {
                        [index(a.0, a.1), index(b.0, b.1), index(c.0, c.1)]
                    } else {
                        [0; 3]
                    }
                };
                t[..3].copy_from_slice(&tri((x, y), (x + 1, y), (x, y + 1)));
                t[3..].copy_from_slice(&tri((x + 1, y), (x + 1, y + 1), (x, y + 1)));
            } else {
                // The block's fan from its centre over its border samples, two
                // triangles in each of its first 2 size quads (`cs_classify`'s layout).
                let (ox, oy) = (x - x % size, y - y % size);
                let k = (y - oy) * size + (x - ox);
                let centre = index(ox + size / 2, oy + size / 2);
                for (half, f) in [2 * k, 2 * k + 1].into_iter().enumerate() {
                    if f < 4 * size {
                        let (ax, ay) = fan_border(f, size);
                        let (bx, by) = fan_border((f + 1) % (4 * size), size);
                        t[3 * half..3 * half + 3].copy_from_slice(&[
                            centre,
                            index(ox + ax, oy + ay),
                            index(ox + bx, oy + by),
                        ]);
                    }
                }
            }
        }
    }

    out.skirt_indices.clear();
    out.skirt_indices.resize(n.0 * n.1 * 6, 0);
    out.vertices.clear();
    out.vertices.resize(n.0 * n.1 * 4, 0);
    let k = intrinsics;
    let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
    for gy in 0..n.1 {
        for gx in 0..n.0 {
            let i = gy * n.0 + gx;
            let d = grid.depth(gx as isize, gy as isize);
            let (px, py) = ((gx * stride) as f32 + 0.5, (gy * stride) as f32 + 0.5);
            let world =
                world_from_camera * Vector4::new((px - cx) / fx * d, (py - cy) / fy * d, d, 1.0);
            let p = 3 * (gy * stride * frame.width as usize + gx * stride);
            let [r, g, b] = [frame.rgb[p], frame.rgb[p + 1], frame.rgb[p + 2]];
            let alpha: u32 = if d > 0.0 { 255 } else { 0 };
            out.vertices[4 * i..4 * i + 4].copy_from_slice(&[
                world.x.to_bits(),
                world.y.to_bits(),
                world.z.to_bits(),
                u32::from(r) | u32::from(g) << 8 | u32::from(b) << 16 | alpha << 24,
            ]);
            let edge = gx == 0 || gy == 0 || gx == n.0 - 1 || gy == n.1 - 1;
            // Off the edge every sample has a skirt; inside, the 3 x 3 neighbours are on
            // the grid.
            let cut = || {
                [
                    i - n.0 - 1,
                    i - n.0,
                    i - n.0 + 1,
                    i - 1,
                    i + 1,
                    i + n.0 - 1,
                    i + n.0,
                    i + n.0 + 1,
                ]
                .iter()
                .any(|&j| !grid.connected(d, grid.depth[j]))
            };
            if d > 0.0 && (edge || cut()) {
                let v = 4 * i as u32;
                out.skirt_indices[6 * i..6 * i + 6].copy_from_slice(&[
                    v,
                    v + 1,
                    v + 2,
                    v + 1,
                    v + 3,
                    v + 2,
                ]);
            }
        }
    }
}
