//! Unit meshes every shape is drawn from (box, sphere, cylinder and cone along y), and
//! the instance records that place, scale and colour them.

use bytemuck::{Pod, Zeroable};
use nalgebra::{Isometry3, Vector3};

/// A mesh vertex in the shape frame.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Vertex {
    /// Position.
    pub position: [f32; 3],
    /// Outward unit normal.
    pub normal: [f32; 3],
}

/// One drawn shape: rigid `world_from_shape` by columns, a scale applied first in the
/// shape frame, and a linear RGBA colour.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Instance {
    /// `world_from_shape` columns.
    pub world_from_shape: [[f32; 4]; 4],
    /// xyz scale, w unused.
    pub scale: [f32; 4],
    /// Linear RGBA.
    pub colour: [f32; 4],
}

impl Instance {
    /// An instance of a unit mesh.
    pub fn new(world_from_shape: &Isometry3<f64>, scale: Vector3<f64>, colour: [f32; 4]) -> Self {
        let m = world_from_shape.to_homogeneous().cast::<f32>();
        let c = |j: usize| [m[(0, j)], m[(1, j)], m[(2, j)], m[(3, j)]];
        Self {
            world_from_shape: [c(0), c(1), c(2), c(3)],
            scale: [scale.x as f32, scale.y as f32, scale.z as f32, 1.0],
            colour,
        }
    }
}

/// The unit meshes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum UnitMesh {
    /// Cube `[-1, 1]^3`: scale by half extents.
    Box,
    /// Unit sphere: scale by the radius.
    Sphere,
    /// Cylinder of radius 1 along y from -1 to 1: scale by (r, half height, r).
    Cylinder,
    /// Cone along y, base radius 1 at y = -1, apex at y = 1.
    Cone,
}

impl UnitMesh {
    /// Every unit mesh, in draw order.
    pub const ALL: [Self; 4] = [Self::Box, Self::Sphere, Self::Cylinder, Self::Cone];
}

/// Where a unit mesh lies in the shared vertex and index buffers.
#[derive(Clone, Copy, Debug)]
pub struct MeshRange {
    /// First index.
    pub first_index: u32,
    /// Index count.
    pub index_count: u32,
    /// Added to every index.
    pub base_vertex: i32,
}

/// All unit meshes in one vertex and one index list.
pub struct MeshSet {
    /// Vertices.
    pub vertices: Vec<Vertex>,
    /// Triangle indices (counter-clockwise seen from outside).
    pub indices: Vec<u32>,
    /// Ranges, in [`UnitMesh::ALL`] order.
    pub ranges: [MeshRange; 4],
}

const SEGMENTS: u32 = 32;
const RINGS: u32 = 16;

fn push(mesh: &mut (Vec<Vertex>, Vec<u32>), p: [f32; 3], n: [f32; 3]) -> u32 {
    mesh.0.push(Vertex {
        position: p,
        normal: n,
    });
    (mesh.0.len() - 1) as u32
}

fn cube() -> (Vec<Vertex>, Vec<u32>) {
    let mut m = (Vec::new(), Vec::new());
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let mut n = [0.0; 3];
            n[axis] = sign;
            let u_axis = (axis + 1) % 3;
            let v_axis = (axis + 2) % 3;
            let mut corner = |a: f32, b: f32| {
                let mut p = [0.0; 3];
                p[axis] = sign;
                p[u_axis] = a;
                p[v_axis] = b;
                push(&mut m, p, n)
            };
            let i = [
                corner(-1.0, -1.0),
                corner(1.0, -1.0),
                corner(1.0, 1.0),
                corner(-1.0, 1.0),
            ];
            // u x v = +axis: counter-clockwise seen from outside on the + face.
            if sign > 0.0 {
                m.1.extend_from_slice(&[i[0], i[1], i[2], i[0], i[2], i[3]]);
            } else {
                m.1.extend_from_slice(&[i[0], i[2], i[1], i[0], i[3], i[2]]);
            }
        }
    }
    m
}

fn sphere() -> (Vec<Vertex>, Vec<u32>) {
    let mut m = (Vec::new(), Vec::new());
    for r in 0..=RINGS {
        let theta = std::f32::consts::PI * r as f32 / RINGS as f32;
        for s in 0..=SEGMENTS {
            let phi = std::f32::consts::TAU * s as f32 / SEGMENTS as f32;
            let p = [
                theta.sin() * phi.cos(),
                theta.cos(),
                -theta.sin() * phi.sin(),
            ];
            push(&mut m, p, p);
        }
    }
    let row = SEGMENTS + 1;
    for r in 0..RINGS {
        for s in 0..SEGMENTS {
            let a = r * row + s;
            let b = a + row;
            m.1.extend_from_slice(&[a, b, a + 1, a + 1, b, b + 1]);
        }
    }
    m
}

