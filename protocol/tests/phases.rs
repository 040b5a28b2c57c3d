//! Evolution in phases: the `[[phases]]` schema and its errors, which genes each phase evolves
//! and freezes on a small nested layout, and the pruned network of a phase.

mod common;

use protocol::network::ROOT;
use protocol::{Earlier, Job, LayoutError};

/// A nested layout on a names-only scene: b2 sits inside b1, b3 beside them, a0 and reset r0 on
/// the top level, reset r2 restarts b2. Every relay priority, action and vector evolves.
const NESTED: &str = r#"
name = "nested"
seed = 1

[scene]
kind = "channels"
targets = ["j0", "j1", "j2", "j3"]
measurements = ["d", "t"]

[network]

[[network.subnetworks]]
name = "b1"
priority = { init = [0.0, 1.0] }

[[network.subnetworks]]
name = "b2"
parent = "b1"
priority = { init = [0.0, 1.0] }

[[network.subnetworks]]
name = "b3"
priority = { init = [0.0, 1.0] }

[[network.resets]]
name = "r0"

[[network.resets]]
name = "r2"
restart = "b2"

[[network.actions]]
name = "a0"
type = "direct"
channel = "j0"
target = { init = [-1.0, 1.0] }
urgency = { fixed = 1.0 }
max_torque = { fixed = 5.0 }

[[network.actions]]
name = "a1"
type = "direct"
subnetwork = "b1"
channel = "j1"
target = { init = [-1.0, 1.0] }
urgency = { fixed = 1.0 }
max_torque = { fixed = 5.0 }

[[network.actions]]
name = "a2"
type = "direct"
subnetwork = "b2"
channel = "j2"
target = { init = [-1.0, 1.0] }
urgency = { fixed = 1.0 }
max_torque = { fixed = 5.0 }

[[network.actions]]
name = "a3"
type = "direct"
subnetwork = "b3"
channel = "j3"
target = { init = [-1.0, 1.0] }
urgency = { fixed = 1.0 }
max_torque = { fixed = 5.0 }

[[network.vectors]]
from = "root"
to = "b1"
value = { init = [0.0, 1.0] }

[[network.vectors]]
from = "b1"
to = "a1"
value = { init = [0.0, 1.0] }

[[network.vectors]]
from = "a1"
to = "b2"
value = { init = [0.0, 1.0] }

[[network.vectors]]
from = "b2"
to = "a2"
value = { init = [0.0, 1.0] }

[[network.vectors]]
from = "a2"
to = "r2"
value = { init = [0.0, 1.0] }

[[network.vectors]]
from = "root"
to = "b3"
value = { init = [0.0, 1.0] }

[[network.vectors]]
from = "b3"
to = "a3"
value = { init = [0.0, 1.0] }

[[network.vectors]]
from = "root"
to = "a0"
value = { init = [0.0, 1.0] }

[[network.vectors]]
from = "a3"
to = "r0"
value = { init = [0.0, 1.0] }

[fitness]
formula = "d"

[ga]
population = 4
generations = 9
crossover = { p = 0.5, alpha = 0.1 }
mutation = { p = 0.1 }
"#;

const PHASES: &str = r#"
[[phases]]
name = "one"
subnetworks = ["b1"]
generations = 2

[[phases]]
name = "two"
subnetworks = ["b1", "b2"]
generations = 3
formula = "t - d"

[[phases]]
name = "three"
subnetworks = ["b1", "b2", "b3"]
generations = 4
earlier = "freeze"
"#;

fn job(text: &str) -> Job {
    Job::parse(text, "nested.toml").unwrap_or_else(|e| panic!("{e}"))
}

fn refused(text: &str) -> String {
    Job::parse(text, "nested.toml")
        .expect_err("should be refused")
        .to_string()
}

/// The 1-based line of the first occurrence of `needle` at or after the phases.
fn line_of(text: &str, needle: &str) -> usize {
    let from = text.find("[[phases]]").unwrap();
    let at = from + text[from..].find(needle).unwrap();
    protocol::Source::new("", text).line_at(at)
}

