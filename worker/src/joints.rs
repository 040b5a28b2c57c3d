//! A robot's joints in rapier3d: multibody links (one per axis, through gimbal bodies) or impulse
//! joints, and the driven axis each gives: its angle, its motor, its `hold` profile.
//!
//! A multibody joint is exact: a universal joint is two hinges through a small gimbal body at
//! the anchor, a ball joint three (rapier's multibody joint with exactly two free angular axes
//! is unimplemented), so every axis has its own motor, stops, damping and armature. An impulse
//! joint (`multibody = false`, hinge or ball) is one constraint between the two bodies: its
//! child's subtree is a separate articulation, so the mass matrices rapier factors every solver
//! iteration stay small. A ball's per-axis angle is then what rapier's motors and stops measure:
//! twice the arcsine of the relative rotation's quaternion component on the axis.

use protocol::robot::{Joint, JointType, StartMode};
use protocol::scene::HoldProfile;
use rapier3d::prelude::*;

/// Mass of a gimbal body, as a fraction of the child's (small, but not so small that the
/// solver sees an extreme mass ratio).
const GIMBAL_MASS_FRACTION: f32 = 0.02;

/// How an axis is driven in rapier.
#[derive(Clone, Copy)]
enum Drive {
    /// A multibody link's one free axis (AngX for rotation, LinX for sliding).
    Link(MultibodyJointHandle, JointAxis),
    /// One angular axis of an impulse joint; `sign` -1 where the axis runs against the
    /// joint frame's (right-handed) third axis.
    Impulse(ImpulseJointHandle, JointAxis, f32),
}

/// One driven axis and how it is commanded.
pub(crate) struct Axis {
    drive: Drive,
    /// The axis direction's body pair, for `.torque`: (parent body, child body, axis in child's frame).
    pub parent: RigidBodyHandle,
    pub child: RigidBodyHandle,
    pub local_axis: Vector,
    pub angular: bool,
    pub stiffness: f32,
    pub damping: f32,
    pub max_torque: f32,
    /// Scales the torque bound an action's `hold` gives (a trial's motor strength; 1 without).
    pub torque_scale: f32,
    /// The motor's current set point, and whether the motor is on.
    pub setpoint: f32,
    pub on: bool,
    /// What the motor was driven to in the last step (set point and adjustment), and its
    /// torque bound then (0 when off).
    pub driven: (f32, f32),
    /// Whether an action has commanded the axis yet (before that, the joint's `start` applies).
    pub commanded: bool,
    /// The hold being approached: where its set point started, its target, its whole time
    /// and the time it had left at the last step.
    from: f32,
    target: f32,
    total: f32,
    last_remaining: f32,
}

impl Axis {
    fn new(
        drive: Drive,
        j: &Joint,
        pair: (RigidBodyHandle, RigidBodyHandle),
        local: Vector,
    ) -> Self {
        Axis {
            drive,
            parent: pair.0,
            child: pair.1,
            local_axis: local,
            angular: j.kind != JointType::Prismatic,
            stiffness: j.stiffness as f32,
            damping: j.motor_damping as f32,
            max_torque: j.max_torque as f32,
            torque_scale: 1.0,
            setpoint: 0.0,
            on: j.start == StartMode::Hold,
            driven: (0.0, 0.0),
            commanded: false,
            from: 0.0,
            target: f32::NAN,
            total: 0.0,
            last_remaining: 0.0,
        }
    }

    /// The axis's angle (m for a slide) and rate.
    pub fn state(&self, world: &PhysicsWorld) -> (f32, f32) {
        match self.drive {
            Drive::Link(link, axis) => {
                let (mb, id) = world.multibody_joints.get(link).expect("built");
                let link = mb.link(id).expect("built");
                let q = link.joint().coords()[axis as usize];
                (q, mb.generalized_velocity()[link.assembly_id()])
            }
            Drive::Impulse(h, axis, sign) => {
                let joint = &world.impulse_joints.get(h).expect("built").data;
                let (b1, b2) = (&world.bodies[self.parent], &world.bodies[self.child]);
                let f1 = *b1.position() * joint.local_frame1;
                let f2 = *b2.position() * joint.local_frame2;
                let mut rel = f1.rotation.inverse() * f2.rotation;
                if rel.w < 0.0 {
                    rel = -rel;
                }
                let k = axis as usize - 3;
                let q = 2.0 * rel.to_array()[k].clamp(-1.0, 1.0).asin();
                let world_axis = f1.rotation * Vector::AXES[k];
                let rate = (b2.angvel() - b1.angvel()).dot(world_axis);
                (sign * q, sign * rate)
            }
        }
    }

