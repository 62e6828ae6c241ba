//! A small URDF reader: the links (inertia, collision primitives, colour) and joints
//! (origin, axis, limits, effort) vril's robot needs, as plain data in SI units.
//!
//! Only what `assets/pr2_like.urdf` uses is supported: `box`, `cylinder` and `sphere`
//! geometry and `fixed`, `revolute`, `continuous` and `prismatic` joints. Anything else
//! is reported as an error naming the element, never ignored silently.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::SimError;

/// Collision or visual primitive of a link, in the link frame.
#[derive(Clone, Debug, PartialEq)]
pub enum Geometry {
    /// Box with full side lengths.
    Box {
        /// Side lengths along the shape's x, y, z.
        size: Vector3<f64>,
    },
    /// Cylinder along the shape's z axis.
    Cylinder {
        /// Radius in metres.
        radius: f64,
        /// Full length in metres.
        length: f64,
    },
    /// Sphere.
    Sphere {
        /// Radius in metres.
        radius: f64,
    },
}

/// A shape placed in its link's frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PlacedGeometry {
    /// Pose of the shape in the link frame.
    pub link_from_shape: Isometry3<f64>,
    /// The primitive.
    pub geometry: Geometry,
}

/// Mass properties of a link (inertia tensor diagonal in the link frame).
#[derive(Clone, Debug, PartialEq)]
pub struct Inertial {
    /// Mass in kg.
    pub mass: f64,
    /// Centre of mass in the link frame.
    pub center_of_mass: Vector3<f64>,
    /// Principal moments (ixx, iyy, izz) in kg m^2; products are not supported.
    pub principal_inertia: Vector3<f64>,
}

/// One URDF link.
#[derive(Clone, Debug, PartialEq)]
pub struct Link {
    /// Link name.
    pub name: String,
    /// Mass properties, if any (frames such as the tool frame have none).
    pub inertial: Option<Inertial>,
    /// Collision shapes.
    pub collisions: Vec<PlacedGeometry>,
    /// Visual shapes with their RGBA colour.
    pub visuals: Vec<(PlacedGeometry, [f32; 4])>,
}

/// Kind of a URDF joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum JointKind {
    /// Rigid connection.
    Fixed,
    /// Rotation about the axis, with limits.
    Revolute,
    /// Rotation about the axis, without limits.
    Continuous,
    /// Translation along the axis, with limits.
    Prismatic,
}

/// One URDF joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Joint name.
    pub name: String,
    /// Kind of motion.
    pub kind: JointKind,
    /// Parent link name.
    pub parent: String,
    /// Child link name.
    pub child: String,
    /// Pose of the joint frame (= child link frame at zero position) in the parent frame.
    pub parent_from_joint: Isometry3<f64>,
    /// Unit axis in the joint frame.
    pub axis: Vector3<f64>,
    /// Position limits (rad or m); `None` for continuous and fixed joints.
    pub limits: Option<(f64, f64)>,
    /// Effort limit (N m or N).
    pub effort: f64,
    /// Velocity limit (rad/s or m/s).
    pub velocity: f64,
}

/// A parsed robot description.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotDescription {
    /// Robot name.
    pub name: String,
    /// Links in file order.
    pub links: Vec<Link>,
    /// Joints in file order.
    pub joints: Vec<Joint>,
}

impl RobotDescription {
    /// Parses URDF text. `source` names the file in errors.
    pub fn parse(text: &str, source: &str) -> Result<Self, SimError> {
        let err = |msg: String| SimError::Urdf {
            file: source.to_owned(),
            msg,
        };
        let doc = roxmltree::Document::parse(text).map_err(|e| err(e.to_string()))?;
        let robot = doc.root_element();
        if robot.tag_name().name() != "robot" {
            return Err(err("root element is not <robot>".into()));
        }
        let mut links = Vec::new();
        let mut joints = Vec::new();
        for node in robot.children().filter(roxmltree::Node::is_element) {
            match node.tag_name().name() {
                "link" => links.push(parse_link(node).map_err(err)?),
                "joint" => joints.push(parse_joint(node).map_err(err)?),
                _ => {}
            }
        }
        let desc = Self {
            name: robot.attribute("name").unwrap_or("robot").to_owned(),
            links,
            joints,
        };
        for j in &desc.joints {
            for l in [&j.parent, &j.child] {
                if desc.link(l).is_none() {
                    return Err(err(format!("joint {} names unknown link {l}", j.name)));
                }
            }
        }
        Ok(desc)
    }

    /// The link called `name`.
    pub fn link(&self, name: &str) -> Option<&Link> {
        self.links.iter().find(|l| l.name == name)
    }

    /// The joint called `name`.
    pub fn joint(&self, name: &str) -> Option<&Joint> {
        self.joints.iter().find(|j| j.name == name)
    }

    /// The joint whose child is `link`.
    pub fn parent_joint(&self, link: &str) -> Option<&Joint> {
        self.joints.iter().find(|j| j.child == link)
    }