/// The names of the genes whose mask entry is true.
fn genes_of(job: &Job, mask: &[bool]) -> Vec<String> {
    job.layout()
        .genes()
        .iter()
        .zip(mask)
        .filter(|(_, &on)| on)
        .map(|(g, _)| g.name.clone())
        .collect()
}

fn strings(xs: &[&str]) -> Vec<String> {
    xs.iter().map(|s| s.to_string()).collect()
}

#[test]
fn phases_parse_with_their_boundaries_formulas_and_policies() {
    let job = job(&format!("{NESTED}{PHASES}"));
    let p = &job.phases();
    assert_eq!(p.len(), 3);
    let summary: Vec<(&str, u32, u32, Earlier)> = p
        .iter()
        .map(|p| (p.name.as_str(), p.start, p.generations, p.earlier))
        .collect();
    assert_eq!(
        summary,
        [
            ("one", 0, 2, Earlier::Evolve),
            ("two", 2, 3, Earlier::Evolve),
            ("three", 5, 4, Earlier::Freeze)
        ]
    );
    assert_eq!(p[1].subnetworks, strings(&["b1", "b2"]));
    let phase_of: Vec<usize> = (0..11).map(|g| job.phase_at(g)).collect();
    assert_eq!(phase_of, [0, 0, 1, 1, 1, 2, 2, 2, 2, 2, 2]);
    assert_eq!(job.formula_of(0).text(), "d");
    assert_eq!(job.formula_of(1).text(), "t - d");
    assert_eq!(job.formula_of(2).text(), "d");
    let described = job.describe_phases();
    assert!(
        described.contains("phase two: generations 2-4 (3), subnetworks [b1, b2], formula `t - d`"),
        "{described}"
    );
    // Every phase's episodes last `[simulation] steps` (default 3000) unless it says otherwise.
    assert_eq!(
        (0..3).map(|i| job.steps_of(i)).collect::<Vec<_>>(),
        [3000; 3]
    );
    let text = format!("{NESTED}{PHASES}")
        .replace("formula = \"t - d\"\n", "formula = \"t - d\"\nsteps = 7\n");
    let longer = self::job(&text);
    assert_eq!(longer.phases()[1].steps, Some(7));
    let steps: Vec<u32> = (0..3).map(|i| longer.steps_of(i)).collect();
    assert_eq!(steps, [3000, 7, 3000]);
    let described = longer.describe_phases();
    assert!(
        described.contains("new genes Keep, steps 7; genes:")
            && described.contains("new genes Keep, steps 3000; genes:"),
        "{described}"
    );
    // A job without phases has one phase, 0, of its whole network.
    let plain = self::job(NESTED);
    assert!(plain.phases().is_empty() && plain.describe_phases().is_empty());
    assert_eq!((plain.phase_at(0), plain.phase_at(100)), (0, 0));
    assert_eq!(plain.formula_of(0).text(), "d");
}

