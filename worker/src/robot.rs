//! An articulated robot from its description in rapier3d: building the world, driving the joint
//! axes from the executor's outputs, and reading the sensors.
//!
//! Joints are multibody (reduced-coordinate) joints unless the description says
//! `multibody = false` (`joints.rs`): chains of multibody joints never stretch or drift whatever
//! the mass ratios, where impulse joints let a light-footed robot collapse. The bodies of one
//! articulation do not collide with each other; they collide with the ground, the obstacles,
//! free bodies and other articulations. Contacts with the ground, obstacles and free bodies are
//! sensed (`touches`); contacts between two articulations are not.
//!
//! An axis's motor is rapier's force-based position motor (stiffness, damping, bounded by the
//! maximum torque). `hold` moves the motor's set point from where it stands to the target over
//! the time left (the urgency; linearly, or along the scene's smooth profile), then keeps it
//! there; `free` turns the motor off. Effort channels add a torque (`.torque`) or shift the set
//! point (`.adjust`).

use crate::executor::{AxisCommand, Output};
use crate::joints::{self, Axis};
use protocol::robot::{Body, Ground, JointType, Robot, Shape, WORLD};
use protocol::scene::{HoldProfile, RobotScene};
use rapier3d::glamx::EulerRot;
use rapier3d::prelude::*;
use std::collections::HashMap;

/// Collision groups per body: the bodies of one articulation (bodies linked by joints) share a
/// group and touch every group but it, so they never touch each other but do touch the ground,
/// the obstacles and free bodies (all groups). A joint's `contacts_enabled(false)` is not
/// enough: the parent and child of a universal or ball joint are linked through gimbals and
/// would collide, e.g. a leg grinding against the torso at its hip. With more than 32
/// articulations, some share a group and do not touch each other either.
fn collision_groups(model: &Robot) -> Vec<InteractionGroups> {
    let n = model.bodies.len();
    let index = |name: &str| model.bodies.iter().position(|b| b.name == name);
    let mut root: Vec<usize> = (0..n).collect();
    fn find(root: &mut [usize], mut i: usize) -> usize {
        while root[i] != i {
            root[i] = root[root[i]];
            i = root[i];
        }
        i
    }
    for j in &model.joints {
        if let (Some(a), Some(b)) = (index(&j.parent), index(&j.child)) {
            let (a, b) = (find(&mut root, a), find(&mut root, b));
            root[a] = b;
        }
    }
    let mut groups: Vec<usize> = Vec::new();
    (0..n)
        .map(|i| {
            let r = find(&mut root, i);
            let jointed = model
                .joints
                .iter()
                .any(|j| index(&j.child) == Some(i) || index(&j.parent) == Some(i));
            if !jointed {
                return InteractionGroups::all();
            }
            let g = groups.iter().position(|x| *x == r).unwrap_or_else(|| {
                groups.push(r);
                groups.len() - 1
            });
            let bit = Group::from_bits_truncate(1 << (g % 32));
            InteractionGroups::new(bit, Group::ALL.difference(bit), InteractionTestMode::And)
        })
        .collect()
}

/// Two colliders closer than this (m) touch: rapier's resting contacts sit within its 1 mm
/// allowed penetration, its predicted contacts up to 2 cm apart.
const TOUCH_GAP: f32 = 1.0e-3;

/// Speed (m/s, rad/s) above which a body is taken to have blown up.
const EXPLODED_SPEED: f32 = 1.0e3;

/// What a collider belongs to, for contact sensors.
#[derive(Clone, Copy)]
enum Owner {
    Body(usize),
    Surrounding(usize),
    /// A free body (index) that is also surrounding (index): both a toucher and touched.
    Free(usize, usize),
}

/// A probe resolved once: the body it is on (`None`: the centre of mass), its point, and the
/// frame it is measured in.
struct ProbeAt {
    body: Option<usize>,
    point: Vector,
    frame: Frame,
}

/// What a probe is measured against: a body (origin offset in its frame) or a fixed point.
enum Frame {
    Body(usize, Vector),
    Fixed(Vector),
}

