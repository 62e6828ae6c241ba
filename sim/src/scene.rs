//! The scene as plain data: every shape with its world pose and colour, the head camera,
//! the grippers and their targets, placement markers and cloths. This is all the renderer
//! sees of the simulation; it never touches physics.

use nalgebra::Isometry3;

use crate::camera::HeadCamera;
use crate::kinematics::Arm;

/// Index of an object in the world.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct ObjectId(pub usize);

impl From<usize> for ObjectId {
    fn from(i: usize) -> Self {
        Self(i)
    }
}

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