#[test]
fn bad_phases_are_refused_with_line_and_values() {
    let text = format!("{NESTED}{PHASES}");

    let bad = text.replace("[\"b1\", \"b2\", \"b3\"]", "[\"b1\", \"b4\"]");
    let e = refused(&bad);
    let line = line_of(&bad, "\"b4\"");
    assert!(
        e.starts_with(&format!("nested.toml:{line}: "))
            && e.contains("phase `three` names subnetwork `b4`")
            && e.contains("(subnetworks: b1, b2, b3)"),
        "{e}"
    );

    let bad = text.replace("generations = 4", "generations = 5");
    let e = refused(&bad);
    let line = line_of(&bad, "name = \"one\"");
    assert!(
        e.starts_with(&format!("nested.toml:{line}: "))
            && e.contains("add up to 10 (one 2 + two 3 + three 5)")
            && e.contains("ga.generations is 9"),
        "{e}"
    );

    let bad = text.replace("formula = \"t - d\"", "formula = \"t - speed\"");
    let e = refused(&bad);
    let line = line_of(&bad, "formula = \"t - speed\"");
    assert!(
        e.starts_with(&format!("nested.toml:{line}: "))
            && e.contains("phase `two`")
            && e.contains("`speed`")
            && e.contains("known: d, t"),
        "{e}"
    );
    let bad = text.replace("formula = \"t - d\"", "formula = \"t -* d\"");
    let e = refused(&bad);
    assert!(
        e.starts_with(&format!("nested.toml:{line}: ")) && e.contains("does not parse"),
        "{e}"
    );

    let bad = text.replace("name = \"three\"", "name = \"one\"");
    let e = refused(&bad);
    let line = line_of(
        &bad,
        "name = \"one\"\nsubnetworks = [\"b1\", \"b2\", \"b3\"]",
    );
    assert!(
        e.starts_with(&format!("nested.toml:{line}: ")) && e.contains("two phases are named `one`"),
        "{e}"
    );

    let bad = text.replace("generations = 3", "generations = 0");
    let e = refused(&bad);
    let line = line_of(&bad, "generations = 0");
    assert!(
        e.starts_with(&format!("nested.toml:{line}: "))
            && e.contains("phase `two` needs at least 1 generation"),
        "{e}"
    );

    let bad = text.replace(
        "generations = 2\n",
        "generations = 2\nearlier = \"freeze\"\n",
    );
    let e = refused(&bad);
    let line = line_of(&bad, "earlier = \"freeze\"");
    assert!(
        e.starts_with(&format!("nested.toml:{line}: "))
            && e.contains("phase `one` is the first phase"),
        "{e}"
    );

    let e = refused(&text.replace("earlier = \"freeze\"", "earlier = \"thaw\""));
    assert!(e.contains("thaw") && e.contains("freeze"), "{e}");

    let bad = text.replace(
        "generations = 2\n",
        "generations = 2\nnew_genes = \"draw\"\n",
    );
    let e = refused(&bad);
    let line = line_of(&bad, "new_genes = \"draw\"");
    assert!(
        e.starts_with(&format!("nested.toml:{line}: "))
            && e.contains(
                "phase `one` is the first phase: its genes are drawn by the initialisation"
            ),
        "{e}"
    );
    let e = refused(&text.replace("formula = \"t - d\"", "new_genes = \"fresh\""));
    assert!(e.contains("fresh") && e.contains("draw"), "{e}");

    let bad = text.replace("formula = \"t - d\"", "steps = 0");
    let e = refused(&bad);
    let line = line_of(&bad, "steps = 0");
    assert_eq!(
        e,
        format!("nested.toml:{line}: phase `two`: steps must be at least 1, found 0")
    );
}

#[test]
fn new_genes_draw_marks_the_genes_a_phase_is_the_first_to_evolve() {
    let text = format!("{NESTED}{PHASES}").replace(
        "formula = \"t - d\"",
        "formula = \"t - d\"\nnew_genes = \"draw\"",
    );
    let job = job(&text);
    let phases = job.gene_phases();
    assert!(phases[0].draw.iter().all(|d| !d));
    // Phase two draws b2's genes (and the vector into it); b1's go on from phase one.
    assert_eq!(
        genes_of(&job, &phases[1].draw),
        [
            "b2.priority",
            "a2.target",
            "a1->b2.value",
            "b2->a2.value",
            "a2->r2.value"
        ]
    );
    assert!(
        phases[2].draw.iter().all(|d| !d),
        "three keeps its new genes"
    );
}