/// Side and caps of a y-axis solid with radius 1 at y = -1 and `top_radius` at y = 1.
fn solid_of_revolution(top_radius: f32) -> (Vec<Vertex>, Vec<u32>) {
    let mut m = (Vec::new(), Vec::new());
    // Side normal tilts up by the slope of the side.
    let slope = (1.0 - top_radius) / 2.0;
    let ny = slope / (1.0 + slope * slope).sqrt();
    let nr = 1.0 / (1.0 + slope * slope).sqrt();
    let start = m.0.len() as u32;
    for s in 0..=SEGMENTS {
        let phi = std::f32::consts::TAU * s as f32 / SEGMENTS as f32;
        let (c, sn) = (phi.cos(), -phi.sin());
        let n = [nr * c, ny, nr * sn];
        push(&mut m, [c, -1.0, sn], n);
        push(&mut m, [top_radius * c, 1.0, top_radius * sn], n);
    }
    for s in 0..SEGMENTS {
        let a = start + 2 * s;
        m.1.extend_from_slice(&[a, a + 2, a + 1, a + 1, a + 2, a + 3]);
    }
    for (y, r, ny) in [(-1.0f32, 1.0f32, -1.0f32), (1.0, top_radius, 1.0)] {
        if r <= 0.0 {
            continue;
        }
        let centre = push(&mut m, [0.0, y, 0.0], [0.0, ny, 0.0]);
        let first = m.0.len() as u32;
        for s in 0..=SEGMENTS {
            let phi = std::f32::consts::TAU * s as f32 / SEGMENTS as f32;
            push(&mut m, [r * phi.cos(), y, -r * phi.sin()], [0.0, ny, 0.0]);
        }
        for s in 0..SEGMENTS {
            let (a, b) = (first + s, first + s + 1);
            if ny > 0.0 {
                m.1.extend_from_slice(&[centre, a, b]);
            } else {
                m.1.extend_from_slice(&[centre, b, a]);
            }
        }
    }
    m
}

impl MeshSet {
    /// Builds every unit mesh.
    pub fn new() -> Self {
        let mut vertices = Vec::new();
        let mut indices = Vec::new();
        let mut ranges = [MeshRange {
            first_index: 0,
            index_count: 0,
            base_vertex: 0,
        }; 4];
        for (slot, kind) in UnitMesh::ALL.iter().enumerate() {
            let (v, i) = match kind {
                UnitMesh::Box => cube(),
                UnitMesh::Sphere => sphere(),
                UnitMesh::Cylinder => solid_of_revolution(1.0),
                UnitMesh::Cone => solid_of_revolution(0.0),
            };
            ranges[slot] = MeshRange {
                first_index: indices.len() as u32,
                index_count: i.len() as u32,
                base_vertex: vertices.len() as i32,
            };
            vertices.extend(v);
            indices.extend(i);
        }
        Self {
            vertices,
            indices,
            ranges,
        }
    }
}

/// Appends the vertices (world frame, per-vertex normals) and triangles of a cloth
/// grid to `vertices` / `indices`.
pub fn cloth_mesh(
    cloth: &vril_sim::scene::ClothMesh,
    vertices: &mut Vec<Vertex>,
    indices: &mut Vec<u32>,
) {
    let (rows, cols) = (cloth.rows, cloth.cols);
    if rows < 2 || cols < 2 || cloth.positions.len() < rows * cols {
        return;
    }
    let base = vertices.len() as u32;
    let p = |r: usize, c: usize| Vector3::from(cloth.positions[r * cols + c]);
    for r in 0..rows {
        for c in 0..cols {
            let dx = p(r, (c + 1).min(cols - 1)) - p(r, c.saturating_sub(1));
            let dy = p((r + 1).min(rows - 1), c) - p(r.saturating_sub(1), c);
            let n = dx.cross(&dy);
            let n = if n.norm() > 1e-12 {
                n.normalize()
            } else {
                Vector3::z()
            };
            vertices.push(Vertex {
                position: cloth.positions[r * cols + c],
                normal: n.into(),
            });
        }
    }
    for r in 0..rows - 1 {
        for c in 0..cols - 1 {
            let a = base + (r * cols + c) as u32;
            let b = a + cols as u32;
            indices.extend_from_slice(&[a, a + 1, b, a + 1, b + 1, b]);
        }
    }
}
