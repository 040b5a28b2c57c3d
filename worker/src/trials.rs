//! Randomised trial conditions (`[trials]`, docs/trials.md): what an episode's evaluation seed
//! draws — [`Conditions`], constant over the episode — and the per-step sensor noise, sensor
//! delay, actuator noise and push ([`Perturbations`]) that an episode runs under.
//!
//! Every draw comes from ChaCha8 seeded with the evaluation seed: the conditions from stream
//! [`CONDITIONS_STREAM`], in the order of [`Conditions::draw`]; the per-step noise from stream
//! [`NOISE_STREAM`], so that however many noise values an episode draws, its conditions stay
//! the same. Stream 0 is the cart-pole's start-state noise (`initial_noise`), as without trials.

use crate::executor::{AxisCommand, Output};
use protocol::robot::Robot;
use protocol::scene::{CartPole, Scene};
use protocol::trials::{SensorKind, TrialsSpec};
use protocol::Job;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

/// The ChaCha8 stream of the episode-constant draws.
pub const CONDITIONS_STREAM: u64 = 1;
/// The ChaCha8 stream of the per-step noise.
pub const NOISE_STREAM: u64 = 2;

/// Steps to within 1e-9 of a step, as a measurement's `from`: a push at 0.5 s acts over the
/// step at 15 · (1/30) s.
const TIME_EPS: f64 = 1e-9;

/// The push an episode draws (`[trials] push`).
#[derive(Debug, Clone, PartialEq)]
pub struct PushDrawn {
    /// The body pushed: its index among the description's bodies.
    pub body: usize,
    /// Seconds: the time drawn in [from, to].
    pub time: f64,
    /// The control step the push acts over: the first at or after `time` (never, when the
    /// episode is shorter).
    pub step: u32,
    /// N·s, drawn in `impulse`.
    pub impulse: f64,
    /// Degrees from +x towards +y, drawn in [0, 360).
    pub direction: f64,
}

/// One episode's conditions, drawn from its evaluation seed by [`Conditions::draw`]. What the
/// `[trials]` table does not vary keeps its nominal value (empty vectors: every scale 1, every
/// start angle 0).
#[derive(Debug, Clone, PartialEq)]
pub struct Conditions {
    /// Per body, in the description's order (a cart-pole: the cart, then the pole): the scale of
    /// its mass.
    pub mass: Vec<f64>,
    /// The ground's friction coefficient, replacing the description's.
    pub friction: Option<f64>,
    /// Degrees: the ground's tilt and the direction it descends in (from +x towards +y),
    /// replacing the description's; `None` when `slope` is not varied.
    pub slope: Option<[f64; 2]>,
    /// Per joint axis, in the order of `Robot::axes`: the angle (rad, m on a slide) its motor
    /// holds from the start instead of 0, for an axis that starts held.
    pub start: Vec<f64>,
    /// Per joint axis: the scale of its torque limits (the description's and the actions').
    pub motor: Vec<f64>,
    pub push: Option<PushDrawn>,
    /// Control steps the controller's sensors lag behind.
    pub delay: u32,
    /// The description's ground friction (the nominal value for [`Self::values`]); NaN for a
    /// cart-pole.
    nominal_friction: f64,
}

/// A draw uniform in `[lo, hi]`.
fn uniform(rng: &mut ChaCha8Rng, [lo, hi]: [f64; 2]) -> f64 {
    rng.random_range(lo..=hi)
}

/// A standard normal draw: Box–Muller's cosine branch, from two uniforms (libm, so that every
/// platform draws the same).
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u = 1.0 - rng.random::<f64>(); // (0, 1]: a finite logarithm
    let v: f64 = rng.random();
    (-2.0 * libm::log(u)).sqrt() * libm::cos(std::f64::consts::TAU * v)
}

impl Conditions {
    /// The names of [`Self::values`], for a CSV of trials.
    pub const COLUMNS: [&'static str; 10] = [
        "mass",
        "friction",
        "slope",
        "downhill",
        "start_jitter",
        "motor",
        "push_time",
        "push_impulse",
        "push_direction",
        "delay",
    ];

