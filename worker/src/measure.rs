//! What a robot episode measures as it runs: the named reductions, the fall check and the gait
//! (distance, drift, footsteps, step length, clearance), each resolved to sensor indices once
//! and updated per step.

use protocol::robot::Robot;
use protocol::scene::{Fall, Gait, MeasurementSpec, Reduce, RobotScene, GAIT_MEASUREMENTS};

/// A robot episode's measurements as it runs: the named reductions, the fall and the gait.
pub(crate) struct Meters<'a> {
    reductions: Vec<(&'a str, Reduction)>,
    fall: Option<FallCheck>,
    gait: Option<GaitMeter>,
}

impl<'a> Meters<'a> {
    /// The scene's measurements, its fall and its gait; `names` the sensors, `values` the start
    /// state's.
    pub(crate) fn new(
        scene: &'a RobotScene,
        model: &Robot,
        names: &[&str],
        dt: f64,
        values: &[f64],
    ) -> Self {
        let index = |name: &str| names.iter().position(|n| *n == name);
        let reductions = scene
            .spec
            .measurements
            .iter()
            .map(|(name, m)| {
                let sensor = index(&m.sensor).expect("validated: measurements name sensors");
                (name.as_str(), Reduction::new(m, sensor, dt, values))
            })
            .collect();
        let bodies = || model.bodies.iter().map(|b| b.name.as_str());
        Meters {
            reductions,
            fall: scene
                .spec
                .fall
                .as_ref()
                .map(|f| FallCheck::new(f, bodies(), index)),
            gait: scene
                .spec
                .gait
                .as_ref()
                .map(|g| GaitMeter::new(g, dt, index, values)),
        }
    }

    /// Takes in the state after step `taken` (1-based); `true` when a fall ends the episode.
    pub(crate) fn update(&mut self, taken: u32, values: &[f64]) -> bool {
        for (_, r) in &mut self.reductions {
            r.update(taken, values);
        }
        if let Some(g) = &mut self.gait {
            g.update(values);
        }
        self.fall.as_mut().is_some_and(|f| f.update(taken, values))
    }

    /// The episode's measurements after `taken` steps, in the order of `Scene::measurements`;
    /// `end` the last state's sensors.
    pub(crate) fn measurements(
        &self,
        end: &[f64],
        taken: u32,
        dt: f64,
        touched: bool,
    ) -> Vec<(String, f64)> {
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        let fallen_at = self.fall.as_ref().and_then(|f| f.fallen_at);
        let mut out: Vec<(String, f64)> = vec![
            ("time".into(), f64::from(taken) * dt),
            ("steps".into(), f64::from(taken)),
            ("fallen".into(), flag(fallen_at.is_some())),
            (
                "fall_time".into(),
                f64::from(fallen_at.unwrap_or(taken)) * dt,
            ),
            ("touched".into(), flag(touched)),
        ];
        if let Some(g) = &self.gait {
            out.extend(g.measurements(end).map(|(n, v)| (n.to_string(), v)));
        }
        out.extend(
            self.reductions
                .iter()
                .map(|(name, r)| (name.to_string(), r.value(end, taken))),
        );
        out
    }
}

/// A measurement's running reduction over the states from its `from` on, times its scale.
pub(crate) struct Reduction {
    sensor: usize,
    reduce: Reduce,
    scale: f64,
    /// The first state reduced (0: the start state, k: the state after step k), and the last.
    from: u32,
    to: u32,
    start: f64,
    /// The last state reduced, when it comes before the episode's end (a `to`).
    last: Option<f64>,
    /// Over the states after a step, from `from` on (the start state is never summed).
    sum: f64,
    summed: u32,
    max: f64,
    min: f64,
}

impl Reduction {
    /// `sensor` is `spec.sensor`'s index in `values`, the start state's sensors.
    pub(crate) fn new(spec: &MeasurementSpec, sensor: usize, dt: f64, values: &[f64]) -> Self {
        let v = values[sensor];
        Reduction {
            sensor,
            reduce: spec.reduce,
            scale: spec.scale,
            from: spec.from_step(dt),
            to: spec.to_step(dt),
            start: v,
            // With a `to`, the start state may be the last one reduced.
            last: (spec.to.is_some() && spec.from_step(dt) == 0).then_some(v),
            sum: 0.0,
            summed: 0,
            max: v,
            min: v,
        }
    }

