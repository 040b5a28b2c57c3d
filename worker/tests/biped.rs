//! The biped of Chapter 6 (scenarios/robots/biped.toml, scenarios/biped.toml): it stands on held
//! motors, its mirrored actions drive the right side with the signs a mirror needs, a hand-made
//! b1 shifts its weight onto the right foot, and its impulse-jointed arms hold their targets.

use protocol::network::ActionKind;
use protocol::robot::Robot;
use protocol::scene::Scene;
use protocol::Job;

mod common;

use common::{column, measurement, repo_job as job};
use worker::measure::{Foot, Footsteps};

fn robot(job: &Job) -> &Robot {
    match job.scene() {
        Scene::Robot(r) => &r.robot,
        _ => panic!("not a robot job"),
    }
}

/// The midpoint of every gene's initialisation interval: the guided start of the job.
fn midpoints(job: &Job) -> Vec<f64> {
    job.layout()
        .genes()
        .iter()
        .map(|g| (g.init.lo + g.init.hi) / 2.0)
        .collect()
}

#[test]
fn the_biped_stands_for_10_s_holding_its_start_pose() {
    let job = job("tests/jobs/biped-stand.toml");
    let e = worker::evaluate(&job, &[], 0, 0).unwrap();
    eprintln!("biped stand: {:?}", e.measurements);
    assert_eq!((e.steps, measurement(&e, "fallen")), (300, 0.0));
    for m in ["x", "y", "z"] {
        assert!(
            measurement(&e, m).abs() < 0.002,
            "hip {m} drifts: {:?}",
            e.measurements
        );
    }
    assert!(measurement(&e, "yaw").abs() < 0.01, "{:?}", e.measurements);
    assert!(measurement(&e, "tilt_high") < 0.01, "{:?}", e.measurements);
    assert!(
        measurement(&e, "head_tilt_high") < 0.01,
        "{:?}",
        e.measurements
    );
    // The gentle shoulder servos (300 N·m/rad) let the outstretched arms sag a little.
    assert!(
        measurement(&e, "arm_drop").abs() < 0.08,
        "{:?}",
        e.measurements
    );
}

/// The other side's name: `l_hip.axis1` <-> `r_hip.axis1`, `com_l.y` <-> `com_r.y`.
fn other_side(name: &str) -> String {
    name.replace("l_", "L_")
        .replace("r_", "l_")
        .replace("L_", "r_")
        .replace("com_l", "com_X")
        .replace("com_r", "com_l")
        .replace("com_X", "com_r")
}

/// A mirror through the biped's sagittal (x-z) plane keeps a turn about y and flips a turn
/// about x or z; with both sides' axes along the same world directions, a right action must
/// mirror its left twin with sign +1 for an axis along y and -1 otherwise.
fn mirror_sign(robot: &Robot, channel: &str) -> f64 {
    let (joint, axis) = channel.split_once(".axis").unwrap();
    let k: usize = axis.parse::<usize>().unwrap() - 1;
    let j = robot.joints.iter().find(|j| j.name == joint).unwrap();
    let a = j.axes[k];
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    if (a[1] / n).abs() > 0.99 {
        1.0
    } else {
        -1.0
    }
}

#[test]
fn mirrored_actions_drive_the_right_side_with_the_signs_a_mirror_needs() {
    let job = job("scenarios/biped.toml");
    let robot = robot(&job);
    // Distinct values for every gene, inside their intervals.
    let genome: Vec<f64> = job
        .layout()
        .genes()
        .iter()
        .enumerate()
        .map(|(i, g)| g.init.lo + (g.init.hi - g.init.lo) * (i % 7) as f64 / 6.0)
        .collect();
    let network = job.layout().decode(&genome).unwrap();
    let action = |name: &str| network.actions.iter().find(|a| a.name == name).unwrap();
    let mut mirrors = 0;
    for spec in &job.layout().spec().actions {
        let Some(m) = &spec.mirror else { continue };
        mirrors += 1;
        let (a, twin) = (action(&spec.name), action(&m.of));
        assert_eq!(a.channel, other_side(&twin.channel), "{}", spec.name);
        assert_eq!((a.priority, a.duration), (twin.priority, twin.duration));
        match (&a.kind, &twin.kind) {
            (
                ActionKind::Hold {
                    target,
                    urgency,
                    max_torque,
                },
                ActionKind::Hold {
                    target: t,
                    urgency: u,
                    max_torque: mt,
                },
            ) => {
                let sign = mirror_sign(robot, &twin.channel);
                assert_eq!(
                    m.sign, sign,
                    "{}: the sign a mirror needs on {}",
                    spec.name, a.channel
                );
                assert_eq!(*target, sign * t, "{}", spec.name);
                assert_eq!((urgency, max_torque), (u, mt), "{}", spec.name);
            }
            (
                ActionKind::Pid {
                    input, kp, ki, kd, ..
                },
                ActionKind::Pid {
                    input: i,
                    kp: p,
                    ki: ii,
                    kd: d,
                    ..
                },
            ) => {
                // The input mirrors too (a lateral offset flips with the lateral axis it
                // drives), so the gains keep their sign.
                assert_eq!(*input, other_side(i), "{}", spec.name);
                assert_eq!((m.sign, kp, ki, kd), (1.0, p, ii, d), "{}", spec.name);
            }
            _ => panic!("{} is not of its twin's kind", spec.name),
        }
    }
    // b5 and b6 mirror every action of b3 and b4.
    let count = |sub: &str| {
        job.layout()
            .spec()
            .actions
            .iter()
            .filter(|a| a.subnetwork.as_deref() == Some(sub))
            .count()
    };
    assert_eq!(mirrors, count("b3") + count("b4"));
    assert_eq!((count("b5"), count("b6")), (count("b3"), count("b4")));
}