#[test]
fn nodes_are_active_when_every_enclosing_relay_is_listed() {
    let job = job(NESTED);
    let layout = &job.layout();
    let active = |listed: &[&str]| -> Vec<&str> {
        [ROOT, "b1", "b2", "b3", "a0", "a1", "a2", "a3", "r0", "r2"]
            .into_iter()
            .filter(|n| layout.node_active(n, &strings(listed)))
            .collect()
    };
    assert_eq!(active(&[]), [ROOT, "a0", "r0"]);
    assert_eq!(active(&["b1"]), [ROOT, "b1", "a0", "a1", "r0"]);
    // b2 is nested in b1: listing it alone does not make it run.
    assert_eq!(active(&["b2"]), [ROOT, "a0", "r0"]);
    assert_eq!(
        active(&["b1", "b2"]),
        [ROOT, "b1", "b2", "a0", "a1", "a2", "r0", "r2"]
    );
    assert_eq!(active(&["b3"]), [ROOT, "b3", "a0", "a3", "r0"]);
    assert!(!layout.node_active("nobody", &strings(&["b1", "b2", "b3"])));

    assert_eq!(
        genes_of(&job, &layout.active_genes(&strings(&["b1"]))),
        [
            "b1.priority",
            "a0.target",
            "a1.target",
            "root->b1.value",
            "b1->a1.value",
            "root->a0.value"
        ]
    );
    assert_eq!(
        genes_of(&job, &layout.active_genes(&strings(&["b1", "b2", "b3"]))).len(),
        layout.genes().len()
    );
}

#[test]
fn gene_masks_follow_evolve_and_freeze() {
    let job = job(&format!("{NESTED}{PHASES}"));
    let phases = job.gene_phases();
    assert_eq!(phases.len(), 3);
    assert_eq!(
        phases.iter().map(|p| p.generations).collect::<Vec<_>>(),
        [2, 3, 4]
    );
    let one = [
        "b1.priority",
        "a0.target",
        "a1.target",
        "root->b1.value",
        "b1->a1.value",
        "root->a0.value",
    ];
    assert_eq!(genes_of(&job, &phases[0].evolving), one);
    assert!(phases[0].freeze.iter().all(|f| !f));
    // "evolve": b1 and the top level go on evolving beside b2.
    let two = [
        "b1.priority",
        "b2.priority",
        "a0.target",
        "a1.target",
        "a2.target",
        "root->b1.value",
        "b1->a1.value",
        "a1->b2.value",
        "b2->a2.value",
        "a2->r2.value",
        "root->a0.value",
    ];
    assert_eq!(genes_of(&job, &phases[1].evolving), two);
    assert!(phases[1].freeze.iter().all(|f| !f));
    // "freeze": everything evolved before is frozen; only b3's genes evolve.
    assert_eq!(genes_of(&job, &phases[2].freeze), two);
    assert_eq!(
        genes_of(&job, &phases[2].evolving),
        [
            "b3.priority",
            "a3.target",
            "root->b3.value",
            "b3->a3.value",
            "a3->r0.value"
        ]
    );
    // Without phases: one phase, every gene evolving for the whole run.
    let plain = self::job(NESTED).gene_phases();
    assert_eq!(plain.len(), 1);
    assert_eq!(plain[0].generations, 9);
    assert!(plain[0].evolving.iter().all(|&e| e) && plain[0].freeze.iter().all(|&f| !f));
}

#[test]
fn a_phase_network_drops_inactive_nodes_and_vectors() {
    let job = job(&format!("{NESTED}{PHASES}"));
    let genome: Vec<f64> = (0..job.layout().genes().len())
        .map(|i| 0.1 + 0.05 * i as f64)
        .collect();
    let full = job.layout().decode(&genome).unwrap();
    let names = |n: &protocol::Network| {
        let mut v: Vec<String> = n.subnetworks.iter().map(|s| s.name.clone()).collect();
        v.extend(n.actions.iter().map(|a| a.name.clone()));
        v.extend(n.resets.iter().map(|r| r.name.clone()));
        v
    };
    let vectors = |n: &protocol::Network| -> Vec<String> {
        n.vectors
            .iter()
            .map(|v| format!("{}->{}", v.source, v.target))
            .collect()
    };
    let one = job.network(&genome, 0).unwrap();
    assert_eq!(names(&one), ["b1", "a0", "a1", "r0"]);
    assert_eq!(vectors(&one), ["root->b1", "b1->a1", "root->a0"]);
    // What is kept is decoded as in the whole network.
    assert_eq!(one.actions[1], full.actions[1]);
    assert_eq!(one.subnetworks[0], full.subnetworks[0]);
    let two = job.network(&genome, 1).unwrap();
    assert_eq!(names(&two), ["b1", "b2", "a0", "a1", "a2", "r0", "r2"]);
    assert_eq!(
        vectors(&two),
        ["root->b1", "b1->a1", "a1->b2", "b2->a2", "a2->r2", "root->a0"]
    );
    assert_eq!(job.network(&genome, 2).unwrap(), full);
    assert_eq!(
        job.network(&genome, 3),
        Err(LayoutError::UnknownPhase { phase: 3, count: 3 })
    );
    // Without phases, phase 0 is the whole network.
    let plain = self::job(NESTED);
    assert_eq!(plain.network(&genome, 0).unwrap(), full);
    assert!(plain.network(&genome, 1).is_err());
}