    /// Takes in the state after step `taken` (1-based).
    pub(crate) fn update(&mut self, taken: u32, values: &[f64]) {
        if taken < self.from || taken > self.to {
            return;
        }
        let v = values[self.sensor];
        if self.to != u32::MAX {
            self.last = Some(v);
        }
        if taken == self.from {
            (self.start, self.max, self.min) = (v, v, v);
        } else {
            self.max = self.max.max(v);
            self.min = self.min.min(v);
        }
        self.sum += v;
        self.summed += 1;
    }

    /// The measurement after `taken` steps, `end` the last state's sensors.
    pub(crate) fn value(&self, end: &[f64], taken: u32) -> f64 {
        let end = self.last.unwrap_or(end[self.sensor]);
        let v = if taken < self.from {
            // The episode ended before `from`: the last state alone.
            match self.reduce {
                Reduce::Delta => 0.0,
                _ => end,
            }
        } else {
            match self.reduce {
                Reduce::End => end,
                Reduce::Start => self.start,
                Reduce::Delta => end - self.start,
                Reduce::Sum => self.sum,
                Reduce::Mean if self.summed == 0 => self.start,
                Reduce::Mean => self.sum / f64::from(self.summed),
                Reduce::Max => self.max,
                Reduce::Min => self.min,
            }
        };
        v * self.scale
    }
}

/// The fall criteria of `scene.fall`, resolved to sensor indices.
pub(crate) struct FallCheck {
    below: Option<f64>,
    tilt: Option<f64>,
    z_sensor: usize,
    tilt_sensor: usize,
    /// `<body>.touches.ground` of every body not in `may_touch` (empty without `may_touch`).
    forbidden: Vec<usize>,
    stop: bool,
    /// The step after which the robot was first found fallen.
    fallen_at: Option<u32>,
}

impl FallCheck {
    /// `index` finds a sensor by name; `bodies` are the robot's bodies.
    pub(crate) fn new<'a>(
        fall: &Fall,
        bodies: impl Iterator<Item = &'a str>,
        index: impl Fn(&str) -> Option<usize>,
    ) -> Self {
        let sensor = |name: String| index(&name).expect("validated: the fall names bodies");
        let forbidden = match &fall.may_touch {
            None => Vec::new(),
            Some(may) => bodies
                .filter(|b| !may.iter().any(|m| m == b))
                .map(|b| sensor(format!("{b}.touches.ground")))
                .collect(),
        };
        FallCheck {
            below: fall.below,
            tilt: fall.tilt,
            z_sensor: sensor(format!("{}.z", fall.body)),
            tilt_sensor: sensor(format!("{}.tilt", fall.body)),
            forbidden,
            stop: fall.stop,
            fallen_at: None,
        }
    }

    /// Checks the state after step `taken`; `true` when the episode must end here (the first
    /// fall, with `stop`).
    pub(crate) fn update(&mut self, taken: u32, values: &[f64]) -> bool {
        if self.fallen_at.is_some() {
            return false;
        }
        let down = self.below.is_some_and(|b| values[self.z_sensor] < b)
            || self.tilt.is_some_and(|a| values[self.tilt_sensor] > a)
            || self.forbidden.iter().any(|&s| values[s] != 0.0);
        if down {
            self.fallen_at = Some(taken);
        }
        down && self.stop
    }
}

/// One foot after one control step, as the footstep counter takes it in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Foot {
    /// Whether it touched the ground during the step (`<foot>.touches.ground`).
    pub touches: bool,
    /// Its sole's height above the ground (`<foot>.clearance`, m).
    pub clearance: f64,
    /// Its position along the walking direction (`<foot>.x`, m).
    pub x: f64,
}

/// Counts alternating footsteps from two feet, one control step at a time.
///
/// A foot's *touch-down* is a step on which it touches the ground after at least `airborne`
/// seconds (and at least one step) of consecutive steps without contact; a foot is airborne
/// only once it has touched the ground, so a robot that starts in the air and lands has taken
/// no step. A touch-down is a *step* when, while the foot was off the ground, its sole rose at
/// least `lift` m above the ground (the highest clearance of the steps off it), and it lands at
/// least `advance` m ahead (+x) of where it left (its x on the last step it touched): a heel
/// raised on a planted toe, a shuffle, a foot lifted and put back, or one stepping back, takes
/// none. A step counts when the
/// other foot made the previous counted one (or none was counted yet), and at most one counts
/// per control step: both feet landing together count once.
#[derive(Debug, Clone, PartialEq)]
pub struct Footsteps {
    /// Steps without contact that make a foot airborne.
    need: u32,
    /// The sole's rise and the advance a step needs (m).
    lift: f64,
    advance: f64,
    /// Per foot: consecutive steps without contact since its last contact (`None` before its first).
    off: [Option<u32>; 2],
    /// Per foot: its x when it last touched, and its highest clearance since.
    left_at: [f64; 2],
    highest: [f64; 2],
    /// The foot that made the last counted step.
    last: Option<usize>,
    count: u32,
    /// Over the counted steps: the sum of their advances and of their highest clearances.
    advanced: f64,
    cleared: f64,
}