    /// Joints from `root` (exclusive) down to `tip` (inclusive), root first.
    pub fn chain(&self, root: &str, tip: &str) -> Result<Vec<&Joint>, SimError> {
        let mut out = Vec::new();
        let mut link = tip;
        while link != root {
            let j = self.parent_joint(link).ok_or_else(|| SimError::Urdf {
                file: self.name.clone(),
                msg: format!("no chain from {root} to {tip}"),
            })?;
            out.push(j);
            link = &j.parent;
        }
        out.reverse();
        Ok(out)
    }
}

fn num_list(s: &str, n: usize, what: &str) -> Result<Vec<f64>, String> {
    let v: Result<Vec<f64>, _> = s.split_whitespace().map(str::parse::<f64>).collect();
    match v {
        Ok(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v),
        _ => Err(format!("{what}: expected {n} finite numbers, got {s:?}")),
    }
}

fn attr_f64(node: roxmltree::Node, name: &str, default: Option<f64>) -> Result<f64, String> {
    match node.attribute(name) {
        Some(s) => s
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| {
                format!(
                    "<{}> attribute {name}={s:?} is not a number",
                    node.tag_name().name()
                )
            }),
        None => {
            default.ok_or_else(|| format!("<{}> lacks attribute {name}", node.tag_name().name()))
        }
    }
}

fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, tag: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children().find(|c| c.has_tag_name(tag))
}

fn parse_origin(node: roxmltree::Node) -> Result<Isometry3<f64>, String> {
    let Some(o) = child(node, "origin") else {
        return Ok(Isometry3::identity());
    };
    let xyz = num_list(o.attribute("xyz").unwrap_or("0 0 0"), 3, "origin xyz")?;
    let rpy = num_list(o.attribute("rpy").unwrap_or("0 0 0"), 3, "origin rpy")?;
    // URDF rpy: fixed-axis roll about x, then pitch about y, then yaw about z.
    let rot = UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
    Ok(Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        rot,
    ))
}

fn parse_geometry(node: roxmltree::Node) -> Result<PlacedGeometry, String> {
    let link_from_shape = parse_origin(node)?;
    let g = child(node, "geometry").ok_or("shape without <geometry>")?;
    let shape = g
        .children()
        .find(roxmltree::Node::is_element)
        .ok_or("empty <geometry>")?;
    let geometry = match shape.tag_name().name() {
        "box" => {
            let s = num_list(shape.attribute("size").unwrap_or(""), 3, "box size")?;
            Geometry::Box {
                size: Vector3::new(s[0], s[1], s[2]),
            }
        }
        "cylinder" => Geometry::Cylinder {
            radius: attr_f64(shape, "radius", None)?,
            length: attr_f64(shape, "length", None)?,
        },
        "sphere" => Geometry::Sphere {
            radius: attr_f64(shape, "radius", None)?,
        },
        other => return Err(format!("unsupported geometry <{other}>")),
    };
    Ok(PlacedGeometry {
        link_from_shape,
        geometry,
    })
}

fn parse_link(node: roxmltree::Node) -> Result<Link, String> {
    let name = node
        .attribute("name")
        .ok_or("<link> without name")?
        .to_owned();
    let ctx = |e: String| format!("link {name}: {e}");
    let inertial = match child(node, "inertial") {
        None => None,
        Some(i) => {
            let origin = parse_origin(i).map_err(ctx)?;
            let mass = attr_f64(
                child(i, "mass").ok_or_else(|| ctx("no <mass>".into()))?,
                "value",
                None,
            )
            .map_err(ctx)?;
            let t = child(i, "inertia").ok_or_else(|| ctx("no <inertia>".into()))?;
            let ixx = attr_f64(t, "ixx", None).map_err(ctx)?;
            let iyy = attr_f64(t, "iyy", None).map_err(ctx)?;
            let izz = attr_f64(t, "izz", None).map_err(ctx)?;
            for p in ["ixy", "ixz", "iyz"] {
                if attr_f64(t, p, Some(0.0)).map_err(ctx)? != 0.0 {
                    return Err(ctx(format!(
                        "non-zero product of inertia {p} is not supported"
                    )));
                }
            }
            if mass <= 0.0 {
                return Err(ctx(format!("mass {mass} must be positive")));
            }
            Some(Inertial {
                mass,
                center_of_mass: origin.translation.vector,
                principal_inertia: Vector3::new(ixx, iyy, izz),
            })
        }
    };
    let mut collisions = Vec::new();
    let mut visuals = Vec::new();
    for c in node.children().filter(roxmltree::Node::is_element) {
        match c.tag_name().name() {
            "collision" => collisions.push(parse_geometry(c).map_err(ctx)?),
            "visual" => {
                let g = parse_geometry(c).map_err(ctx)?;
                let rgba = child(c, "material")
                    .and_then(|m| child(m, "color"))
                    .and_then(|col| col.attribute("rgba"))
                    .map(|s| num_list(s, 4, "rgba"))
                    .transpose()
                    .map_err(ctx)?
                    .map_or([0.7, 0.7, 0.7, 1.0], |v| {
                        [v[0] as f32, v[1] as f32, v[2] as f32, v[3] as f32]
                    });
                visuals.push((g, rgba));
            }
            _ => {}
        }
    }
    Ok(Link {
        name,
        inertial,
        collisions,
        visuals,
    })
}