/// A robot in its world.
pub struct RobotSim {
    world: PhysicsWorld,
    bodies: Vec<RigidBodyHandle>,
    /// Per body, its collider (for its clearance).
    colliders: Vec<ColliderHandle>,
    /// The ground's plane: its upward unit normal and the point on it under the origin.
    ground_normal: Vector,
    ground_point: Vector,
    /// A force (N, world) on a body's centre over the next control step.
    push: Option<(usize, Vector)>,
    masses: Vec<f32>,
    axes: Vec<Axis>,
    probes: Vec<ProbeAt>,
    owners: HashMap<ColliderHandle, Owner>,
    surroundings: usize,
    /// Per body × surrounding, and per surrounding: touching this control step.
    touching: Vec<bool>,
    /// Unwrapped yaw per body (continuous across ±π).
    yaw: Vec<f64>,
    substeps: u32,
    dt: f32,
    profile: HoldProfile,
}

fn v3(a: [f64; 3]) -> Vector {
    Vector::new(a[0] as f32, a[1] as f32, a[2] as f32)
}

/// Roll, pitch, yaw applied about the world's x, then y, then z.
fn rotation(rpy: [f64; 3]) -> Rotation {
    Rotation::from_euler(EulerRot::ZYX, rpy[2] as f32, rpy[1] as f32, rpy[0] as f32)
}

fn collider(body: &Body) -> ColliderBuilder {
    let r = body.radius.unwrap_or(0.0) as f32;
    let l = body.length.unwrap_or(0.0) as f32;
    let shape = match body.shape {
        Shape::Box => {
            let s = body.size.unwrap_or([0.0; 3]);
            ColliderBuilder::cuboid(s[0] as f32 / 2.0, s[1] as f32 / 2.0, s[2] as f32 / 2.0)
        }
        Shape::Sphere => ColliderBuilder::ball(r),
        Shape::Capsule => ColliderBuilder::capsule_z(l / 2.0, r),
        // parry's cylinders stand along y: turn it onto z.
        Shape::Cylinder => ColliderBuilder::cylinder(l / 2.0, r).rotation(Vector::new(
            std::f32::consts::FRAC_PI_2,
            0.0,
            0.0,
        )),
    };
    shape
        .mass(body.mass() as f32)
        .friction(body.friction as f32)
}

/// An empty physics world with the scene's gravity, substep and solver settings.
fn world_for(scene: &RobotScene, dt: f64) -> PhysicsWorld {
    let mut world = PhysicsWorld::new();
    world.gravity = Vector::new(0.0, 0.0, -(scene.spec.gravity as f32));
    world.integration_parameters.dt = (dt / f64::from(scene.spec.substeps)) as f32;
    world.integration_parameters.num_solver_iterations = scene.spec.solver_iterations;
    // Friction also in the solver's position-correction pass: without it a standing robot
    // creeps (the quadruped, 2 x 2: 0.22 m sideways in 10 s; with it, 0.01 mm).
    world.integration_parameters.friction_in_bias_pass = scene.spec.friction_correction;
    world
}

/// The ground's plane: its upward unit normal and its point under the origin.
fn ground_plane(ground: &Ground) -> (Vector, Vector) {
    (
        v3(ground.normal()),
        Vector::new(0.0, 0.0, ground.height as f32),
    )
}

/// The ground: a box 1 m thick and 1 km wide whose top face is the ground's plane, tilted about
/// the point under the origin.
fn ground_collider(ground: &Ground) -> ColliderBuilder {
    let h = ground.height as f32;
    let slab = ColliderBuilder::cuboid(500.0, 500.0, 0.5).friction(ground.friction as f32);
    if ground.slope == 0.0 {
        return slab.translation(Vector::new(0.0, 0.0, h - 0.5));
    }
    let (normal, point) = ground_plane(ground);
    // Turning z onto the normal: about z × normal, by the slope.
    let axis = Vector::Z.cross(normal).normalize();
    let tilt = Rotation::from_axis_angle(axis, ground.slope.to_radians() as f32);
    slab.position(Pose::from_parts(point - normal * 0.5, tilt))
}

/// The ground (if any) and the obstacles, static colliders numbered as surroundings in that
/// order; returns how many.
fn insert_surroundings(
    world: &mut PhysicsWorld,
    model: &Robot,
    owners: &mut HashMap<ColliderHandle, Owner>,
) -> usize {
    let mut surroundings = 0;
    if model.ground.enabled {
        let c = world.insert_collider(ground_collider(&model.ground), None);
        owners.insert(c, Owner::Surrounding(surroundings));
        surroundings += 1;
    }
    for o in &model.obstacles {
        let c = world.insert_collider(
            ColliderBuilder::cuboid(
                o.size[0] as f32 / 2.0,
                o.size[1] as f32 / 2.0,
                o.size[2] as f32 / 2.0,
            )
            .position(Pose::from_parts(v3(o.position), rotation(o.rotation)))
            .friction(o.friction as f32),
            None,
        );
        owners.insert(c, Owner::Surrounding(surroundings));
        surroundings += 1;
    }
    surroundings
}