impl Footsteps {
    /// A counter for control steps of `dt` s, feet airborne after `airborne` s off the ground,
    /// a step's sole rising at least `lift` m and landing at least `advance` m ahead.
    pub fn new(airborne: f64, lift: f64, advance: f64, dt: f64) -> Self {
        // Steps to within 1e-9 of a step, so that 0.1 s at 1/30 s is 3 steps.
        let need = (airborne / dt - 1e-9).ceil().max(1.0) as u32;
        Footsteps {
            need,
            lift,
            advance,
            off: [None, None],
            left_at: [0.0; 2],
            highest: [f64::NEG_INFINITY; 2],
            last: None,
            count: 0,
            advanced: 0.0,
            cleared: 0.0,
        }
    }

    /// Takes in one control step: each foot during and after it.
    pub fn update(&mut self, feet: [Foot; 2]) {
        let mut counted = false;
        for (i, foot) in feet.into_iter().enumerate() {
            if !foot.touches {
                if let Some(n) = &mut self.off[i] {
                    *n = n.saturating_add(1);
                    self.highest[i] = self.highest[i].max(foot.clearance);
                }
                continue;
            }
            let down = self.off[i].is_some_and(|n| n >= self.need);
            let (advance, highest) = (foot.x - self.left_at[i], self.highest[i]);
            let step = down && highest >= self.lift && advance >= self.advance;
            (self.off[i], self.left_at[i], self.highest[i]) = (Some(0), foot.x, f64::NEG_INFINITY);
            if step && !counted && self.last != Some(i) {
                self.count += 1;
                self.advanced += advance;
                self.cleared += highest;
                self.last = Some(i);
                counted = true;
            }
        }
    }

    /// The steps counted so far.
    pub fn count(&self) -> u32 {
        self.count
    }

    /// The mean advance (m) of the counted steps; 0 when none.
    pub fn step_length(&self) -> f64 {
        self.mean(self.advanced)
    }

    /// The mean (m) of the counted steps' highest sole clearances; 0 when none.
    pub fn clearance(&self) -> f64 {
        self.mean(self.cleared)
    }

    fn mean(&self, sum: f64) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            sum / f64::from(self.count)
        }
    }
}

/// The gait measurements of `scene.gait`, resolved to sensor indices.
pub(crate) struct GaitMeter {
    x: usize,
    y: usize,
    /// Per foot: its `touches.ground`, `clearance` and `x` sensors.
    feet: [[usize; 3]; 2],
    start: (f64, f64),
    steps: Footsteps,
}

impl GaitMeter {
    /// `index` finds a sensor by name; `values` are the start state's sensors.
    pub(crate) fn new(
        gait: &Gait,
        dt: f64,
        index: impl Fn(&str) -> Option<usize>,
        values: &[f64],
    ) -> Self {
        let sensor = |name: String| index(&name).expect("validated: the gait names bodies");
        let (x, y) = (
            sensor(format!("{}.x", gait.body)),
            sensor(format!("{}.y", gait.body)),
        );
        let foot = |i: usize| {
            let f = &gait.feet[i];
            ["touches.ground", "clearance", "x"].map(|q| sensor(format!("{f}.{q}")))
        };
        GaitMeter {
            x,
            y,
            feet: [foot(0), foot(1)],
            start: (values[x], values[y]),
            steps: Footsteps::new(gait.airborne, gait.lift, gait.advance, dt),
        }
    }

    /// Takes in the state after a step.
    pub(crate) fn update(&mut self, values: &[f64]) {
        self.steps
            .update(self.feet.map(|[touches, clearance, x]| Foot {
                touches: values[touches] != 0.0,
                clearance: values[clearance],
                x: values[x],
            }));
    }

    /// The [`GAIT_MEASUREMENTS`], `end` the last state's sensors.
    pub(crate) fn measurements(&self, end: &[f64]) -> [(&'static str, f64); 5] {
        let [distance, drift, footsteps, step_length, clearance] = GAIT_MEASUREMENTS;
        [
            (distance, end[self.x] - self.start.0),
            (drift, end[self.y] - self.start.1),
            (footsteps, f64::from(self.steps.count())),
            (step_length, self.steps.step_length()),
            (clearance, self.steps.clearance()),
        ]
    }
}
