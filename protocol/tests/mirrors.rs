//! Mirrored actions (§6.5, "one set of genes drives both sides"): decoding, gene lists,
//! `--describe`, and the refusals.

mod common;

use protocol::network::{Action, ActionKind, Network, StrategyFn};
use protocol::{GeneOwner, Job};

/// A job on the `channels` scene (two legs' hip axes, two efforts, two sensors) with the given
/// `[network]` body.
fn job_text(network: &str) -> String {
    format!(
        r#"name = "mirrors"
seed = 1
[scene]
kind = "channels"
targets = ["l_hip.axis1", "r_hip.axis1"]
efforts = ["l_knee.torque", "r_knee.torque"]
sensors = ["l_knee.angle", "r_knee.angle"]
[network]
{network}
[fitness]
formula = "1"
[ga]
population = 2
generations = 1
crossover = {{ p = 0.0, alpha = 0.0 }}
mutation = {{ p = 0.0 }}
"#
    )
}

fn job(network: &str) -> Job {
    Job::parse(&job_text(network), "t.toml").unwrap_or_else(|e| panic!("{e}"))
}

fn refused(network: &str) -> String {
    Job::parse(&job_text(network), "bad.toml")
        .expect_err("should be refused")
        .to_string()
}

fn gene_names(job: &Job) -> Vec<&str> {
    job.layout()
        .genes()
        .iter()
        .map(|g| g.name.as_str())
        .collect()
}

fn action<'a>(net: &'a Network, name: &str) -> &'a Action {
    net.actions.iter().find(|a| a.name == name).unwrap()
}

const SUBNETWORKS: &str = r#"[[network.subnetworks]]
name = "b3"
[[network.subnetworks]]
name = "b5"
"#;

/// The left hip's hold in b3, every parameter evolved.
const L_HIP: &str = r#"[[network.actions]]
name = "l_hip"
type = "direct"
subnetwork = "b3"
channel = "l_hip.axis1"
target = { init = [-1.0, 1.0] }
max_torque = { init = [1.0, 5.0] }
urgency = { init = [0.5, 2.0] }
priority = { init = [0.0, 1.0] }
"#;

/// The right hip in b5, the left's mirror image.
const R_HIP: &str = r#"[[network.actions]]
name = "r_hip"
type = "direct"
subnetwork = "b5"
channel = "r_hip.axis1"
mirror = { of = "l_hip", sign = -1 }
"#;

/// The left knee's PID in b3 on the left knee's angle, a fixed set point, evolved gains.
const L_KNEE: &str = r#"[[network.actions]]
name = "l_knee"
type = "pid"
subnetwork = "b3"
channel = "l_knee.torque"
input = "l_knee.angle"
setpoint = 0.3
kp = { init = [-10.0, 10.0] }
ki = { init = [-1.0, 1.0] }
kd = { init = [-2.0, 2.0] }
duration = { init = [0.5, 1.5] }
"#;

/// The right knee in b5: the left knee's gains negated, on its own sensor.
const R_KNEE: &str = r#"[[network.actions]]
name = "r_knee"
type = "pid"
subnetwork = "b5"
channel = "r_knee.torque"
input = "r_knee.angle"
mirror = { of = "l_knee", sign = -1 }
"#;

#[test]
fn a_hold_mirror_with_sign_minus_one_holds_minus_its_twins_target() {
    // The mirror comes before its twin in the file.
    let job = job(&format!("{SUBNETWORKS}{R_HIP}{L_HIP}"));
    assert_eq!(
        gene_names(&job),
        [
            "l_hip.target",
            "l_hip.max_torque",
            "l_hip.urgency",
            "l_hip.priority"
        ]
    );
    let net = job.layout().decode(&[0.25, 3.0, 1.5, 0.75]).unwrap();
    let names: Vec<&str> = net.actions.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(names, ["r_hip", "l_hip"], "layout order is kept");
    let (l, r) = (action(&net, "l_hip"), action(&net, "r_hip"));
    assert_eq!(
        l.kind,
        ActionKind::Hold {
            target: 0.25,
            max_torque: 3.0,
            urgency: 1.5
        }
    );
    assert_eq!(
        r.kind,
        ActionKind::Hold {
            target: -0.25,
            max_torque: 3.0,
            urgency: 1.5
        }
    );
    assert_eq!(r.priority, 0.75);
    assert_eq!(r.duration, None);
    assert_eq!(r.channel, "r_hip.axis1");
    assert_eq!(r.subnetwork.as_deref(), Some("b5"));
    assert_eq!(
        r.time(),
        Some(1.5),
        "the twin's urgency is the mirror's t_a"
    );
}