/// The robot's bodies with their colliders; a free body is also a surrounding (what touches
/// it is sensed, `<b>.touches.<free>`), numbered after `surroundings`, which it advances.
fn insert_bodies(
    world: &mut PhysicsWorld,
    model: &Robot,
    owners: &mut HashMap<ColliderHandle, Owner>,
    surroundings: &mut usize,
) -> (Vec<RigidBodyHandle>, Vec<ColliderHandle>) {
    let groups = collision_groups(model);
    let free: Vec<&str> = model.free_bodies().collect();
    let (mut bodies, mut colliders) = (Vec::new(), Vec::new());
    for (i, b) in model.bodies.iter().enumerate() {
        let builder = if b.fixed {
            RigidBodyBuilder::fixed()
        } else {
            RigidBodyBuilder::dynamic()
        };
        let h = world.insert_body(
            builder
                .pose(Pose::from_parts(v3(b.position), rotation(b.rotation)))
                .can_sleep(false),
        );
        let c = collider(b).collision_groups(if b.collides {
            groups[i]
        } else {
            InteractionGroups::none()
        });
        let c = world.insert_collider(c, Some(h));
        if free.contains(&b.name.as_str()) {
            owners.insert(c, Owner::Free(i, *surroundings));
            *surroundings += 1;
        } else {
            owners.insert(c, Owner::Body(i));
        }
        bodies.push(h);
        colliders.push(c);
    }
    (bodies, colliders)
}

/// The joints between `bodies` (and the world), with their motors; returns the axes.
fn insert_joints(
    world: &mut PhysicsWorld,
    model: &Robot,
    bodies: &[RigidBodyHandle],
    masses: &[f32],
) -> Vec<Axis> {
    let anchor_body = world.insert_body(RigidBodyBuilder::fixed());
    let handle_of = |name: &str| -> RigidBodyHandle {
        if name == WORLD {
            anchor_body
        } else {
            let i = model.bodies.iter().position(|b| b.name == name);
            bodies[i.expect("validated: joints name known bodies")]
        }
    };
    let mut axes = Vec::new();
    let mut passive = Vec::new();
    for j in &model.joints {
        let child_index = model.bodies.iter().position(|b| b.name == j.child);
        let child_mass = masses[child_index.expect("validated")];
        let directions: Vec<Vector> = if j.kind == JointType::Ball && j.axes.is_empty() {
            vec![Vector::X, Vector::Y, Vector::Z]
        } else {
            j.axes.iter().map(|a| v3(*a).normalize()).collect()
        };
        let pair = (handle_of(&j.parent), handle_of(&j.child));
        let (a, p) = joints::build(world, j, pair, &directions, child_mass);
        axes.extend(a);
        passive.extend(p);
    }
    // Damping and armature once the trees are complete (rapier resets them as it links
    // bodies): none on the free-floating roots' six degrees of freedom (rapier's default
    // puts 0.1 on every angular one), the joint's own on each axis.
    for h in bodies {
        let Some(id) = world.multibody_joints.rigid_body_link(*h).copied() else {
            continue;
        };
        if id.id == 0 {
            let mb = world
                .multibody_joints
                .get_multibody_mut(id.multibody)
                .expect("linked");
            let n = mb.root().joint().ndofs();
            mb.damping_mut().rows_mut(0, n).fill(0.0);
        }
    }
    for (link, damping, armature) in passive {
        let (mb, id) = world.multibody_joints.get_mut(link).expect("inserted");
        let dof = mb.link(id).expect("inserted link").assembly_id();
        mb.damping_mut()[dof] = damping;
        mb.armature_mut()[dof] = armature;
    }
    axes
}

/// Where each probe measures: its body (or the centre of mass) and its reference frame.
fn probes_of(model: &Robot) -> Vec<ProbeAt> {
    let body_index = |name: &str| model.bodies.iter().position(|b| b.name == name);
    model
        .probes
        .iter()
        .map(|p| ProbeAt {
            body: body_index(&p.body),
            point: v3(p.point),
            frame: match body_index(&p.relative_to) {
                Some(i) => Frame::Body(i, v3(p.offset)),
                None => {
                    let target = model.targets.iter().find(|t| t.name == p.relative_to);
                    // A target's position, or the world's origin.
                    Frame::Fixed(target.map_or(Vector::ZERO, |t| v3(t.position)) + v3(p.offset))
                }
            },
        })
        .collect()
}