/// b1 by hand (scenarios/README.md, "biped"): the hip lowered 7.4 cm and moved over the right
/// foot, the pelvis level, both feet flat: per leg hip lateral, hip forward, knee, ankle
/// forward, ankle lateral (rad), from the inverse kinematics of the description.
const B1_BY_HAND: [f64; 10] = [
    -0.2512, 0.1728, 0.3143, -0.1415, -0.2512, // left
    -0.2585, 0.3517, 0.6830, -0.3313, -0.2585, // right
];

#[test]
fn a_hand_made_b1_shifts_the_weight_onto_the_right_foot_without_falling() {
    let job = job("scenarios/biped.toml");
    let mut genome = midpoints(&job);
    let names: Vec<&str> = job
        .layout()
        .genes()
        .iter()
        .map(|g| g.name.as_str())
        .collect();
    assert!(
        names[..10].iter().all(|n| n.starts_with("b1_")),
        "{names:?}"
    );
    genome[..10].copy_from_slice(&B1_BY_HAND);
    let network = job.network(&genome, 0).unwrap();
    let episode = worker::record(&job, &network, 0, 0, job.steps_of(0)).unwrap();
    let e = &episode.evaluation;
    eprintln!("b1 by hand: fitness {} {:?}", e.fitness, e.measurements);
    // Balanced for the whole 200 steps of b1's episode, the right foot within 1 cm (0.16 u) of
    // where it was.
    assert_eq!((e.steps, measurement(e, "fallen")), (200, 0.0));
    let foot = measurement(e, "f_x").hypot(measurement(e, "f_y"));
    assert!(foot < 0.16, "the right foot moved {foot} u");
    // The centre of mass is over the right foot: moved 3.32 u = 0.2125 m (1 u = 0.064 m) to
    // the right, to within a foot's half-width (0.045 m), and the left foot carries nothing.
    let d_c = measurement(e, "d_c") * 0.064;
    assert!((d_c - 0.2125).abs() < 0.045, "d_c {d_c} m");
    let i = episode.columns.iter().position(|c| c == "com_r.y").unwrap();
    let over_right = episode.rows.last().unwrap()[i];
    assert!(
        over_right.abs() < 0.03,
        "centre of mass {over_right} m beside the right foot"
    );
    assert!(e.fitness > 550.0, "{}", e.fitness);
}