#[test]
fn a_sign_of_one_copies_and_free_mirrors_take_the_twins_command() {
    let job = job(&format!(
        r#"{SUBNETWORKS}{L_HIP}[[network.actions]]
name = "r_hip"
type = "direct"
channel = "r_hip.axis1"
mirror = {{ of = "l_hip" }}
"#
    ));
    let net = job.layout().decode(&[-0.5, 2.0, 1.0, 0.0]).unwrap();
    assert_eq!(action(&net, "r_hip").kind, action(&net, "l_hip").kind);
    let job = self::job(
        r#"[[network.actions]]
name = "l_off"
type = "direct"
command = "free"
channel = "l_hip.axis1"
urgency = { init = [0.0, 1.0] }
[[network.actions]]
name = "r_off"
type = "direct"
channel = "r_hip.axis1"
mirror = { of = "l_off", sign = -1 }
"#,
    );
    assert_eq!(gene_names(&job), ["l_off.urgency"]);
    let net = job.layout().decode(&[0.4]).unwrap();
    assert_eq!(
        action(&net, "r_off").kind,
        ActionKind::Free { urgency: 0.4 }
    );
}

#[test]
fn a_pid_mirror_negates_the_gains_and_reads_its_own_input() {
    let job = job(&format!("{SUBNETWORKS}{L_KNEE}{R_KNEE}"));
    assert_eq!(
        gene_names(&job),
        ["l_knee.kp", "l_knee.ki", "l_knee.kd", "l_knee.duration"]
    );
    // Gains whose sum with the sign differs from their product (ki = 0.5 would not tell).
    let net = job.layout().decode(&[4.0, 0.75, -1.25, 0.8]).unwrap();
    let r = action(&net, "r_knee");
    assert_eq!(
        r.kind,
        ActionKind::Pid {
            input: "r_knee.angle".into(),
            setpoint: 0.3,
            kp: -4.0,
            ki: -0.75,
            kd: 1.25
        }
    );
    assert_eq!(r.duration, Some(0.8));
    assert_eq!(r.channel, "r_knee.torque");
    // Without its own input, a mirror reads its twin's.
    let job = self::job(&format!(
        "{SUBNETWORKS}{L_KNEE}{}",
        R_KNEE.replace("input = \"r_knee.angle\"\n", "")
    ));
    let net = job.layout().decode(&[4.0, 0.5, -1.25, 0.8]).unwrap();
    assert!(
        matches!(&action(&net, "r_knee").kind, ActionKind::Pid { input, kp, .. }
            if input == "l_knee.angle" && *kp == -4.0)
    );
}