    /// Sets the motor: position `target` (and velocity), gains, torque bound.
    pub fn set_motor(&self, world: &mut PhysicsWorld, target: f32, velocity: f32, max_torque: f32) {
        let (data, axis, sign) = match self.drive {
            Drive::Link(link, axis) => {
                let (mb, id) = world.multibody_joints.get_mut(link).expect("built");
                (&mut mb.link_mut(id).expect("built").joint.data, axis, 1.0)
            }
            Drive::Impulse(h, axis, sign) => {
                let joint = world.impulse_joints.get_mut(h, true).expect("built");
                (&mut joint.data, axis, sign)
            }
        };
        data.set_motor(
            axis,
            sign * target,
            sign * velocity,
            self.stiffness,
            self.damping,
        );
        data.set_motor_max_force(axis, max_torque.max(0.0));
    }

    /// Moves the set point towards `angle`, to arrive `remaining` s from now (at most `dt`
    /// left: there now); returns the set point's velocity. A new hold starts its profile from
    /// where the set point stands.
    pub fn approach(&mut self, angle: f32, remaining: f32, dt: f32, profile: HoldProfile) -> f32 {
        if angle != self.target || remaining > self.last_remaining {
            (self.from, self.target, self.total) = (self.setpoint, angle, remaining);
        }
        self.last_remaining = remaining;
        if remaining <= dt {
            self.setpoint = angle;
            return 0.0;
        }
        let velocity = match profile {
            HoldProfile::Linear => (angle - self.setpoint) / remaining,
            HoldProfile::Smooth => {
                let s = 1.0 - (remaining - dt) / self.total;
                let next = self.from + (angle - self.from) * s * s * (3.0 - 2.0 * s);
                (next - self.setpoint) / dt
            }
        };
        self.setpoint += velocity * dt;
        velocity
    }
}

/// A joint frame at `anchor` whose x axis is `axis` (world).
fn frame(anchor: Vector, axis: Vector) -> Pose {
    Pose::from_parts(
        anchor,
        Rotation::from_rotation_arc(Vector::X, axis.normalize()),
    )
}

/// A multibody link's passive dynamics, set once the trees are complete: (link, damping,
/// armature).
pub(crate) type Passive = (MultibodyJointHandle, f32, f32);

/// Builds joint `j` between `parent` and `child` and returns its driven axes (none for a fixed
/// joint) and the passive dynamics of its multibody links. `directions` are its world axes,
/// normalised; `child_mass` sizes the gimbals.
pub(crate) fn build(
    world: &mut PhysicsWorld,
    j: &Joint,
    (parent, child): (RigidBodyHandle, RigidBodyHandle),
    directions: &[Vector],
    child_mass: f32,
) -> (Vec<Axis>, Vec<Passive>) {
    let anchor = Vector::new(j.anchor[0] as f32, j.anchor[1] as f32, j.anchor[2] as f32);
    let frames = |world: &PhysicsWorld, a: RigidBodyHandle, b: RigidBodyHandle, f: Pose| {
        (
            world.bodies[a].position().inv_mul(&f),
            world.bodies[b].position().inv_mul(&f),
        )
    };
    if j.kind == JointType::Fixed {
        let (f1, f2) = frames(world, parent, child, Pose::from_translation(anchor));
        let joint = GenericJointBuilder::new(JointAxesMask::LOCKED_FIXED_AXES)
            .local_frame1(f1)
            .local_frame2(f2)
            .contacts_enabled(false);
        world
            .insert_multibody_joint(parent, child, joint)
            .expect("validated: the joints form a tree");
        return (Vec::new(), Vec::new());
    }
    if !j.multibody {
        return (
            impulse(world, j, (parent, child), anchor, directions),
            Vec::new(),
        );
    }
    // One link per axis: parent -> gimbal -> ... -> child.
    let (mut axes, mut passive) = (Vec::new(), Vec::new());
    let mut from = parent;
    for (k, dir) in directions.iter().enumerate() {
        let to = if k + 1 == directions.len() {
            child
        } else {
            gimbal(world, anchor, child_mass)
        };
        let (f1, f2) = frames(world, from, to, frame(anchor, *dir));
        let axis = if j.kind == JointType::Prismatic {
            JointAxis::LinX
        } else {
            JointAxis::AngX
        };
        let locked = if j.kind == JointType::Prismatic {
            JointAxesMask::LOCKED_PRISMATIC_AXES
        } else {
            JointAxesMask::LOCKED_REVOLUTE_AXES
        };
        let joint = motorised(
            GenericJointBuilder::new(locked)
                .local_frame1(f1)
                .local_frame2(f2),
            j,
            axis,
            j.limits.get(k),
        );
        let link = world
            .insert_multibody_joint(from, to, joint)
            .expect("validated: the joints form a tree");
        passive.push((link, j.damping as f32, j.armature as f32));
        let local = world.bodies[to].rotation().inverse() * *dir;
        axes.push(Axis::new(Drive::Link(link, axis), j, (from, to), local));
        from = to;
    }
    (axes, passive)
}