#[test]
fn an_impulse_jointed_shoulder_holds_its_target_angle() {
    let stand = common::read("tests/jobs/biped-stand.toml");
    let raise = r#"
[[network.actions]]
name = "raise"
type = "direct"
channel = "l_shoulder.axis3"
target = { fixed = 0.5 }
urgency = { fixed = 1.0 }
max_torque = { fixed = 100.0 }

[[network.vectors]]
from = "root"
to = "raise"
value = { fixed = 0.0 }
"#;
    let text = stand.replace("[network]\n", &format!("[network]\n{raise}"));
    let robot_file = "../../scenarios/robots/biped.toml";
    let description = common::read("scenarios/robots/biped.toml");
    let includes = [(robot_file.to_string(), description)]
        .into_iter()
        .collect();
    let job = Job::parse_with(&text, "tests/jobs/biped-stand.toml", includes).unwrap();
    assert!(
        !robot(&job)
            .joints
            .iter()
            .find(|j| j.name == "l_shoulder")
            .unwrap()
            .multibody,
        "the test is about an impulse joint"
    );
    let network = job.layout().decode(&[]).unwrap();
    let e = worker::record(&job, &network, 0, 0, job.steps_of(0)).unwrap();
    let col = |name: &str| {
        let i = e.columns.iter().position(|c| c == name).unwrap();
        e.rows.iter().map(|r| r[i]).collect::<Vec<_>>()
    };
    let (angle, roll) = (col("l_shoulder.axis3.angle"), col("l_upper_arm.roll"));
    // Axis 3 of the left shoulder turns about +x: the arm rises by the angle, less its sag
    // under gravity (an impulse motor holds a 7 kg arm 0.06 rad low, whatever its stiffness),
    // and the sensor reads the turn the arm made.
    let end = angle.len() - 1;
    assert!((angle[end] - 0.44).abs() < 0.03, "angle {}", angle[end]);
    assert!(
        (roll[end] - angle[end]).abs() < 0.01,
        "roll {} vs angle {}",
        roll[end],
        angle[end]
    );
    assert!(
        angle[15].abs() < angle[end],
        "moving, not jumping: {}",
        angle[15]
    );
    assert_eq!(e.evaluation.steps, 300);
}

/// The standing biped at several physics settings: drift, turn, tilt and cost per episode
/// (scenarios/README.md, "Biped"). `cargo test --release -p worker --test biped -- --ignored
/// --nocapture`.
#[test]
#[ignore = "a measurement, not a check"]
fn settings_for_the_standing_biped() {
    let stand = common::read("tests/jobs/biped-stand.toml");
    let robot_file = "../../scenarios/robots/biped.toml";
    let description = common::read("scenarios/robots/biped.toml");
    for (substeps, iterations) in [(1, 1), (1, 2), (2, 1), (2, 2), (1, 4), (2, 4)] {
        let text = stand
            .replace("substeps = 2", &format!("substeps = {substeps}"))
            .replace(
                "solver_iterations = 2",
                &format!("solver_iterations = {iterations}"),
            );
        let includes = [(robot_file.to_string(), description.clone())]
            .into_iter()
            .collect();
        let job = Job::parse_with(&text, "tests/jobs/biped-stand.toml", includes).unwrap();
        let started = std::time::Instant::now();
        let runs = 5;
        let mut e = None;
        for _ in 0..runs {
            e = Some(worker::evaluate(&job, &[], 0, 0).unwrap());
        }
        let e = e.unwrap();
        let per_episode = started.elapsed().as_secs_f64() / f64::from(runs);
        let m = |n: &str| measurement(&e, n);
        eprintln!(
            "{substeps} x {iterations}: fell {} at {:.1} s, hip drift x {:.1} mm y {:.1} mm, turn {:.4} rad, tilt {:.4} rad; {:.0} ms per episode, {:.0} control steps/s",
            m("fallen"),
            m("fall_time"),
            m("x") * 1e3,
            m("y") * 1e3,
            m("yaw"),
            m("tilt_high"),
            per_episode * 1e3,
            f64::from(e.steps) / per_episode
        );
    }
}

