//! Objects more than one task uses.

use nalgebra::Isometry3;

use crate::scene::ShapeKind;
use crate::world::{BodyKind, ObjectId, ObjectPart, World};

/// Handle half extents of the toy hammer (x along the handle).
const HAMMER_HANDLE_HALF: [f32; 3] = [0.11, 0.0125, 0.0125];
/// Where the head's centre sits along the handle (m).
const HAMMER_HEAD_X: f64 = 0.11;
/// The head's half length along the hammer's z (its striking face at +z, the claws at -z).
const HAMMER_HEAD_HALF_LENGTH: f32 = 0.045;
const HAMMER_MASS_KG: f64 = 0.15;
const HAMMER_FRICTION: f64 = 0.9;

/// Adds the toy hammer at `pose`: a wooden handle along its x axis, a steel head across
/// it along z at the handle's +x end, and at the head's -z end two split claws pointing
/// forward (+x) with a 9 mm slot between them, the part that grips a nail's shank.
pub(super) fn hammer(world: &mut World, pose: &Isometry3<f64>) -> ObjectId {
    let wood = [0.9, 0.75, 0.35, 1.0];
    let steel = [0.35, 0.35, 0.4, 1.0];
    let claw = |y: f64| {
        ObjectPart::new(
            ShapeKind::Box {
                half_extents: [0.025, 0.003, 0.004],
            },
            Isometry3::translation(
                HAMMER_HEAD_X + 0.016 + 0.025,
                y,
                -f64::from(HAMMER_HEAD_HALF_LENGTH),
            ),
            steel,
        )
    };
    world.add_object(
        "hammer",
        BodyKind::Dynamic,
        pose,
        &[
            ObjectPart::at_origin(
                ShapeKind::Box {
                    half_extents: HAMMER_HANDLE_HALF,
                },
                wood,
            ),
            ObjectPart::new(
                ShapeKind::Box {
                    half_extents: [0.016, 0.016, HAMMER_HEAD_HALF_LENGTH],
                },
                Isometry3::translation(HAMMER_HEAD_X, 0.0, 0.0),
                steel,
            ),
            claw(0.0075),
            claw(-0.0075),
        ],
        HAMMER_MASS_KG,
        HAMMER_FRICTION,
    )
}