impl RobotSim {
    pub fn new(model: &Robot, scene: &RobotScene, dt: f64) -> Self {
        let mut world = world_for(scene, dt);
        let mut owners = HashMap::new();
        let mut surroundings = insert_surroundings(&mut world, model, &mut owners);
        let (bodies, colliders) = insert_bodies(&mut world, model, &mut owners, &mut surroundings);
        let masses: Vec<f32> = model.bodies.iter().map(|b| b.mass() as f32).collect();
        let axes = insert_joints(&mut world, model, &bodies, &masses);
        let n = model.bodies.len();
        let (ground_normal, ground_point) = ground_plane(&model.ground);
        let mut sim = RobotSim {
            world,
            bodies,
            colliders,
            ground_normal,
            ground_point,
            push: None,
            masses,
            axes,
            probes: probes_of(model),
            owners,
            surroundings,
            touching: vec![false; (n + 1) * surroundings],
            yaw: vec![0.0; n],
            substeps: scene.spec.substeps,
            dt: dt as f32,
            profile: scene.spec.hold_profile,
        };
        sim.yaw = (0..n).map(|i| sim.euler(i).2).collect();
        sim
    }

    /// Axis `i` (in the order of `Robot::axes`) starts held at `angle` instead of 0, if it
    /// starts held.
    pub(crate) fn start_at(&mut self, i: usize, angle: f64) {
        self.axes[i].setpoint = angle as f32;
    }

    /// Scales axis `i`'s torque limits, the description's and those the actions give.
    pub(crate) fn scale_torque(&mut self, i: usize, scale: f64) {
        let a = &mut self.axes[i];
        a.max_torque *= scale as f32;
        a.torque_scale = scale as f32;
    }

    /// Pushes body `i`'s centre with `force` (N, world) over the next control step.
    pub(crate) fn push(&mut self, i: usize, force: [f64; 3]) {
        self.push = Some((i, v3(force)));
    }

    /// Roll, pitch, yaw of body `i`.
    fn euler(&self, i: usize) -> (f64, f64, f64) {
        let (yaw, pitch, roll) = self.world.bodies[self.bodies[i]]
            .rotation()
            .to_euler(EulerRot::ZYX);
        (f64::from(roll), f64::from(pitch), f64::from(yaw))
    }

    /// The joint coordinate and rate of axis `a`.
    fn axis_state(&self, a: &Axis) -> (f32, f32) {
        a.state(&self.world)
    }

    /// Applies the channels' outputs (in the robot's channel order: per axis the target, the
    /// torque and the adjustment) and advances one control step. `false` if the simulation blew up.
    pub fn step(&mut self, outputs: &[Output]) -> bool {
        let dt = self.dt;
        for h in &self.bodies {
            self.world.bodies[*h].reset_forces(false);
        }
        if let Some((i, force)) = self.push.take() {
            self.world.bodies[self.bodies[i]].add_force(force, true);
        }
        for i in 0..self.axes.len() {
            let (target, torque, adjust) = (
                outputs[3 * i],
                outputs[3 * i + 1].effort() as f32,
                outputs[3 * i + 2].effort() as f32,
            );
            let (q, _) = self.axis_state(&self.axes[i]);
            let a = &mut self.axes[i];
            if target != Output::Target(AxisCommand::Free) {
                a.commanded = true;
            }
            let mut velocity = 0.0;
            let mut max_torque = a.max_torque;
            match target {
                Output::Target(AxisCommand::Hold {
                    angle,
                    max_torque: m,
                    remaining,
                }) => {
                    if !a.on {
                        a.setpoint = q;
                        a.on = true;
                    }
                    velocity = a.approach(angle as f32, remaining as f32, dt, self.profile);
                    max_torque = m as f32 * a.torque_scale;
                }
                _ if a.commanded => a.on = false,
                _ => {}
            }
            // An off motor gets no force at all: rapier's force-based motor with zero gains
            // is not off but rigid (its constraint softness divides by the gains).
            let driven = a.on || adjust != 0.0;
            if !driven {
                max_torque = 0.0;
            }
            let base = if a.on { a.setpoint } else { q };
            a.driven = (base + adjust, max_torque);
            self.axes[i].set_motor(&mut self.world, base + adjust, velocity, max_torque);
            if torque != 0.0 {
                self.add_axis_torque(i, torque);
            }
        }
        self.touching.fill(false);
        for _ in 0..self.substeps {
            self.world.step();
            self.record_contacts();
        }
        for i in 0..self.bodies.len() {
            let (_, _, yaw) = self.euler(i);
            let turn = std::f64::consts::TAU;
            let d = (yaw - self.yaw[i]).rem_euclid(turn);
            self.yaw[i] += if d > turn / 2.0 { d - turn } else { d };
        }
        self.world.quarantine().is_empty()
            && self.bodies.iter().all(|h| {
                let b = &self.world.bodies[*h];
                b.translation().is_finite()
                    && b.linvel().length() < EXPLODED_SPEED
                    && b.angvel().length() < EXPLODED_SPEED
            })
    }