/// The seed-1 champion of scenarios/README.md ("Results"), as its table of evolved genes gives
/// it: targets in degrees (rounded to 0.1°), PID gains as they are.
const SEED_1_CHAMPION: [(&str, f64); 47] = [
    ("b1_shift_l_hip_lat.target", -14.2),
    ("b1_shift_l_hip_fwd.target", 14.4),
    ("b1_shift_l_knee.target", 16.1),
    ("b1_shift_l_ankle_fwd.target", -8.2),
    ("b1_shift_l_ankle_lat.target", -14.9),
    ("b1_shift_r_hip_lat.target", -15.3),
    ("b1_shift_r_hip_fwd.target", 19.7),
    ("b1_shift_r_knee.target", 39.3),
    ("b1_shift_r_ankle_fwd.target", -18.7),
    ("b1_shift_r_ankle_lat.target", -14.9),
    ("a25_waist_centre.kp", -0.045),
    ("b2_lift_l_hip_lat.target", -10.0),
    ("b2_lift_l_hip_fwd.target", 17.3),
    ("b2_lift_l_knee.target", 30.4),
    ("b2_lift_l_ankle_fwd.target", -15.9),
    ("b2_lift_l_ankle_lat.target", -15.3),
    ("b3_swing_l_hip_lat.target", 2.3),
    ("b3_swing_l_hip_fwd.target", 31.1),
    ("b3_swing_l_knee.target", 49.5),
    ("b3_swing_l_ankle_fwd.target", -18.1),
    ("b3_swing_l_ankle_lat.target", 2.0),
    ("b3_swing_r_hip_lat.target", -13.8),
    ("b3_swing_r_hip_fwd.target", 21.3),
    ("b3_swing_r_knee.target", 40.1),
    ("b3_swing_r_ankle_fwd.target", -18.6),
    ("b3_swing_r_ankle_lat.target", -13.6),
    ("b3_land_l_hip_lat.target", 2.0),
    ("b3_land_l_hip_fwd.target", 28.0),
    ("b3_land_l_knee.target", 43.9),
    ("b3_land_l_ankle_fwd.target", -15.2),
    ("b3_land_l_ankle_lat.target", 1.5),
    ("b3_a26_l_ankle_level.kp", -0.148),
    ("b4_shift_l_hip_lat.target", 13.6),
    ("b4_shift_l_hip_fwd.target", 20.8),
    ("b4_shift_l_knee.target", 39.9),
    ("b4_shift_l_ankle_fwd.target", -19.6),
    ("b4_shift_l_ankle_lat.target", 14.2),
    ("b4_shift_r_hip_lat.target", -1.3),
    ("b4_shift_r_hip_fwd.target", 15.8),
    ("b4_shift_r_knee.target", 40.7),
    ("b4_shift_r_ankle_fwd.target", -24.6),
    ("b4_shift_r_ankle_lat.target", -2.3),
    ("b4_lift_r_hip_lat.target", -2.2),
    ("b4_lift_r_hip_fwd.target", 20.8),
    ("b4_lift_r_knee.target", 50.5),
    ("b4_lift_r_ankle_fwd.target", -29.7),
    ("b4_lift_r_ankle_lat.target", -1.6),
];

/// [`SEED_1_CHAMPION`] as a genome of the job, targets in radians.
fn seed_1_champion(job: &Job) -> Vec<f64> {
    job.layout()
        .genes()
        .iter()
        .map(|g| {
            let (_, v) = SEED_1_CHAMPION
                .iter()
                .find(|(name, _)| *name == g.name)
                .unwrap_or_else(|| panic!("{} is not in the table", g.name));
            if g.name.ends_with(".target") {
                v.to_radians()
            } else {
                *v
            }
        })
        .collect()
}

#[test]
fn the_seed_1_champion_steps_forward_and_its_shuffles_are_no_footsteps() {
    let job = job("scenarios/biped.toml");
    let stepping = job.phases().len() - 1;
    let network = job.network(&seed_1_champion(&job), stepping).unwrap();
    // Rounded to 0.1°, the champion falls at 12.7 s (it walked 20 s as evolved): its first 12 s.
    let episode = worker::record(&job, &network, 1, stepping, 360).unwrap();
    let e = &episode.evaluation;
    assert_eq!(measurement(e, "fallen"), 0.0, "{:?}", e.measurements);
    // Three steps, each foot's sole about 4 cm up: the left foot's first swing (5.5 cm), then
    // the right's and the left's (15.7 and 15.6 cm, from 7 cm behind the other foot to 7 cm
    // ahead of it).
    assert_eq!(measurement(e, "footsteps"), 3.0, "{:?}", e.measurements);
    let (length, clearance) = (measurement(e, "step_length"), measurement(e, "clearance"));
    assert!((length - 0.123).abs() < 0.005, "{length}");
    assert!((clearance - 0.039).abs() < 0.003, "{clearance}");
    // Counted as before (any alternating touch-down after 0.1 s off the ground), the count is
    // also 3, but of other touch-downs: the left foot's shuffle at 2.5 s and the right's at 5.8
    // s (soles 1-2 mm up) took the turns of the left's first swing and the right's step.
    let col = |name: &str| column(&episode, name);
    let feet = ["l_foot", "r_foot"].map(|f| {
        [
            col(&format!("{f}.touches.ground")),
            col(&format!("{f}.clearance")),
        ]
    });
    let mut before = Footsteps::new(0.1, f64::NEG_INFINITY, f64::NEG_INFINITY, job.dt());
    for k in 1..episode.rows.len() {
        before.update(feet.each_ref().map(|[t, c]| Foot {
            touches: t[k] != 0.0,
            clearance: c[k],
            x: k as f64,
        }));
    }
    assert_eq!(before.count(), 3);
    assert!(before.clearance() < 0.02, "{}", before.clearance());
}