    /// The conditions of the episode with evaluation seed `seed` of `job`, under `spec` (the
    /// job's `[trials]`). Drawn from ChaCha8 seeded with `seed`, stream [`CONDITIONS_STREAM`],
    /// in this order, each only when its key is set: `mass` (one scale per body, in the
    /// description's order; a cart-pole's cart, then its pole), `friction`, `slope` (the tilt
    /// in [0, slope], then the downhill direction in [0, 360)), `start_jitter` (one angle in
    /// ±jitter per joint axis, in axis order), `motor` (one scale per axis), `push` (its time,
    /// its impulse, its direction), `delay`.
    pub fn draw(spec: &TrialsSpec, job: &Job, seed: u64) -> Conditions {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(CONDITIONS_STREAM);
        let robot = match job.scene() {
            Scene::Robot(r) => Some(&r.robot),
            Scene::CartPole(_) | Scene::Channels(_) => None,
        };
        let (bodies, axes) = robot.map_or((2, 0), |r| (r.bodies.len(), r.axes().len()));
        let mut each = |n: usize, range: Option<[f64; 2]>| -> Vec<f64> {
            range.map_or(Vec::new(), |r| {
                (0..n).map(|_| uniform(&mut rng, r)).collect()
            })
        };
        let mass = each(bodies, spec.mass);
        let friction = spec.friction.map(|r| uniform(&mut rng, r));
        let slope = spec.slope.map(|s| {
            let tilt = uniform(&mut rng, [0.0, s]);
            [tilt, rng.random_range(0.0..360.0)]
        });
        let start = spec.start_jitter.map_or(Vec::new(), |j| {
            (0..axes).map(|_| uniform(&mut rng, [-j, j])).collect()
        });
        let motor = spec.motor.map_or(Vec::new(), |r| {
            (0..axes).map(|_| uniform(&mut rng, r)).collect()
        });
        let push = spec.push.as_ref().map(|p| {
            let time = uniform(&mut rng, [p.from, p.to]);
            let impulse = uniform(&mut rng, p.impulse);
            let direction = rng.random_range(0.0..360.0);
            let body = robot.and_then(|r| r.bodies.iter().position(|b| b.name == p.body));
            PushDrawn {
                body: body.expect("validated: the push names a body"),
                time,
                step: (time / job.dt() - TIME_EPS).ceil().max(0.0) as u32,
                impulse,
                direction,
            }
        });
        let delay = spec.delay.map_or(0, |[lo, hi]| rng.random_range(lo..=hi));
        Conditions {
            mass,
            friction,
            slope,
            start,
            motor,
            push,
            delay,
            nominal_friction: robot.map_or(f64::NAN, |r| r.ground.friction),
        }
    }

