//! The rigid-body cart-pole in rapier3d: a cart on a prismatic joint along x and a pole on a
//! hinge about z, as one multibody (reduced coordinates, so the joints never drift).
//!
//! y is up. Friction and damping act on the joints' degrees of freedom: the rail has dry
//! (Coulomb) friction `cart_friction · (m_cart + m_pole) · g` (the normal force taken as the
//! weight of both bodies), the hinge viscous damping `hinge_damping` (N·m·s/rad). The bodies
//! carry no colliders: nothing touches anything, so no contact work is done.

use super::State;
use protocol::scene::CartPole;
use rapier3d::prelude::*;

/// A cart-pole world; state is read back from the bodies' poses and velocities.
pub struct Rigid {
    world: PhysicsWorld,
    cart: RigidBodyHandle,
    pole: RigidBodyHandle,
}

/// Nominal cart size (m), for its inertia only: the slider locks the cart's rotations.
const CART_SIZE: [f32; 3] = [0.5, 0.25, 0.3];
/// Pole radius (m), for its inertia about its own axis.
const POLE_RADIUS: f32 = 0.02;

impl Rigid {
    pub fn new(scene: &CartPole, dt: f64, initial: State) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, -(scene.gravity as f32), 0.0);
        world.integration_parameters.dt = dt as f32;

        let (m_c, m_p, l) = (
            scene.cart_mass as f32,
            scene.pole_mass as f32,
            scene.pole_half_length as f32,
        );
        let [a, b, c] = CART_SIZE;
        let cart_inertia = Vector::new(b * b + c * c, a * a + c * c, a * a + b * b) * (m_c / 12.0);
        // A uniform rod of length 2l about its centre: m (2l)² / 12 = m l² / 3 (the classic model's 4/3).
        let across = m_p * l * l / 3.0;
        let pole_inertia = Vector::new(across, m_p * POLE_RADIUS * POLE_RADIUS / 2.0, across);

        let ground = world.insert_body(RigidBodyBuilder::fixed());
        let cart = world.insert_body(
            RigidBodyBuilder::dynamic()
                .can_sleep(false)
                .additional_mass_properties(MassProperties::new(Vector::ZERO, m_c, cart_inertia)),
        );
        let pole = world.insert_body(
            RigidBodyBuilder::dynamic()
                .can_sleep(false)
                .translation(Vector::new(0.0, l, 0.0))
                .additional_mass_properties(MassProperties::new(Vector::ZERO, m_p, pole_inertia)),
        );
        let slider = world
            .insert_multibody_joint(ground, cart, PrismaticJointBuilder::new(Vector::X))
            .expect("ground -> cart is a valid chain");
        // About -z, so the hinge coordinate grows as the pole leans towards +x: it is θ.
        let hinge = world
            .insert_multibody_joint(
                cart,
                pole,
                RevoluteJointBuilder::new(-Vector::Z).local_anchor2(Vector::new(0.0, -l, 0.0)),
            )
            .expect("cart -> pole is a valid chain");

        let (mb, slider_link) = world
            .multibody_joints
            .get_mut(slider)
            .expect("slider just inserted");
        let x_dof = mb.link(slider_link).expect("slider link").assembly_id();
        let (mb, hinge_link) = world
            .multibody_joints
            .get_mut(hinge)
            .expect("hinge just inserted");
        let theta_dof = mb.link(hinge_link).expect("hinge link").assembly_id();

        // Replace rapier's default stabilising damping (0.1 on angular DoFs) by the job's.
        mb.damping_mut().fill(0.0);
        mb.damping_mut()[theta_dof] = scene.hinge_damping as f32;
        mb.frictions_mut().fill(0.0);
        mb.frictions_mut()[x_dof] =
            (scene.cart_friction * (scene.cart_mass + scene.pole_mass) * scene.gravity) as f32;

        let mut q = vec![0.0; mb.ndofs()];
        q[x_dof] = initial.x as f32;
        q[theta_dof] = initial.theta as f32;
        mb.apply_displacements(&q);
        let mut v = mb.generalized_velocity_mut();
        v[x_dof] = initial.x_dot as f32;
        v[theta_dof] = initial.theta_dot as f32;
        mb.forward_kinematics(&world.bodies, false);
        mb.update_rigid_bodies(&mut world.bodies, true);

        let mut rigid = Self { world, cart, pole };
        rigid.set_body_velocities(initial, l);
        rigid
    }

    /// The bodies' own velocities, consistent with the generalised ones of `initial`.
    fn set_body_velocities(&mut self, initial: State, l: f32) {
        let r = Vector::new(
            l * (initial.theta as f32).sin(),
            l * (initial.theta as f32).cos(),
            0.0,
        );
        let omega = Vector::new(0.0, 0.0, -(initial.theta_dot as f32));
        let cart_v = Vector::new(initial.x_dot as f32, 0.0, 0.0);
        self.world.bodies[self.cart].set_linvel(cart_v, false);
        self.world.bodies[self.pole].set_linvel(cart_v + omega.cross(r), false);
        self.world.bodies[self.pole].set_angvel(omega, false);
    }

    pub fn state(&self) -> State {
        let cart = &self.world.bodies[self.cart];
        let pole = &self.world.bodies[self.pole];
        let up = *pole.rotation() * Vector::Y;
        State {
            x: f64::from(cart.translation().x),
            x_dot: f64::from(cart.linvel().x),
            theta: f64::from(up.x.atan2(up.y)),
            theta_dot: -f64::from(pole.angvel().z),
        }
    }

    /// One rapier step with `force` on the cart (reset first: rapier's forces persist);
    /// `None` if the force does not fit an f32 or rapier quarantined a body (non-finite state).
    pub fn step(&mut self, force: f64) -> Option<State> {
        let f = force as f32;
        if !f.is_finite() {
            return None;
        }
        let cart = &mut self.world.bodies[self.cart];
        cart.reset_forces(false);
        cart.add_force(Vector::new(f, 0.0, 0.0), false);
        self.world.step();
        self.world.quarantine().is_empty().then(|| self.state())
    }
}
