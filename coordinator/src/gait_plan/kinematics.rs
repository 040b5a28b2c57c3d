//! A leg's kinematics: forward (each axis a rotation about its start-pose world axis through its
//! anchor, in chain order from the pelvis), inverse by damped least squares within the stops,
//! and the robot's centre of mass in a posture.

use super::legs::{Leg, Legs};
use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};
use protocol::robot::Robot;

/// A leg's six angles, in chain order from the pelvis.
pub type Angles = [f64; 6];

/// How close inverse kinematics must reach its pose (m at the foot's centre, rad).
pub const TOLERANCE: f64 = 1e-9;

/// The largest turn of any axis in one step of [`solve`] (rad), and its most steps.
const MAX_STEP: f64 = 0.1;
const MAX_ITERATIONS: usize = 500;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum IkError {
    #[error("the foot cannot reach its pose within the stops of {channels}: {position:.4} m and {rotation:.4} rad short")]
    Unreachable {
        channels: String,
        position: f64,
        rotation: f64,
    },
}

/// The displacement from the start pose of everything axis `k` carries: `prefix[k]` is the
/// product of the first `k` axes' rotations, `prefix[6]` the foot's displacement, all relative
/// to the pelvis.
pub fn prefix(leg: &Leg, angles: &Angles) -> [Isometry3<f64>; 7] {
    let mut out = [Isometry3::identity(); 7];
    for (k, axis) in leg.axes.iter().enumerate() {
        let turn = UnitQuaternion::from_axis_angle(&axis.direction, angles[k]);
        out[k + 1] = out[k] * Isometry3::rotation_wrt_point(turn, axis.anchor);
    }
    out
}

/// The foot's displacement from its start pose, relative to the pelvis's.
pub fn foot(leg: &Leg, angles: &Angles) -> Isometry3<f64> {
    prefix(leg, angles)[6]
}

/// How far the foot at `angles` is from `target` (both relative to the pelvis): the foot
/// centre's offset (m) and the rotation still to make (rad), as one 6-vector in world axes.
fn error(
    leg: &Leg,
    centre: &Point3<f64>,
    angles: &Angles,
    target: &Isometry3<f64>,
) -> Vector6<f64> {
    let at = foot(leg, angles);
    let dp = target * centre - at * centre;
    let dr = (target.rotation * at.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// The Jacobian of the foot centre's position and the foot's rotation in the angles.
fn jacobian(leg: &Leg, centre: &Point3<f64>, angles: &Angles) -> Matrix6<f64> {
    let d = prefix(leg, angles);
    let x = d[6] * centre;
    let mut j = Matrix6::zeros();
    for (k, axis) in leg.axes.iter().enumerate() {
        let w = d[k].rotation * axis.direction.into_inner();
        let q = d[k] * axis.anchor;
        let v = w.cross(&(x - q));
        j.fixed_view_mut::<3, 1>(0, k).copy_from(&v);
        j.fixed_view_mut::<3, 1>(3, k).copy_from(&w);
    }
    j
}

/// The angles that put the foot at `target` (its displacement from the start pose, relative to
/// the pelvis's), from `start`, each within its stops: damped least squares, a 6×6 solve a step.
pub fn solve(
    robot: &Robot,
    leg: &Leg,
    target: &Isometry3<f64>,
    start: &Angles,
) -> Result<Angles, IkError> {
    let centre = Point3::from(robot.bodies[leg.foot].position);
    let mut angles = *start;
    let damping = 1e-4;
    let mut e = error(leg, &centre, &angles, target);
    for _ in 0..MAX_ITERATIONS {
        if e.norm() < TOLERANCE {
            return Ok(angles);
        }
        let j = jacobian(leg, &centre, &angles);
        let jjt = j * j.transpose() + Matrix6::identity() * damping * damping;
        let Some(y) = jjt.lu().solve(&e) else { break };
        let mut step = j.transpose() * y;
        // Far from the pose a full step overshoots: no axis turns more than MAX_STEP at once.
        let largest = step.amax();
        if largest > MAX_STEP {
            step *= MAX_STEP / largest;
        }
        for (k, axis) in leg.axes.iter().enumerate() {
            let next = angles[k] + step[k];
            angles[k] = axis.limits.map_or(next, |[lo, hi]| next.clamp(lo, hi));
        }
        e = error(leg, &centre, &angles, target);
    }
    if e.norm() < 1e3 * TOLERANCE {
        return Ok(angles);
    }
    let channels: Vec<&str> = leg.axes.iter().map(|a| a.channel.as_str()).collect();
    Err(IkError::Unreachable {
        channels: channels.join(", "),
        position: e.fixed_rows::<3>(0).norm(),
        rotation: e.fixed_rows::<3>(3).norm(),
    })
}

/// The robot's centre of mass (world) with the pelvis displaced by `pelvis` and the legs at
/// `left` and `right`; every other body moves with the pelvis (the upper body held at its
/// start angles).
pub fn centre_of_mass(
    robot: &Robot,
    legs: &Legs,
    pelvis: &Isometry3<f64>,
    left: &Angles,
    right: &Angles,
) -> Point3<f64> {
    let (l, r) = (prefix(&legs.left, left), prefix(&legs.right, right));
    let mut moved = vec![*pelvis; robot.bodies.len()];
    for (leg, d) in [(&legs.left, &l), (&legs.right, &r)] {
        for &(body, n) in &leg.carried {
            moved[body] = pelvis * d[n];
        }
    }
    let (mut sum, mut mass) = (Vector3::zeros(), 0.0);
    for (body, d) in robot.bodies.iter().zip(&moved) {
        let m = body.mass();
        sum += (d * Point3::from(body.position)).coords * m;
        mass += m;
    }
    Point3::from(sum / mass)
}

/// A pure translation, as an isometry.
pub fn shift(v: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(v), UnitQuaternion::identity())
}