#[test]
fn the_test_job_in_phases_loads() {
    let path = common::repo("tests/jobs/pendulum-phases.toml");
    let job = Job::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let phases = job.gene_phases();
    assert_eq!(
        genes_of(&job, &phases[0].evolving),
        ["a_theta.function", "a_theta.scale"]
    );
    assert_eq!(
        genes_of(&job, &phases[1].evolving),
        ["a_x.function", "a_x.scale"]
    );
    assert_eq!(
        genes_of(&job, &phases[1].freeze),
        ["a_theta.function", "a_theta.scale"]
    );
}

/// `--describe` counts each subnetwork's actions and the vectors inside it, and sorts every
/// vector into inside one subnetwork, between two, or touching the root, a reset or the top
/// level. In NESTED and a4: b1->a1, a1->a4, b2->a2 and b3->a3 are inside; a1 (in b1) -> b2 is
/// between (a relay is counted in its own subnetwork); the other five touch the root or a reset.
#[test]
fn describe_counts_vectors_inside_between_and_outside_subnetworks() {
    // A second action in b1, triggered by a1: two vectors inside b1, one into it from outside
    // (root -> b1) and one out of it (a1 -> b2).
    let extra = "[[network.actions]]\nname = \"a4\"\ntype = \"direct\"\nsubnetwork = \"b1\"\nchannel = \"j1\"\ntarget = { init = [-1.0, 1.0] }\nurgency = { fixed = 1.0 }\nmax_torque = { fixed = 5.0 }\n[[network.vectors]]\nfrom = \"a1\"\nto = \"a4\"\nvalue = { init = [0.0, 1.0] }\n";
    let text = job(&format!("{NESTED}{extra}")).layout().describe();
    for line in [
        "nodes: 11 (root + 3 relays + 5 actions + 2 resets)\n",
        "  subnetwork b1: 2 actions (2 genes), 2 vectors inside (2 genes), 1 relay genes\n",
        "  subnetwork b2 in b1: 1 actions (1 genes), 1 vectors inside (1 genes), 1 relay genes\n",
        "  subnetwork b3: 1 actions (1 genes), 1 vectors inside (1 genes), 1 relay genes\n",
        "  action a1           hold -> j1 (in b1)\n",
        "  reset r2 -> restarts b2\n",
        "vectors: 10 (4 inside subnetworks, 1 between subnetworks, 5 with the root, a reset or the top level)\n",
    ] {
        assert!(text.contains(line), "no {line:?} in\n{text}");
    }
    assert!(text.ends_with("genes: 18"), "{text}");
}

/// Episode lengths from seconds: rounded to the nearest control step, at least one; the
/// champion's replay lasts `[simulation] replay_seconds` when given, else its phase's episode.
#[test]
fn steps_in_seconds_round_to_the_control_step_and_the_replay_follows_replay_seconds() {
    let timed = format!("{NESTED}[simulation]\ndt = 0.02\nsteps = 70\n");
    let j = job(&timed);
    assert_eq!(j.steps_in(1.0), 50);
    assert_eq!(j.steps_in(0.031), 2, "1.55 steps round to 2");
    assert_eq!(j.steps_in(0.029), 1);
    assert_eq!(j.steps_in(0.001), 1, "at least one step");
    assert_eq!(j.replay_steps(0), 70);
    let j = job(&timed.replace("steps = 70\n", "steps = 70\nreplay_seconds = 7.0\n"));
    assert_eq!(j.replay_steps(0), 350);
}