    /// The conditions as numbers, named by [`Self::COLUMNS`]: the mean mass scale, the ground's
    /// friction, slope and downhill (degrees), the mean |start angle|, the mean motor scale, the
    /// push's time (s), impulse (N·s) and direction (degrees), the delay (steps). What is not
    /// varied has its nominal value (mass and motor 1, the description's friction, slope,
    /// start angles, impulse and delay 0); NaN where there is none (a cart-pole's friction, the
    /// time and direction of no push).
    pub fn values(&self) -> [f64; 10] {
        let mean = |v: &[f64], none: f64| {
            if v.is_empty() {
                none
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        let starts: Vec<f64> = self.start.iter().map(|a| a.abs()).collect();
        let [slope, downhill] = self.slope.unwrap_or([0.0, 0.0]);
        let p = self.push.as_ref();
        [
            mean(&self.mass, 1.0),
            self.friction.unwrap_or(self.nominal_friction),
            slope,
            downhill,
            mean(&starts, 0.0),
            mean(&self.motor, 1.0),
            p.map_or(f64::NAN, |p| p.time),
            p.map_or(0.0, |p| p.impulse),
            p.map_or(f64::NAN, |p| p.direction),
            f64::from(self.delay),
        ]
    }

    /// `model` under these conditions: each body's mass scaled, the ground's friction and
    /// slope replaced.
    pub fn robot(&self, model: &Robot) -> Robot {
        let mut varied = model.clone();
        for (b, scale) in varied.bodies.iter_mut().zip(&self.mass) {
            b.mass = Some(b.mass() * scale);
        }
        if let Some(f) = self.friction {
            varied.ground.friction = f;
        }
        if let Some([slope, downhill]) = self.slope {
            (varied.ground.slope, varied.ground.downhill) = (slope, downhill);
        }
        varied
    }

    /// `scene` under these conditions: the cart's and the pole's masses scaled.
    pub fn cart_pole(&self, scene: &CartPole) -> CartPole {
        let mut varied = scene.clone();
        if let [cart, pole] = self.mass[..] {
            varied.cart_mass *= cart;
            varied.pole_mass *= pole;
        }
        varied
    }
}

/// What an episode under trial conditions meets step by step: the sensors the controller reads
/// (with noise, delayed), the commands the actuators receive (with noise), and the push.
pub(crate) struct Perturbations {
    rng: ChaCha8Rng,
    /// Per sensor: the standard deviation of its noise.
    sensor_sigma: Vec<f64>,
    target_sigma: f64,
    effort_sigma: f64,
    /// Per channel: for a target channel, the axis's `.adjust` channel, which shifts the set
    /// point its held angle's noise goes to.
    adjust: Vec<Option<usize>>,
    delay: usize,
    /// The readings of the last `delay + 1` steps, the oldest first.
    history: VecDeque<Vec<f64>>,
    outputs: Vec<Output>,
    /// The push: its step, body and force (N, world).
    push: Option<(u32, usize, [f64; 3])>,
}

impl Perturbations {
    /// The perturbations of the episode with evaluation seed `seed` under `spec` and its drawn
    /// `conditions`.
    pub(crate) fn new(spec: &TrialsSpec, job: &Job, conditions: &Conditions, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(NOISE_STREAM);
        let scene = job.scene();
        let sensor_sigma = scene
            .sensors()
            .iter()
            .map(|s| spec.sensor_noise.sigma(SensorKind::of(s)))
            .collect();
        let channels = scene.channels();
        let adjust = channels
            .iter()
            .map(|(name, _)| {
                let adjust = format!("{name}.adjust");
                channels.iter().position(|(c, _)| *c == adjust)
            })
            .collect();
        let push = conditions.push.as_ref().map(|p| {
            let (a, f) = (p.direction.to_radians(), p.impulse / job.dt());
            (p.step, p.body, [f * a.cos(), f * a.sin(), 0.0])
        });
        Perturbations {
            rng,
            sensor_sigma,
            target_sigma: spec.actuator_noise.target,
            effort_sigma: spec.actuator_noise.effort,
            adjust,
            delay: conditions.delay as usize,
            history: VecDeque::with_capacity(conditions.delay as usize + 1),
            outputs: Vec::with_capacity(channels.len()),
            push,
        }
    }

    /// What the controller reads at this control step, given the sensors' true `values` now:
    /// each sensor plus Gaussian noise of its kind's σ (drawn now), as read `delay` steps ago
    /// (the start state's reading before that).
    pub(crate) fn sense(&mut self, values: &[f64]) -> &[f64] {
        let mut reading = if self.history.len() > self.delay {
            self.history.pop_front().expect("not empty")
        } else {
            Vec::with_capacity(values.len())
        };
        reading.clear();
        reading.extend_from_slice(values);
        for (v, sigma) in reading.iter_mut().zip(&self.sensor_sigma) {
            if *sigma > 0.0 {
                *v += sigma * gaussian(&mut self.rng);
            }
        }
        self.history.push_back(reading);
        self.history.front().expect("just pushed")
    }

    /// What the actuators receive of the executor's `outputs`: an effort channel an action
    /// drove this step (`driven`) plus Gaussian noise of σ `effort`; a held target plus noise
    /// of σ `target` (rad) on its axis's set point (added to its `.adjust` channel). A channel
    /// no action drives, and a free axis, get none.
    pub(crate) fn actuate(&mut self, outputs: &[Output], driven: &[bool]) -> &[Output] {
        self.outputs.clear();
        self.outputs.extend_from_slice(outputs);
        for c in 0..outputs.len() {
            match outputs[c] {
                Output::Effort(_) if driven[c] && self.effort_sigma > 0.0 => {
                    let noise = self.effort_sigma * gaussian(&mut self.rng);
                    self.outputs[c] = Output::Effort(self.outputs[c].effort() + noise);
                }
                Output::Target(AxisCommand::Hold { .. }) if self.target_sigma > 0.0 => {
                    if let Some(a) = self.adjust[c] {
                        let noise = self.target_sigma * gaussian(&mut self.rng);
                        self.outputs[a] = Output::Effort(self.outputs[a].effort() + noise);
                    }
                }
                _ => {}
            }
        }
        &self.outputs
    }

    /// The push to apply over control step `step` (0-based): the body and the force (N).
    pub(crate) fn push(&self, step: u32) -> Option<(usize, [f64; 3])> {
        self.push
            .filter(|(at, _, _)| *at == step)
            .map(|(_, body, force)| (body, force))
    }
}
