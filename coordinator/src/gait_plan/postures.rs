//! The six key postures of a left-first step, by inverse kinematics: the pelvis level at a
//! crouched height and placed so the centre of mass is where the plan wants it, the feet flat.

use super::kinematics::{self, shift, Angles, IkError};
use super::legs::{Leg, Legs};
use nalgebra::{Point3, Vector2, Vector3};
use protocol::robot::Robot;

/// The plan's lengths (m): where the feet go and where the body is over them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// How far the swinging foot lands ahead of the stance foot.
    pub step: f64,
    /// Half the feet's lateral distance while stepping (the walking line between them).
    pub half_width: f64,
    /// How much lower the pelvis is than at the start pose, throughout.
    pub crouch: f64,
    /// How high a lifted foot goes.
    pub lift: f64,
    /// How high the landing posture aims the foot (its torque-limited leg settles it).
    pub land_height: f64,
    /// The centre of mass ahead (+x) of the stance foot's centre in a weight shift.
    pub com_ahead: f64,
    /// The centre of mass inside the stance foot's centre (towards the other foot).
    pub com_inset: f64,
}

/// One key posture: both legs' angles, and the pelvis's displacement from the start pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Posture {
    pub left: Angles,
    pub right: Angles,
    pub pelvis: Vector3<f64>,
}

/// The key postures' names, in order.
pub const NAMES: [&str; 6] = [
    "weight over the right foot",
    "left foot up",
    "left foot ahead in the air",
    "left foot down",
    "weight over the left foot",
    "right foot up",
];

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PostureError {
    #[error("posture `{posture}`: {ik}")]
    Ik { posture: &'static str, ik: IkError },
    #[error("posture `{0}`: the centre of mass cannot be put over the stance foot (the pelvis search did not settle)")]
    Balance(&'static str),
}

/// Where the feet are: displacements of the left and right foot from the start pose.
type Feet = (Vector3<f64>, Vector3<f64>);

/// Both legs' angles with the pelvis displaced by `pelvis` and the feet by `feet` (flat).
fn legs_at(
    robot: &Robot,
    legs: &Legs,
    pelvis: Vector3<f64>,
    feet: Feet,
    warm: (&Angles, &Angles),
) -> Result<(Angles, Angles), IkError> {
    let solve = |leg: &Leg, foot: Vector3<f64>, start: &Angles| {
        kinematics::solve(robot, leg, &shift(foot - pelvis), start)
    };
    Ok((
        solve(&legs.left, feet.0, warm.0)?,
        solve(&legs.right, feet.1, warm.1)?,
    ))
}

/// The posture with the feet at `feet`, the pelvis `crouch` lower and moved level until the
/// centre of mass is over `com` (x, y, world).
fn balanced(
    robot: &Robot,
    legs: &Legs,
    feet: Feet,
    crouch: f64,
    com: Vector2<f64>,
    warm: Option<&Posture>,
    name: &'static str,
) -> Result<Posture, PostureError> {
    let ik = |ik| PostureError::Ik { posture: name, ik };
    let mut pelvis = Vector3::new(0.0, 0.0, -crouch);
    let (mut left, mut right) = warm.map_or(([0.0; 6], [0.0; 6]), |w| (w.left, w.right));
    if let Some(w) = warm {
        pelvis = Vector3::new(w.pelvis.x, w.pelvis.y, -crouch);
    }
    for _ in 0..100 {
        (left, right) = legs_at(robot, legs, pelvis, feet, (&left, &right)).map_err(ik)?;
        let at = kinematics::centre_of_mass(robot, legs, &shift(pelvis), &left, &right);
        let off = com - at.xy().coords;
        if off.norm() < 1e-10 {
            return Ok(Posture {
                left,
                right,
                pelvis,
            });
        }
        pelvis += Vector3::new(off.x, off.y, 0.0);
    }
    Err(PostureError::Balance(name))
}

/// `posture` with one foot moved to `foot` (its displacement), the pelvis and the other leg kept.
fn moved(
    robot: &Robot,
    legs: &Legs,
    posture: &Posture,
    left_foot: bool,
    foot: Vector3<f64>,
    name: &'static str,
) -> Result<Posture, PostureError> {
    let (leg, start) = if left_foot {
        (&legs.left, &posture.left)
    } else {
        (&legs.right, &posture.right)
    };
    let angles = kinematics::solve(robot, leg, &shift(foot - posture.pelvis), start)
        .map_err(|ik| PostureError::Ik { posture: name, ik })?;
    let mut out = *posture;
    if left_foot {
        out.left = angles;
    } else {
        out.right = angles;
    }
    Ok(out)
}

/// The six key postures of `geometry` (see [`NAMES`]), the right foot where it starts.
pub fn postures(robot: &Robot, legs: &Legs, g: &Geometry) -> Result<[Posture; 6], PostureError> {
    let centre = |leg: &Leg| Point3::from(robot.bodies[leg.foot].position);
    let (l0, r0) = (centre(&legs.left), centre(&legs.right));
    let up = |h: f64| Vector3::new(0.0, 0.0, h);
    // Stepping, the left foot lands `step` ahead of the right and `2 half_width` to its left.
    let ahead = r0 + Vector3::new(g.step, 2.0 * g.half_width, 0.0) - l0;
    let over = |foot: Point3<f64>, inside: f64| {
        Vector2::new(foot.x + g.com_ahead, foot.y + inside * g.com_inset)
    };
    let zero = Vector3::zeros();
    let p1 = balanced(
        robot,
        legs,
        (zero, zero),
        g.crouch,
        over(r0, 1.0),
        None,
        NAMES[0],
    )?;
    let p2 = moved(robot, legs, &p1, true, up(g.lift), NAMES[1])?;
    let air = (ahead + up(g.lift), zero);
    let p3 = balanced(
        robot,
        legs,
        air,
        g.crouch,
        over(r0, 1.0),
        Some(&p2),
        NAMES[2],
    )?;
    let p4 = moved(robot, legs, &p3, true, ahead + up(g.land_height), NAMES[3])?;
    let onto_left = over(l0 + ahead, -1.0);
    let p5 = balanced(
        robot,
        legs,
        (ahead, zero),
        g.crouch,
        onto_left,
        Some(&p4),
        NAMES[4],
    )?;
    let p6 = moved(robot, legs, &p5, false, up(g.lift), NAMES[5])?;
    Ok([p1, p2, p3, p4, p5, p6])
}
