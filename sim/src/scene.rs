//! The scene as plain data: every shape with its world pose and colour, the head camera,
//! the grippers and their targets, placement markers and cloths. This is all the renderer
//! sees of the simulation; it never touches physics.

use nalgebra::Isometry3;
use rapier3d::prelude::*;

use crate::camera::HeadCamera;
use crate::kinematics::Arm;
use crate::robot::from_rapier;
use crate::world::{ObjectId, World};

/// A primitive shape in its own frame.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum ShapeKind {
    /// Box with half extents along x, y, z.
    Box {
        /// Half extents (m).
        half_extents: [f32; 3],
    },
    /// Sphere.
    Sphere {
        /// Radius (m).
        radius: f32,
    },
    /// Cylinder along the shape's **y** axis (parry's convention).
    Cylinder {
        /// Half of the length (m).
        half_height: f32,
        /// Radius (m).
        radius: f32,
    },
    /// Capsule along the shape's **y** axis: a cylinder of this half height with
    /// hemispherical caps.
    Capsule {
        /// Half of the cylinder part's length (m).
        half_height: f32,
        /// Radius (m).
        radius: f32,
    },
}

/// What a shape belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Part {
    /// A link of the robot.
    Robot,
    /// A world object (table and floor included).
    Object(ObjectId),
}

/// One shape to draw.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SceneShape {
    /// The primitive.
    pub kind: ShapeKind,
    /// Its pose in the world.
    pub world_from_shape: Isometry3<f64>,
    /// Linear RGBA colour.
    pub colour: [f32; 4],
    /// What it belongs to.
    pub part: Part,
}

/// A gripper and where it is asked to go (for the ghost and the intent arrow).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GripperOverlay {
    /// Which arm.
    pub arm: Arm,
    /// Measured tool frame in the world.
    pub world_from_tool: Isometry3<f64>,
    /// Commanded target in the world.
    pub world_from_target: Isometry3<f64>,
    /// Gripper commanded closed.
    pub closed: bool,
    /// Measured gap between the pads (m).
    pub gap_m: f64,
}

/// A translucent box where an object is to be placed.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Marker {
    /// What goes there.
    pub name: String,
    /// Pose of the marker's centre in the world.
    pub world_from_marker: Isometry3<f64>,
    /// Half extents (m).
    pub half_extents: [f32; 3],
    /// Linear RGBA colour (alpha < 1 for translucency).
    pub colour: [f32; 4],
}

/// A deforming cloth: a grid of points, row-major, to draw as a mesh.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ClothMesh {
    /// Points per row.
    pub cols: usize,
    /// Rows.
    pub rows: usize,
    /// World positions, `rows * cols`.
    pub positions: Vec<[f32; 3]>,
    /// Linear RGBA colour.
    pub colour: [f32; 4],
}

/// A snapshot of everything visible.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Scene {
    /// Physics tick of the snapshot.
    pub tick: u64,
    /// Rigid shapes (cloth particles excluded: see `cloths`).
    pub shapes: Vec<SceneShape>,
    /// The head camera.
    pub head_camera: HeadCamera,
    /// Both grippers.
    pub grippers: Vec<GripperOverlay>,
    /// Placement markers of the current task's initial state.
    pub markers: Vec<Marker>,
    /// Cloths.
    pub cloths: Vec<ClothMesh>,
}

/// Packs a colour into a collider's `user_data` (RGBA8 in the low 32 bits, bit 32 set
/// to mark it as a colour).
pub fn colour_user_data(c: [f32; 4]) -> u128 {
    let b = c.map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u128);
    (1 << 32) | (b[0] << 24) | (b[1] << 16) | (b[2] << 8) | b[3]
}

fn colour_of(user_data: u128) -> [f32; 4] {
    if user_data & (1 << 32) == 0 {
        return [0.7, 0.7, 0.7, 1.0];
    }
    let byte = |s: u32| ((user_data >> s) & 0xff) as f32 / 255.0;
    [byte(24), byte(16), byte(8), byte(0)]
}

fn shapes_of(
    shape: &dyn Shape,
    pose: &Pose,
    colour: [f32; 4],
    part: Part,
    out: &mut Vec<SceneShape>,
) {
    let kind = if let Some(c) = shape.as_cuboid() {
        Some(ShapeKind::Box {
            half_extents: [c.half_extents.x, c.half_extents.y, c.half_extents.z],
        })
    } else if let Some(b) = shape.as_ball() {
        Some(ShapeKind::Sphere { radius: b.radius })
    } else if let Some(c) = shape.as_cylinder() {
        Some(ShapeKind::Cylinder {
            half_height: c.half_height,
            radius: c.radius,
        })
    } else if let Some(c) = shape.as_capsule() {
        // parry capsules run between two points; vril builds them along y, centred.
        Some(ShapeKind::Capsule {
            half_height: c.half_height(),
            radius: c.radius,
        })
    } else if let Some(comp) = shape.as_compound() {
        for (sub_pose, sub) in comp.shapes() {
            shapes_of(sub.as_ref(), &(*pose * *sub_pose), colour, part, out);
        }
        None
    } else {
        None
    };
    if let Some(kind) = kind {
        out.push(SceneShape {
            kind,
            world_from_shape: from_rapier(pose),
            colour,
            part,
        });
    }
}

impl World {
    /// Everything visible now, as plain data.
    pub fn scene(&self) -> Scene {
        let physics = self.physics();
        let mut owner = std::collections::HashMap::new();
        for (i, o) in self.objects().iter().enumerate() {
            for c in &o.colliders {
                owner.insert(*c, ObjectId(i));
            }
        }
        let cloth_colliders = self.cloth_colliders();
        let mut shapes = Vec::new();
        for (handle, c) in physics.colliders.iter() {
            if cloth_colliders.contains(&handle) {
                continue;
            }
            let part = match owner.get(&handle) {
                Some(id) => Part::Object(*id),
                None => Part::Robot,
            };
            shapes_of(
                c.shape(),
                c.position(),
                colour_of(c.user_data),
                part,
                &mut shapes,
            );
        }
        let world_from_base = Isometry3::identity();
        let grippers = Arm::BOTH
            .iter()
            .map(|&arm| GripperOverlay {
                arm,
                world_from_tool: world_from_base * self.robot().tool_pose(arm),
                world_from_target: world_from_base * self.robot().target(arm),
                closed: self.robot().gripper_closed(arm),
                gap_m: self.robot().gripper_gap(arm),
            })
            .collect();
        Scene {
            tick: self.tick(),
            shapes,
            head_camera: self.robot().head_camera(physics),
            grippers,
            markers: self.markers().to_vec(),
            cloths: self.cloth_meshes(),
        }
    }
}