    fn record_contacts(&mut self) {
        let n = self.bodies.len();
        for pair in self.world.narrow_phase.contact_pairs() {
            // rapier also keeps predicted contacts, up to 2 cm apart, and recycles a pair's
            // points while it barely moves (their `dist` then goes stale): the pair touches when
            // the colliders' distance, measured now, is below TOUCH_GAP.
            if !pair.has_any_active_contact() || !self.touching_now(pair.collider1, pair.collider2)
            {
                continue;
            }
            let owners = (
                self.owners.get(&pair.collider1),
                self.owners.get(&pair.collider2),
            );
            let (Some(one), Some(other)) = owners else {
                continue;
            };
            for (toucher, touched) in [(one, other), (other, one)] {
                let b = match toucher {
                    Owner::Body(b) | Owner::Free(b, _) => *b,
                    Owner::Surrounding(_) => continue,
                };
                let s = match touched {
                    Owner::Surrounding(s) | Owner::Free(_, s) => *s,
                    Owner::Body(_) => continue,
                };
                self.touching[s * (n + 1) + b] = true;
                self.touching[s * (n + 1) + n] = true;
            }
        }
    }

    /// Whether two colliders are closer than [`TOUCH_GAP`] (0 when they overlap).
    fn touching_now(&self, a: ColliderHandle, b: ColliderHandle) -> bool {
        let (a, b) = (&self.world.colliders[a], &self.world.colliders[b]);
        rapier3d::parry::query::distance(a.position(), a.shape(), b.position(), b.shape())
            .is_ok_and(|d| d.distance < TOUCH_GAP)
    }

    /// Whether any body touched surrounding `s` during the last control step.
    pub fn touched(&self, s: usize) -> bool {
        self.touching[s * (self.bodies.len() + 1) + self.bodies.len()]
    }

    /// How many surroundings (the ground, the obstacles, then the free bodies) the robot can touch.
    pub fn surroundings(&self) -> usize {
        self.surroundings
    }

    /// An effort channel's torque (N·m, or N on a prismatic axis) about axis `i`, between its
    /// child and its parent.
    fn add_axis_torque(&mut self, i: usize, torque: f32) {
        let a = &self.axes[i];
        let world_axis = *self.world.bodies[a.child].rotation() * a.local_axis;
        let (on_child, on_parent) = (world_axis * torque, world_axis * -torque);
        let (child, parent, angular) = (a.child, a.parent, a.angular);
        if angular {
            self.world.bodies[child].add_torque(on_child, true);
            self.world.bodies[parent].add_torque(on_parent, true);
        } else {
            self.world.bodies[child].add_force(on_child, true);
            self.world.bodies[parent].add_force(on_parent, true);
        }
    }

