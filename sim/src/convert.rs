//! Conversions at the boundary between vril's f64 nalgebra maths and rapier's f32
//! glam types, and the colour code vril stores in a collider's `user_data`.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

/// Converts a base-frame f64 pose to rapier's f32 pose.
pub fn to_rapier(p: &Isometry3<f64>) -> Pose {
    let t = p.translation.vector;
    let q = p.rotation.quaternion().coords;
    Pose::from_parts(
        Vec3::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.x as f32, q.y as f32, q.z as f32, q.w as f32).normalize(),
    )
}

/// Converts rapier's f32 pose to an f64 pose.
pub fn from_rapier(p: &Pose) -> Isometry3<f64> {
    let t = p.translation;
    let q = p.rotation;
    Isometry3::from_parts(
        Translation3::new(f64::from(t.x), f64::from(t.y), f64::from(t.z)),
        UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
            f64::from(q.w),
            f64::from(q.x),
            f64::from(q.y),
            f64::from(q.z),
        )),
    )
}

/// Converts an f64 vector to rapier's f32 one.
pub fn vec3(v: &Vector3<f64>) -> Vec3 {
    Vec3::new(v.x as f32, v.y as f32, v.z as f32)
}

/// Converts rapier's f32 vector to an f64 one.
pub fn vector3(v: Vec3) -> Vector3<f64> {
    Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))
}

/// Packs a colour into a collider's `user_data` (RGBA8 in the low 32 bits, bit 32 set
/// to mark it as a colour).
pub fn colour_user_data(c: [f32; 4]) -> u128 {
    let b = c.map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u128);
    (1 << 32) | (b[0] << 24) | (b[1] << 16) | (b[2] << 8) | b[3]
}

pub(crate) fn colour_of(user_data: u128) -> [f32; 4] {
    if user_data & (1 << 32) == 0 {
        return [0.7, 0.7, 0.7, 1.0];
    }
    let byte = |s: u32| ((user_data >> s) & 0xff) as f32 / 255.0;
    [byte(24), byte(16), byte(8), byte(0)]
}
