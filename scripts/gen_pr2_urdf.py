#!/usr/bin/env python3
"""Writes assets/pr2_like.urdf: a PR2-like robot built from the published kinematics
of the PR2 (pr2_description): joint origins, axes and limits are the PR2's; geometry is
simple primitives; masses are the PR2's link masses (rounded), inertias those of the
primitive with that mass. Run it again after changing a fact here; the URDF is checked in.

    python3 scripts/gen_pr2_urdf.py > assets/pr2_like.urdf
"""
import math

TORSO_LIFT = 0.15  # vril freezes the torso lift here (PR2 range 0..0.33 m); see README


def box_inertia(m, x, y, z):
    return (m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12)


def cyl_x_inertia(m, r, length):
    # cylinder whose axis is the link's x axis
    ixx = m * r * r / 2
    iyy = m * (3 * r * r + length * length) / 12
    return (ixx, iyy, iyy)


def f(v):
    return " ".join(f"{x:.6g}" for x in v)


def inertial(m, com, inertia):
    ixx, iyy, izz = inertia
    return (f'    <inertial><origin xyz="{f(com)}" rpy="0 0 0"/><mass value="{m}"/>'
            f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>')


def box_link(name, m, size, xyz, rgba="0.8 0.8 0.8 1"):
    x, y, z = size
    geo = f'<geometry><box size="{f(size)}"/></geometry>'
    return (f'  <link name="{name}">\n{inertial(m, xyz, box_inertia(m, x, y, z))}\n'
            f'    <visual><origin xyz="{f(xyz)}" rpy="0 0 0"/>{geo}<material name="{name}_mat"><color rgba="{rgba}"/></material></visual>\n'
            f'    <collision><origin xyz="{f(xyz)}" rpy="0 0 0"/>{geo}</collision>\n  </link>')


def cyl_x_link(name, m, r, length, x0, rgba="0.8 0.8 0.8 1"):
    # cylinder along the link x axis from x0 to x0 + length (URDF cylinders run along z,
    # so the shape is turned by pitch = pi/2)
    cx = x0 + length / 2
    geo = f'<geometry><cylinder radius="{r}" length="{length}"/></geometry>'
    org = f'<origin xyz="{cx:.6g} 0 0" rpy="0 {math.pi / 2:.9f} 0"/>'
    return (f'  <link name="{name}">\n{inertial(m, (cx, 0, 0), cyl_x_inertia(m, r, length))}\n'
            f'    <visual>{org}{geo}<material name="{name}_mat"><color rgba="{rgba}"/></material></visual>\n'
            f'    <collision>{org}{geo}</collision>\n  </link>')


def sphere_link(name, m, r, rgba="0.3 0.3 0.3 1"):
    i = 2 * m * r * r / 5
    geo = f'<geometry><sphere radius="{r}"/></geometry>'
    return (f'  <link name="{name}">\n{inertial(m, (0, 0, 0), (i, i, i))}\n'
            f'    <visual>{geo}<material name="{name}_mat"><color rgba="{rgba}"/></material></visual>\n'
            f'    <collision>{geo}</collision>\n  </link>')


def joint(name, kind, parent, child, xyz, axis=None, lo=None, hi=None, effort=None, vel=None, rpy=(0, 0, 0)):
    s = f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/><child link="{child}"/>\n'
    s += f'    <origin xyz="{f(xyz)}" rpy="{f(rpy)}"/>\n'
    if axis is not None:
        s += f'    <axis xyz="{f(axis)}"/>\n'
    if effort is not None:
        lim = f'effort="{effort}" velocity="{vel}"'
        if lo is not None:
            lim = f'lower="{lo}" upper="{hi}" ' + lim
        s += f'    <limit {lim}/>\n'
    return s + '  </joint>'


def arm(side):
    # side: 'r' (y = -0.188) or 'l' (y = +0.188, limits mirrored)
    s = -1 if side == "r" else 1
    p = side + "_"
    pan_lim = (-2.2854, 0.7146) if side == "r" else (-0.7146, 2.2854)
    roll_lim = (-3.9, 0.8) if side == "r" else (-0.8, 3.9)
    grey, dark, light = "0.75 0.75 0.78 1", "0.25 0.25 0.28 1", "0.9 0.9 0.92 1"
    out = [
        box_link(p + "shoulder_pan_link", 25.8, (0.22, 0.2, 0.3), (0.0, 0, -0.07), dark),
        joint(p + "shoulder_pan_joint", "revolute", "torso_lift_link", p + "shoulder_pan_link",
              (0, s * 0.188, 0), (0, 0, 1), *pan_lim, 30, 2.088),
        sphere_link(p + "shoulder_lift_link", 2.75, 0.08, dark),
        joint(p + "shoulder_lift_joint", "revolute", p + "shoulder_pan_link", p + "shoulder_lift_link",
              (0.1, 0, 0), (0, 1, 0), -0.5236, 1.3963, 30, 2.082),
        cyl_x_link(p + "upper_arm_roll_link", 6.0, 0.055, 0.28, 0.06, grey),
        joint(p + "upper_arm_roll_joint", "revolute", p + "shoulder_lift_link", p + "upper_arm_roll_link",
              (0, 0, 0), (1, 0, 0), *roll_lim, 30, 3.27),
        sphere_link(p + "elbow_flex_link", 1.9, 0.05, dark),
        joint(p + "elbow_flex_joint", "revolute", p + "upper_arm_roll_link", p + "elbow_flex_link",
              (0.4, 0, 0), (0, 1, 0), -2.3213, 0.0, 30, 3.3),
        cyl_x_link(p + "forearm_roll_link", 2.7, 0.045, 0.2, 0.06, grey),
        joint(p + "forearm_roll_joint", "continuous", p + "elbow_flex_link", p + "forearm_roll_link",
              (0, 0, 0), (1, 0, 0), None, None, 30, 3.6),
        sphere_link(p + "wrist_flex_link", 0.61, 0.035, dark),
        joint(p + "wrist_flex_joint", "revolute", p + "forearm_roll_link", p + "wrist_flex_link",
              (0.321, 0, 0), (0, 1, 0), -2.18, 0.0, 10, 3.078),
        # wrist roll link carries the palm (r_gripper_palm_link is fixed to it on the PR2)
        box_link(p + "wrist_roll_link", 0.7, (0.08, 0.09, 0.05), (0.06, 0, 0), light),
        joint(p + "wrist_roll_joint", "continuous", p + "wrist_flex_link", p + "wrist_roll_link",
              (0, 0, 0), (1, 0, 0), None, None, 10, 3.6),
        # parallel gripper: two fingers sliding along the palm's y axis; joint value =
        # half the gap between the pads' inner faces (gap 0..0.09 m). The 8 cm pads end
        # 1.5 cm beyond the tool point, 0.18 m from the wrist roll axis; the palm ends 8 cm
        # behind the tool point, so a 6 cm object fits with its centre on the tool point.
        box_link(p + "gripper_l_finger_link", 0.2, (0.08, 0.012, 0.035), (0.155, 0.006, 0), dark),
        joint(p + "gripper_l_finger_joint", "prismatic", p + "wrist_roll_link", p + "gripper_l_finger_link",
              (0, 0, 0), (0, 1, 0), 0.0, 0.045, 60, 0.2),
        box_link(p + "gripper_r_finger_link", 0.2, (0.08, 0.012, 0.035), (0.155, -0.006, 0), dark),
        joint(p + "gripper_r_finger_joint", "prismatic", p + "wrist_roll_link", p + "gripper_r_finger_link",
              (0, 0, 0), (0, -1, 0), 0.0, 0.045, 60, 0.2),
        f'  <link name="{p}gripper_tool_frame"/>',
        joint(p + "gripper_tool_joint", "fixed", p + "wrist_roll_link", p + "gripper_tool_frame", (0.18, 0, 0)),
    ]
    return out


def main():
    parts = ['<?xml version="1.0"?>',
             '<!-- Generated by scripts/gen_pr2_urdf.py: a PR2-like robot from the PR2\'s published',
             '     kinematics (pr2_description). Edit the generator, not this file. -->',
             '<robot name="pr2_like">',
             '  <link name="base_footprint"/>',
             box_link("base_link", 100.0, (0.66, 0.66, 0.3), (0, 0, 0.15), "0.2 0.2 0.22 1"),
             joint("base_footprint_joint", "fixed", "base_footprint", "base_link", (0, 0, 0)),
             box_link("torso_lift_link", 36.0, (0.3, 0.3, 0.7), (-0.05, 0, -0.2), "0.55 0.55 0.6 1"),
             '  <!-- the PR2 torso lift is prismatic 0..0.33 m; vril freezes it at the value in',
             f'       RobotConfig::torso_lift (default {TORSO_LIFT} m), so the torso sits at 0.79 + lift -->',
             joint("torso_lift_joint", "prismatic", "base_link", "torso_lift_link",
                   (-0.05, 0, 0.79), (0, 0, 1), 0.0, 0.33, 10000, 0.013),
             ]
    parts += arm("r")
    parts += arm("l")
    parts += [
        box_link("head_pan_link", 2.0, (0.12, 0.12, 0.08), (0, 0, 0.04), "0.3 0.3 0.32 1"),
        joint("head_pan_joint", "revolute", "torso_lift_link", "head_pan_link",
              (-0.01707, 0, 0.38145), (0, 0, 1), -3.007, 3.007, 6, 6),
        box_link("head_tilt_link", 1.5, (0.16, 0.28, 0.12), (0.02, 0, 0.03), "0.3 0.3 0.32 1"),
        joint("head_tilt_joint", "revolute", "head_pan_link", "head_tilt_link",
              (0.068, 0, 0), (0, 1, 0), -0.471, 1.396, 5, 5),
        '  <!-- RGB-D camera modelled on the Primesense Carmine 1.09, mounted where the PR2\'s',
        '       head Kinect sits: 0.29 m above and 0.15 m behind the tilt axis, looking along x -->',
        '  <link name="head_camera_link"/>',
        joint("head_camera_joint", "fixed", "head_tilt_link", "head_camera_link", (-0.15, 0, 0.29)),
        '  <link name="head_camera_optical_frame"/>',
        joint("head_camera_optical_joint", "fixed", "head_camera_link", "head_camera_optical_frame",
              (0, 0, 0), rpy=(-math.pi / 2, 0, -math.pi / 2)),
        '</robot>',
    ]
    print("\n".join(parts))


if __name__ == "__main__":
    main()
