//! Draws the world as plain data ([`Scene`]) for the renderer.

use nalgebra::Isometry3;
use rapier3d::prelude::*;

use super::World;
use crate::convert::{colour_of, from_rapier};
use crate::kinematics::Arm;
use crate::scene::{GripperOverlay, ObjectId, Part, Scene, SceneShape, ShapeKind};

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
            head_camera: self.head_camera(),
            grippers,
            markers: self.markers().to_vec(),
            cloths: self.cloth_meshes(),
        }
    }
}