    /// Per axis, what its motor was driven to in the last step and its torque bound (0 when
    /// off, the set point then the axis's angle): what an open-loop replay elsewhere (MuJoCo,
    /// docs/mujoco.md) feeds its servos.
    pub fn setpoints(&self) -> impl Iterator<Item = f64> + '_ {
        self.axes
            .iter()
            .flat_map(|a| [f64::from(a.driven.0), f64::from(a.driven.1)])
    }

    /// Every sensor's value, in the order of [`Robot::sensors`].
    pub fn sensors(&self, out: &mut Vec<f64>) {
        out.clear();
        for (i, h) in self.bodies.iter().enumerate() {
            let b = &self.world.bodies[*h];
            let (p, v, w) = (b.translation(), b.linvel(), b.angvel());
            let (roll, pitch, _) = self.euler(i);
            let up = *b.rotation() * Vector::Z;
            let tilt = up.z.clamp(-1.0, 1.0).acos();
            out.extend([p.x, p.y, p.z, v.x, v.y, v.z].map(f64::from));
            out.extend([roll, pitch, self.yaw[i]]);
            out.extend([w.x, w.y, w.z, tilt].map(f64::from));
            out.push(f64::from(self.clearance(i)));
        }
        for a in &self.axes {
            let (q, v) = self.axis_state(a);
            out.extend([f64::from(q), f64::from(v)]);
        }
        let (com, com_velocity) = self.centre_of_mass();
        out.extend([com.x, com.y, com.z].map(f64::from));
        for p in &self.probes {
            let (point, velocity) = match p.body {
                Some(i) => {
                    let body = &self.world.bodies[self.bodies[i]];
                    let point = body.position().transform_point(p.point);
                    (point, body.velocity_at_point(point))
                }
                None => (com, com_velocity),
            };
            let (origin, axes, ref_velocity) = match p.frame {
                Frame::Body(i, offset) => {
                    let r = &self.world.bodies[self.bodies[i]];
                    let origin = r.position().transform_point(offset);
                    (origin, *r.rotation(), r.velocity_at_point(origin))
                }
                Frame::Fixed(origin) => (origin, Rotation::IDENTITY, Vector::ZERO),
            };
            let rel = axes.inverse() * (point - origin);
            let vel = axes.inverse() * (velocity - ref_velocity);
            out.extend([rel.x, rel.y, rel.z, rel.length()].map(f64::from));
            out.extend([vel.x, vel.y, vel.z].map(f64::from));
        }
        let n = self.bodies.len();
        for s in 0..self.surroundings {
            for b in 0..=n {
                out.push(if self.touching[s * (n + 1) + b] {
                    1.0
                } else {
                    0.0
                });
            }
        }
    }

    /// The height of the lowest point of body `i`'s shape above the ground's plane (along its
    /// normal; negative when it sinks in).
    fn clearance(&self, i: usize) -> f32 {
        let c = &self.world.colliders[self.colliders[i]];
        let n = self.ground_normal;
        let lowest = match c.shape().as_support_map() {
            Some(shape) => shape.support_point(c.position(), -n),
            None => c.compute_aabb().mins,
        };
        (lowest - self.ground_point).dot(n)
    }

    /// The robot's centre of mass and its velocity (world), over its bodies (gimbals excluded).
    fn centre_of_mass(&self) -> (Vector, Vector) {
        let total: f32 = self.masses.iter().sum();
        let (mut p, mut v) = (Vector::ZERO, Vector::ZERO);
        for (h, m) in self.bodies.iter().zip(&self.masses) {
            let b = &self.world.bodies[*h];
            p += b.translation() * *m;
            v += b.linvel() * *m;
        }
        (p / total, v / total)
    }

    /// Body `i`'s pose: position and rotation quaternion (x, y, z, w), for replays.
    pub fn pose(&self, i: usize) -> ([f32; 3], [f32; 4]) {
        let b = &self.world.bodies[self.bodies[i]];
        let (p, r) = (b.translation(), b.rotation());
        ([p.x, p.y, p.z], [r.x, r.y, r.z, r.w])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `Body::inertia` (what the MJCF export writes) is what rapier gives the body's collider.
    #[test]
    fn the_descriptions_inertias_are_rapiers() {
        let body = |shape, size, radius, length| Body {
            name: "b".into(),
            shape,
            size,
            radius,
            length,
            position: [0.0; 3],
            rotation: [0.0; 3],
            mass: Some(2.5),
            density: 1000.0,
            friction: 1.0,
            fixed: false,
            collides: true,
        };
        for b in [
            body(Shape::Box, Some([0.2, 0.5, 0.9]), None, None),
            body(Shape::Sphere, None, Some(0.3), None),
            body(Shape::Capsule, None, Some(0.05), Some(0.4)),
            body(Shape::Cylinder, None, Some(0.1), Some(0.6)),
        ] {
            let rapier = collider(&b).build().mass_properties().principal_inertia();
            let mut theirs = [rapier.x, rapier.y, rapier.z].map(f64::from);
            let mut ours = b.inertia();
            theirs.sort_by(f64::total_cmp);
            ours.sort_by(f64::total_cmp);
            let close = (0..3).all(|i| (ours[i] - theirs[i]).abs() <= 1e-5 * theirs[i]);
            assert!(close, "{:?}: ours {ours:?}, rapier's {theirs:?}", b.shape);
        }
    }
}