#[test]
fn a_strategy_mirror_negates_the_scale_and_keeps_the_function() {
    let job = job(r#"force_scale = 10.0
[[network.actions]]
name = "l_push"
type = "strategy"
channel = "l_knee.torque"
input = "l_knee.angle"
input_norm = 0.5
scale = { init = [-1.0, 1.0] }
[[network.actions]]
name = "r_push"
type = "strategy"
channel = "r_knee.torque"
input = "r_knee.angle"
mirror = { of = "l_push", sign = -1 }
"#);
    assert_eq!(gene_names(&job), ["l_push.function", "l_push.scale"]);
    let net = job.layout().decode(&[2.5, 0.6]).unwrap();
    assert_eq!(
        action(&net, "r_push").kind,
        ActionKind::Strategy {
            input: "r_knee.angle".into(),
            input_norm: 0.5,
            function: StrategyFn::X3,
            scale: -0.6
        }
    );
    assert!(matches!(
        action(&net, "l_push").kind,
        ActionKind::Strategy { function: StrategyFn::X3, scale, .. } if scale == 0.6
    ));
    // `--describe` names the input the mirror reads: its own.
    let text = job.layout().describe();
    assert!(
        text.contains("  action r_push       strategy on r_knee.angle -> r_knee.torque, mirror of l_push, sign -1\n"),
        "{text}"
    );
}

#[test]
fn mirrors_add_no_genes_and_leave_the_other_genes_alone() {
    let vectors = r#"[[network.vectors]]
from = "root"
to = "b3"
value = { fixed = 0.0 }
[[network.vectors]]
from = "b3"
to = "b5"
value = { init = [0.0, 2.0] }
[[network.vectors]]
from = "b3"
to = "l_hip"
value = { init = [0.0, 1.0] }
active = { fixed = 1.0 }
"#;
    let without = job(&format!("{SUBNETWORKS}{L_HIP}{L_KNEE}{vectors}"));
    let to_mirror = "[[network.vectors]]\nfrom = \"b5\"\nto = \"r_hip\"\nvalue = { fixed = 0.0 }\n";
    let with = job(&format!(
        "{SUBNETWORKS}{R_KNEE}{L_HIP}{R_HIP}{L_KNEE}{vectors}{to_mirror}"
    ));
    let expected = [
        "l_hip.target",
        "l_hip.max_torque",
        "l_hip.urgency",
        "l_hip.priority",
        "l_knee.kp",
        "l_knee.ki",
        "l_knee.kd",
        "l_knee.duration",
        "b3->b5.value",
        "b3->l_hip.value",
    ];
    assert_eq!(gene_names(&without), expected);
    assert_eq!(with.layout().genes(), without.layout().genes());
    // A mirror's parameters are its twin's genes, owned by the twin.
    let owner = |i| with.layout().gene_owner(i).clone();
    assert!((0..4).all(|i| owner(i) == GeneOwner::Node("l_hip".into())));
    assert!((4..8).all(|i| owner(i) == GeneOwner::Node("l_knee".into())));
    let genome = [0.25, 3.0, 1.5, 0.75, 4.0, 0.5, -1.25, 0.8, 1.5, 0.5];
    let (a, b) = (
        without.layout().decode(&genome).unwrap(),
        with.layout().decode(&genome).unwrap(),
    );
    assert_eq!(b.vectors[..3], a.vectors[..]);
    assert_eq!(b.vectors.len(), 4);
    assert_eq!(action(&b, "l_knee"), action(&a, "l_knee"));
    assert!(matches!(action(&b, "r_knee").kind, ActionKind::Pid { kd, .. } if kd == 1.25));
}

#[test]
fn describe_lists_a_mirror_with_its_twin_and_sign_and_no_genes() {
    let job = job(&format!("{SUBNETWORKS}{L_HIP}{R_HIP}{L_KNEE}{R_KNEE}"));
    let text = job.layout().describe();
    assert!(
        text.contains(
            "  action r_hip        hold -> r_hip.axis1 (in b5), mirror of l_hip, sign -1\n"
        ),
        "{text}"
    );
    assert!(
        text.contains(
            "  action r_knee       pid on r_knee.angle -> r_knee.torque (in b5), mirror of l_knee, sign -1\n"
        ),
        "{text}"
    );
    assert!(
        text.contains("  subnetwork b5: 2 actions (0 genes), 0 vectors inside (0 genes)"),
        "{text}"
    );
    assert!(!text.contains("\nr_hip."), "{text}");
    assert!(text.ends_with("genes: 8"), "{text}");
}

#[test]
fn unguided_copies_of_a_mirror_mirror_the_copy_of_their_twin() {
    let job = job(&format!(
        "unguided = {{ subnetworks = 2, value = {{ fixed = 0.0 }}, active = {{ fixed = 1.0 }} }}\n{}{}",
        L_HIP.replace("subnetwork = \"b3\"\n", ""),
        R_HIP.replace("subnetwork = \"b5\"\n", "")
    ));
    assert_eq!(job.layout().genes().len(), 8, "2 × l_hip's 4 genes");
    let genome: Vec<f64> = [0.25, 3.0, 1.5, 0.75, -0.5, 2.0, 1.0, 0.25].to_vec();
    let net = job.layout().decode(&genome).unwrap();
    assert!(matches!(action(&net, "b1.r_hip").kind,
        ActionKind::Hold { target, .. } if target == -0.25));
    assert!(matches!(action(&net, "b2.r_hip").kind,
        ActionKind::Hold { target, .. } if target == 0.5));
}

#[test]
fn a_mirror_refuses_parameters_of_its_own() {
    for (key, line) in [
        ("target", "target = { fixed = 0.1 }"),
        ("urgency", "urgency = { fixed = 1.0 }"),
        ("max_torque", "max_torque = { fixed = 1.0 }"),
        ("priority", "priority = { fixed = 0.0 }"),
        ("command", "command = \"hold\""),
        ("input", "input = \"r_knee.angle\""),
    ] {
        let e = refused(&format!("{SUBNETWORKS}{L_HIP}{R_HIP}{line}\n"));
        assert!(
            e.contains(&format!(
                "action `r_hip`: `{key}` does not apply to a mirror: a mirror takes its twin's parameters (its keys: name, type, channel, subnetwork, mirror)"
            )),
            "{key}: {e}"
        );
    }
    for (key, line) in [
        ("kp", "kp = { fixed = 1.0 }"),
        ("setpoint", "setpoint = 0.0"),
        ("duration", "duration = { fixed = 1.0 }"),
    ] {
        let e = refused(&format!("{SUBNETWORKS}{L_KNEE}{R_KNEE}{line}\n"));
        assert!(
            e.contains(&format!(
                "action `r_knee`: `{key}` does not apply to a mirror: a mirror takes its twin's parameters (its keys: name, type, channel, subnetwork, input, mirror)"
            )),
            "{key}: {e}"
        );
    }
}

#[test]
fn mirrors_of_what_cannot_be_mirrored_are_refused() {
    let e = refused(&format!(
        "{SUBNETWORKS}{L_HIP}{}",
        R_HIP.replace("of = \"l_hip\"", "of = \"l_hop\"")
    ));
    assert!(
        e.contains("action `r_hip` mirrors `l_hop`, which the layout does not have (actions: l_hip, r_hip)"),
        "{e}"
    );
    assert!(e.starts_with("bad.toml:"), "{e}");
    let e = refused(&format!(
        "{SUBNETWORKS}{L_HIP}{R_HIP}{}",
        R_HIP
            .replace("name = \"r_hip\"", "name = \"r_hip2\"")
            .replace("of = \"l_hip\"", "of = \"r_hip\"")
    ));
    assert!(
        e.contains("action `r_hip2` mirrors `r_hip`, which is itself a mirror (of `l_hip`); mirror `l_hip` instead"),
        "{e}"
    );
    let e = refused(&format!(
        "{SUBNETWORKS}{L_HIP}{L_KNEE}{}",
        R_HIP.replace("of = \"l_hip\"", "of = \"l_knee\"")
    ));
    assert!(
        e.contains("action `r_hip` is a direct action but mirrors `l_knee`, a pid action; a mirror has its twin's type"),
        "{e}"
    );
    let e = refused(&format!(
        "{SUBNETWORKS}{L_HIP}{}",
        R_HIP.replace("sign = -1", "sign = 0.5")
    ));
    assert!(
        e.contains("action `r_hip`: a mirror's sign must be 1 or -1, found 0.5"),
        "{e}"
    );
    let e = refused(&format!(
        "{SUBNETWORKS}{L_HIP}{}",
        R_HIP.replace("sign = -1", "sign = -1, flip = true")
    ));
    assert!(e.contains("flip"), "{e}");
}

#[test]
fn boxes_actions_cannot_be_mirrored() {
    let e = refused(
        r#"[[network.actions]]
name = "l_box"
type = "boxes"
channel = "l_knee.torque"
force = 10.0
[[network.actions]]
name = "r_box"
type = "boxes"
channel = "r_knee.torque"
mirror = { of = "l_box", sign = -1 }
"#,
    );
    assert!(
        e.contains(
            "action `r_box` mirrors `l_box`, a boxes action; boxes actions cannot be mirrored"
        ),
        "{e}"
    );
}

#[test]
fn a_mirror_is_checked_against_the_scene_like_any_action() {
    let e = refused(&format!(
        "{SUBNETWORKS}{L_HIP}{}",
        R_HIP.replace("channel = \"r_hip.axis1\"", "channel = \"r_knee.torque\"")
    ));
    assert!(
        e.contains("action `r_hip`: channel `r_knee.torque` takes an effort; a direct action needs a target channel"),
        "{e}"
    );
    let e = refused(&format!(
        "{SUBNETWORKS}{L_KNEE}{}",
        R_KNEE.replace("input = \"r_knee.angle\"", "input = \"r_ankle.angle\"")
    ));
    assert!(
        e.contains("action `r_knee` reads sensor `r_ankle.angle`, which this scene does not have (sensors: l_knee.angle, r_knee.angle)"),
        "{e}"
    );
}

#[test]
fn the_documented_example_is_a_valid_layout() {
    let doc = std::fs::read_to_string(common::repo("docs/trigger-networks.md")).unwrap();
    let section = &doc[doc.find("## Mirrored actions").unwrap()..];
    let start = section.find("```toml\n").unwrap() + "```toml\n".len();
    let example = &section[start..start + section[start..].find("```").unwrap()];
    let text = job_text(&format!("{SUBNETWORKS}{example}"));
    let job = Job::parse(&text, "doc.toml").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        gene_names(&job),
        ["l_step_hip.target", "l_step_hip.urgency"]
    );
    let text = job.layout().describe();
    assert!(
        text.contains(
            "  action r_step_hip   hold -> r_hip.axis1 (in b5), mirror of l_step_hip, sign -1\n"
        ),
        "{text}"
    );
    let net = job.layout().decode(&[0.3, 0.5]).unwrap();
    assert_eq!(
        action(&net, "r_step_hip").kind,
        ActionKind::Hold {
            target: -0.3,
            max_torque: 20.0,
            urgency: 0.5
        }
    );
}

#[test]
fn a_mirrors_genes_evolve_in_the_phases_of_its_twin() {
    let job = job(&format!("{SUBNETWORKS}{L_HIP}{R_HIP}"));
    let active = |listed: &[&str]| {
        let listed: Vec<String> = listed.iter().map(|s| s.to_string()).collect();
        job.layout().active_genes(&listed)
    };
    assert_eq!(active(&["b3"]), [true; 4]);
    assert_eq!(
        active(&["b5"]),
        [false; 4],
        "r_hip runs in b5, but its genes are l_hip's"
    );
}