/// A small body at a joint's anchor, through which the joint's axes are chained.
fn gimbal(world: &mut PhysicsWorld, anchor: Vector, child_mass: f32) -> RigidBodyHandle {
    let m = (child_mass * GIMBAL_MASS_FRACTION).max(1.0e-3);
    let inertia = 0.4 * m * 0.01 * 0.01; // a 1 cm sphere
    world.insert_body(
        RigidBodyBuilder::dynamic()
            .translation(anchor)
            .can_sleep(false)
            .additional_mass_properties(MassProperties::new(
                Vector::ZERO,
                m,
                Vector::splat(inertia),
            )),
    )
}

/// `joint` with a force-based motor on `axis` holding 0 when the joint starts held, and its stops.
fn motorised(
    mut joint: GenericJointBuilder,
    j: &Joint,
    axis: JointAxis,
    limits: Option<&[f64; 2]>,
) -> GenericJointBuilder {
    joint = joint
        .motor_model(axis, MotorModel::ForceBased)
        .contacts_enabled(false);
    if let Some(l) = limits {
        joint = joint.limits(axis, [l[0] as f32, l[1] as f32]);
    }
    if j.start == StartMode::Hold {
        joint = joint
            .motor_position(axis, 0.0, j.stiffness as f32, j.motor_damping as f32)
            .motor_max_force(axis, j.max_torque as f32);
    }
    joint
}

/// A hinge or ball as one impulse joint whose frame's axes are the joint's (validated at right
/// angles); an axis against the right-handed frame's third axis drives it with sign -1.
fn impulse(
    world: &mut PhysicsWorld,
    j: &Joint,
    (parent, child): (RigidBodyHandle, RigidBodyHandle),
    anchor: Vector,
    directions: &[Vector],
) -> Vec<Axis> {
    let a1 = directions[0];
    let (rotation, signs, locked) = match directions {
        [_, a2, a3] => {
            let third = a1.cross(*a2);
            let m = rapier3d::glamx::Mat3::from_cols(a1, *a2, third);
            let sign = if third.dot(*a3) < 0.0 { -1.0 } else { 1.0 };
            let signs = vec![1.0, 1.0, sign];
            (
                Rotation::from_mat3(&m),
                signs,
                JointAxesMask::LOCKED_SPHERICAL_AXES,
            )
        }
        _ => (
            Rotation::from_rotation_arc(Vector::X, a1),
            vec![1.0],
            JointAxesMask::LOCKED_REVOLUTE_AXES,
        ),
    };
    let f = Pose::from_parts(anchor, rotation);
    let f1 = world.bodies[parent].position().inv_mul(&f);
    let f2 = world.bodies[child].position().inv_mul(&f);
    let ang = [JointAxis::AngX, JointAxis::AngY, JointAxis::AngZ];
    let mut joint = GenericJointBuilder::new(locked)
        .local_frame1(f1)
        .local_frame2(f2);
    for (k, sign) in signs.iter().enumerate() {
        let limits = j.limits.get(k).map(|l| {
            let (lo, hi) = (l[0] * f64::from(*sign), l[1] * f64::from(*sign));
            [lo.min(hi), lo.max(hi)]
        });
        joint = motorised(joint, j, ang[k], limits.as_ref());
    }
    let h = world.insert_impulse_joint(parent, child, joint);
    let local = |d: Vector| world.bodies[child].rotation().inverse() * d;
    signs
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let drive = Drive::Impulse(h, ang[k], *s);
            Axis::new(drive, j, (parent, child), local(directions[k]))
        })
        .collect()
}