fn parse_joint(node: roxmltree::Node) -> Result<Joint, String> {
    let name = node
        .attribute("name")
        .ok_or("<joint> without name")?
        .to_owned();
    let ctx = |e: String| format!("joint {name}: {e}");
    let kind = match node.attribute("type") {
        Some("fixed") => JointKind::Fixed,
        Some("revolute") => JointKind::Revolute,
        Some("continuous") => JointKind::Continuous,
        Some("prismatic") => JointKind::Prismatic,
        other => return Err(ctx(format!("unsupported joint type {other:?}"))),
    };
    let link_attr = |tag: &str| -> Result<String, String> {
        child(node, tag)
            .and_then(|n| n.attribute("link"))
            .map(str::to_owned)
            .ok_or_else(|| ctx(format!("no <{tag} link=..>")))
    };
    let parent = link_attr("parent")?;
    let child_link = link_attr("child")?;
    let parent_from_joint = parse_origin(node).map_err(ctx)?;
    let axis = match child(node, "axis").and_then(|a| a.attribute("xyz")) {
        Some(s) => {
            let v = num_list(s, 3, "axis").map_err(ctx)?;
            let a = Vector3::new(v[0], v[1], v[2]);
            let n = a.norm();
            if n < 1e-9 {
                return Err(ctx("zero axis".into()));
            }
            a / n
        }
        None => Vector3::x(),
    };
    let lim = child(node, "limit");
    let (limits, effort, velocity) = match (kind, lim) {
        (JointKind::Fixed, _) => (None, 0.0, 0.0),
        (_, None) => return Err(ctx("movable joint without <limit>".into())),
        (k, Some(l)) => {
            let effort = attr_f64(l, "effort", None).map_err(ctx)?;
            let velocity = attr_f64(l, "velocity", None).map_err(ctx)?;
            let limits = if k == JointKind::Continuous {
                None
            } else {
                let lo = attr_f64(l, "lower", Some(0.0)).map_err(ctx)?;
                let hi = attr_f64(l, "upper", Some(0.0)).map_err(ctx)?;
                if lo > hi {
                    return Err(ctx(format!("lower limit {lo} above upper {hi}")));
                }
                Some((lo, hi))
            };
            (limits, effort, velocity)
        }
    };
    Ok(Joint {
        name,
        kind,
        parent,
        child: child_link,
        parent_from_joint,
        axis,
        limits,
        effort,
        velocity,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PR2_LIKE_URDF;

    #[test]
    fn the_shipped_description_has_the_pr2_joints() {
        let d = RobotDescription::parse(PR2_LIKE_URDF, "embedded").unwrap();
        let pan = d.joint("r_shoulder_pan_joint").unwrap();
        assert_eq!(pan.limits, Some((-2.2854, 0.7146)));
        assert!(
            (pan.parent_from_joint.translation.vector - Vector3::new(0.0, -0.188, 0.0)).norm()
                < 1e-12
        );
        let l_pan = d.joint("l_shoulder_pan_joint").unwrap();
        assert_eq!(l_pan.limits, Some((-0.7146, 2.2854)));
        assert_eq!(
            d.joint("r_forearm_roll_joint").unwrap().kind,
            JointKind::Continuous
        );
        let tilt = d.joint("head_tilt_joint").unwrap();
        assert_eq!(tilt.limits, Some((-0.471, 1.396)));
        assert_eq!(d.joint("r_elbow_flex_joint").unwrap().effort, 30.0);
    }

    #[test]
    fn corrupt_descriptions_are_errors_that_name_the_problem() {
        let cases = [
            ("<robot", "root node"),
            ("<notrobot/>", "not <robot>"),
            (
                r#"<robot name="x"><link name="a"/><joint name="j" type="ball"><parent link="a"/><child link="a"/></joint></robot>"#,
                "unsupported joint type",
            ),
            (
                r#"<robot name="x"><link name="a"/><joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint></robot>"#,
                "unknown link b",
            ),
            (
                r#"<robot name="x"><link name="a"><inertial><mass value="nan"/><inertia ixx="1" iyy="1" izz="1"/></inertial></link></robot>"#,
                "not a number",
            ),
        ];
        for (text, needle) in cases {
            let e = RobotDescription::parse(text, "bad.urdf")
                .unwrap_err()
                .to_string();
            assert!(e.contains("bad.urdf"), "error names the file: {e}");
            assert!(
                e.to_lowercase().contains(&needle.to_lowercase()),
                "{e} should mention {needle}"
            );
        }
    }
}
