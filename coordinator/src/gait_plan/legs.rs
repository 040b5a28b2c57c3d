//! A humanoid's two legs found in its description: the pelvis, and per leg the chain of joint
//! axes from the pelvis down to the foot, with the bodies each axis carries.

use nalgebra::{Point3, Unit, Vector3};
use protocol::robot::{JointType, Robot};

/// Why a description has no legs the plan can use.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LegsError {
    #[error("`{0}` is not a body of the description (bodies: {1})")]
    UnknownBody(String, String),
    #[error("a biped needs two different feet, found `{0}` twice")]
    SameFoot(String),
    #[error("feet `{0}` and `{1}` hang from no common body: they are not the legs of one robot")]
    NoPelvis(String, String),
    #[error("leg of `{foot}` has {axes} rotation axes from `{pelvis}` (joints: {joints}); a leg needs 6 (e.g. hip 3, knee 1, ankle 2)")]
    AxisCount {
        foot: String,
        pelvis: String,
        axes: usize,
        joints: String,
    },
    #[error("leg of `{foot}`: joint `{joint}` is prismatic; a leg's joints must turn")]
    Prismatic { foot: String, joint: String },
    #[error(
        "the feet `{0}` and `{1}` stand at the same y: no left and right foot (y points left)"
    )]
    NoSides(String, String),
}

/// One axis of a leg: its channel (`l_hip.axis1`), where it turns about at the start pose, and
/// its stops.
#[derive(Debug, Clone, PartialEq)]
pub struct LegAxis {
    pub channel: String,
    pub joint: String,
    pub anchor: Point3<f64>,
    pub direction: Unit<Vector3<f64>>,
    pub limits: Option<[f64; 2]>,
}

/// A leg: six axes from the pelvis down, the foot, and the bodies each axis carries.
#[derive(Debug, Clone, PartialEq)]
pub struct Leg {
    pub foot: usize,
    pub axes: Vec<LegAxis>,
    /// Body indices with how many of the leg's axes (from the pelvis) move each one.
    pub carried: Vec<(usize, usize)>,
}

/// The legs of a description: the pelvis they hang from, left (greater y) then right.
#[derive(Debug, Clone, PartialEq)]
pub struct Legs {
    pub pelvis: usize,
    pub left: Leg,
    pub right: Leg,
}

/// The joint each body hangs from.
fn parent_joints(robot: &Robot) -> Vec<Option<usize>> {
    let mut up = vec![None; robot.bodies.len()];
    for (j, joint) in robot.joints.iter().enumerate() {
        if let Some(c) = body_index(robot, &joint.child) {
            up[c] = Some(j);
        }
    }
    up
}

fn body_index(robot: &Robot, name: &str) -> Option<usize> {
    robot.bodies.iter().position(|b| b.name == name)
}

/// The joints from the root down to `body` (root first).
fn path_to(robot: &Robot, up: &[Option<usize>], body: usize) -> Vec<usize> {
    let mut path = Vec::new();
    let mut at = body;
    while let Some(j) = up[at] {
        path.push(j);
        match body_index(robot, &robot.joints[j].parent) {
            Some(p) => at = p,
            None => break,
        }
    }
    path.reverse();
    path
}

impl Legs {
    /// The legs ending in `feet` (two body names): the pelvis is the body both hang from.
    pub fn find(robot: &Robot, feet: [&str; 2]) -> Result<Legs, LegsError> {
        let names = || {
            let v: Vec<&str> = robot.bodies.iter().map(|b| b.name.as_str()).collect();
            v.join(", ")
        };
        let index = |n: &str| {
            body_index(robot, n).ok_or_else(|| LegsError::UnknownBody(n.to_string(), names()))
        };
        let (a, b) = (index(feet[0])?, index(feet[1])?);
        if a == b {
            return Err(LegsError::SameFoot(feet[0].to_string()));
        }
        let up = parent_joints(robot);
        let (pa, pb) = (path_to(robot, &up, a), path_to(robot, &up, b));
        let shared = pa.iter().zip(&pb).take_while(|(x, y)| x == y).count();
        let pelvis = match (pa.get(shared), pb.get(shared)) {
            (Some(&ja), Some(&jb)) if robot.joints[ja].parent == robot.joints[jb].parent => {
                body_index(robot, &robot.joints[ja].parent)
            }
            _ => None,
        }
        .ok_or_else(|| LegsError::NoPelvis(feet[0].to_string(), feet[1].to_string()))?;
        let leg_a = leg(robot, &up, pelvis, a, &pa[shared..])?;
        let leg_b = leg(robot, &up, pelvis, b, &pb[shared..])?;
        let (ya, yb) = (robot.bodies[a].position[1], robot.bodies[b].position[1]);
        if (ya - yb).abs() < 1e-6 {
            return Err(LegsError::NoSides(feet[0].to_string(), feet[1].to_string()));
        }
        let (left, right) = if ya > yb {
            (leg_a, leg_b)
        } else {
            (leg_b, leg_a)
        };
        Ok(Legs {
            pelvis,
            left,
            right,
        })
    }
}

/// The leg of `foot` through `joints` (pelvis first).
fn leg(
    robot: &Robot,
    up: &[Option<usize>],
    pelvis: usize,
    foot: usize,
    joints: &[usize],
) -> Result<Leg, LegsError> {
    let mut axes = Vec::new();
    let mut first_axis = Vec::new();
    for &j in joints {
        let joint = &robot.joints[j];
        if joint.kind == JointType::Prismatic {
            return Err(LegsError::Prismatic {
                foot: robot.bodies[foot].name.clone(),
                joint: joint.name.clone(),
            });
        }
        first_axis.push(axes.len());
        let directions = world_axes(joint);
        for (k, d) in directions.iter().enumerate() {
            axes.push(LegAxis {
                channel: format!("{}.axis{}", joint.name, k + 1),
                joint: joint.name.clone(),
                anchor: Point3::from(joint.anchor),
                direction: Unit::new_normalize(Vector3::from(*d)),
                limits: joint.limits.get(k).copied(),
            });
        }
    }
    if axes.len() != 6 {
        let list: Vec<&str> = joints
            .iter()
            .map(|&j| robot.joints[j].name.as_str())
            .collect();
        return Err(LegsError::AxisCount {
            foot: robot.bodies[foot].name.clone(),
            pelvis: robot.bodies[pelvis].name.clone(),
            axes: axes.len(),
            joints: list.join(", "),
        });
    }
    // A body is moved by every axis of the leg joints on its path from the pelvis.
    let mut carried = Vec::new();
    for body in 0..robot.bodies.len() {
        let path = path_to(robot, up, body);
        let below = joints
            .iter()
            .rposition(|j| path.contains(j))
            .map(|i| first_axis[i] + robot.joints[joints[i]].kind.axes());
        if let Some(n) = below {
            carried.push((body, n));
        }
    }
    Ok(Leg {
        foot,
        axes,
        carried,
    })
}

/// A joint's axes as world directions at the start pose (a ball defaults to x, y, z).
fn world_axes(joint: &protocol::robot::Joint) -> Vec<[f64; 3]> {
    if joint.axes.is_empty() && joint.kind == JointType::Ball {
        return vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    joint.axes.clone()
}
