//! Loading job files: the repo's scenarios load, and bad files are refused with file, line and reason.

mod common;

use protocol::Job;

fn scenario(name: &str) -> std::path::PathBuf {
    common::repo(&format!("scenarios/{name}"))
}

#[test]
fn every_scenario_and_test_job_loads() {
    for (folder, at_least) in [("scenarios", 5), ("tests/jobs", 3)] {
        let dir = common::repo(folder);
        let mut n = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            // `*.compare.toml` are comparisons of jobs (`coordinator compare`), not jobs.
            let comparison = path.to_string_lossy().ends_with(".compare.toml");
            if path.extension().is_some_and(|e| e == "toml") && !comparison {
                Job::load(&path).unwrap_or_else(|e| panic!("{e}"));
                n += 1;
            }
        }
        assert!(n >= at_least, "{folder}: {n} job files");
    }
}

fn refused(text: &str) -> String {
    Job::parse(text, "bad.toml")
        .expect_err("should be refused")
        .to_string()
}

fn base() -> String {
    std::fs::read_to_string(scenario("pendulum-strategy.toml")).unwrap()
}

#[test]
fn strategy_layout_has_four_genes() {
    let job = Job::load(&scenario("pendulum-strategy.toml")).unwrap();
    let names = common::gene_names(&job);
    assert_eq!(
        names,
        [
            "a_theta.function",
            "a_theta.scale",
            "a_x.function",
            "a_x.scale"
        ]
    );
    assert!(job.layout().describe().ends_with("genes: 4"));
}

#[test]
fn unknown_key_names_file_line_and_key() {
    let text = base().replace("seed = 1", "seed = 1\ncolour = \"red\"");
    let e = refused(&text);
    assert!(e.starts_with("bad.toml: "), "{e}");
    assert!(e.contains("line 8"), "{e}");
    assert!(e.contains("colour"), "{e}");
}

#[test]
fn wrong_type_and_out_of_range_values_are_refused_with_line() {
    let e = refused(&base().replace("population = 10", "population = \"ten\""));
    assert!(e.contains("line 52"), "{e}");
    let e = refused(&base().replace("p = 0.1, alpha", "p = 1.5, alpha"));
    assert!(
        e.contains("probability in [0, 1], found 1.5") && e.contains("line 54"),
        "{e}"
    );
    let e = refused(&base().replace(
        "init = [0.0, 1.0], feasible = [-2.0, 2.0]",
        "init = [0.0, 3.0], feasible = [-2.0, 2.0]",
    ));
    assert!(
        e.contains("must lie inside the feasible interval") && e.contains("line 28"),
        "{e}"
    );
}

#[test]
fn bad_formulas_are_refused_with_line() {
    let e = refused(&base().replace("formula = \"steps\"", "formula = \"steps +* 2\""));
    assert!(
        e.starts_with("bad.toml:49:") && e.contains("does not parse"),
        "{e}"
    );
    let e = refused(&base().replace("formula = \"steps\"", "formula = \"steps + speed\""));
    assert!(
        e.starts_with("bad.toml:49:") && e.contains("`speed`"),
        "{e}"
    );
}

#[test]
fn unknown_sensor_and_node_are_refused() {
    let e = refused(&base().replace("input = \"theta\"", "input = \"omega\""));
    assert!(
        e.contains("sensor `omega`") && e.starts_with("bad.toml:26:"),
        "{e}"
    );
    let e = refused(&base().replace("to = \"a_x\"", "to = \"a_y\""));
    assert!(e.contains("`a_y`") && e.starts_with("bad.toml:45:"), "{e}");
}

/// `tunnel-arm-guided.toml` ties the slide's two actions (scenarios/README.md, "tunnel-arm"):
/// whatever the genome, a5 and a7 are both present, b2 starts both at once, and both reach
/// their narrowed angles in the same 2 s.
#[test]
fn the_guided_tunnel_arm_ties_a5_and_a7() {
    use protocol::network::ActionKind;
    let job = Job::load(&scenario("tunnel-arm-guided.toml")).unwrap_or_else(|e| panic!("{e}"));
    let genes = job.layout().genes();
    for (draw, phase) in [(0.13, 0.0), (0.71, 0.31), (0.42, 0.77)] {
        // Every gene at its own fraction of its initialisation interval.
        let genome: Vec<f64> = genes
            .iter()
            .enumerate()
            .map(|(i, g)| {
                let f = (draw + phase + i as f64 * 0.618_034).fract();
                g.init.lo + f * (g.init.hi - g.init.lo)
            })
            .collect();
        let net = job.layout().decode(&genome).unwrap();
        let hold = |name: &str| match &net.actions.iter().find(|a| a.name == name).unwrap().kind {
            ActionKind::Hold {
                target, urgency, ..
            } => (*target, *urgency),
            other => panic!("{name} is {other:?}"),
        };
        let ((t5, u5), (t7, u7)) = (hold("a5"), hold("a7"));
        assert_eq!((u5, u7), (2.0, 2.0), "the same fixed urgency");
        assert!(
            (0.0..=0.785).contains(&t5),
            "a5 leans towards the wall: {t5}"
        );
        assert!((0.0..=1.571).contains(&t7), "a7 unbends up to level: {t7}");
        for a in ["a5", "a7"] {
            let v = net
                .vectors
                .iter()
                .find(|v| v.source == "b2" && v.target == a);
            assert_eq!(v.map(|v| v.magnitude), Some(0.0), "b2 -> {a} active, at 0");
        }
    }
    for g in genes {
        assert!(
            !g.name.starts_with("a5.urgency") && !g.name.starts_with("a7.urgency"),
            "{} evolves",
            g.name
        );
    }
}

/// Every rule of `GaConfig::validate`, each just past its edge (and just inside it, accepted),
/// refused with the `[ga]` line and the values.
#[test]
fn ga_rules_are_refused_at_their_edges_with_the_values() {
    let ga = |extra: &str| {
        base().replace(
            "population = 10\ngenerations = 80\n",
            &format!("population = 10\ngenerations = 80\n{extra}\n"),
        )
    };
    let cases = [
        (
            "elitism = 10",
            "ga.elitism (10) must be below the population size (10)",
        ),
        (
            "selection = \"tournament\"\ntournament_size = 11",
            "ga.tournament_size must be in 1..=10, found 11",
        ),
        (
            "selection = \"tournament\"\ntournament_size = 0",
            "ga.tournament_size must be in 1..=10, found 0",
        ),
        (
            "min_distance = 1.5",
            "ga.min_distance must be in [0, 1], found 1.5",
        ),
        (
            "min_distance = -0.1",
            "ga.min_distance must be in [0, 1], found -0.1",
        ),
    ];
    for (extra, message) in cases {
        let e = refused(&ga(extra));
        assert!(
            e.contains(message) && e.starts_with("bad.toml:51:"),
            "{extra}: {e}"
        );
    }
    for accepted in [
        "elitism = 9",
        "selection = \"tournament\"\ntournament_size = 10",
        "min_distance = 1.0",
    ] {
        Job::parse(&ga(accepted), "ok.toml").unwrap_or_else(|e| panic!("{accepted}: {e}"));
    }
    let b = base().replace(
        "mutation = { p = 0.01 }",
        "mutation = { p = 0.01, b = -1.0 }",
    );
    let e = refused(&b);
    assert!(
        e.contains("ga.mutation.b must be a number >= 0, found -1"),
        "{e}"
    );
    let e = refused(&base().replace("generations = 80", "generations = 0"));
    assert!(e.contains("ga.generations must be at least 1"), "{e}");
    let e = refused(&base().replace("population = 10", "population = { max = 10, min = 20 }"));
    assert!(e.contains("found min 20, max 10"), "{e}");
    let e = refused(&base().replace("population = 10", "population = 1"));
    assert!(e.contains("found min 1, max 1"), "{e}");
}

#[test]
fn a_job_with_another_budget_is_a_new_job_with_its_own_digest() {
    let job = Job::load(&scenario("pendulum-strategy.toml")).unwrap();
    let short = job.with_generations(7).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(short.ga().generations, 7);
    assert_eq!(job.ga().generations, 80, "the job itself is unchanged");
    assert_ne!(short.digest(), job.digest());
    // The digest describes the new text, which is the old one with one value rewritten.
    assert_eq!(
        short.digest(),
        Job::digest_of(short.source(), short.includes())
    );
    let changed: Vec<(&str, &str)> = job
        .source()
        .lines()
        .zip(short.source().lines())
        .filter(|(a, b)| a != b)
        .collect();
    assert_eq!(changed.len(), 1, "{changed:?}");
    assert_eq!(job.source().lines().count(), short.source().lines().count());
    assert!(changed[0].1.starts_with("generations = 7"), "{changed:?}");
}

#[test]
fn a_job_in_phases_shares_another_budget_over_its_phases() {
    let job = common::load("scenarios/biped.toml");
    let lengths = |j: &Job| j.phases().iter().map(|p| p.generations).collect::<Vec<_>>();
    assert_eq!(lengths(&job), [50, 50, 50]);
    let short = job.with_generations(7).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        lengths(&short),
        [3, 2, 2],
        "each at least 1, the rest in proportion"
    );
    assert_eq!(short.ga().generations, 7);
    assert_eq!(
        short.includes(),
        job.includes(),
        "the robot description goes along"
    );
    assert_eq!(lengths(&job.with_generations(3).unwrap()), [1, 1, 1]);
    let e = job.with_generations(2).unwrap_err().to_string();
    assert!(
        e.contains("a budget of 2 generations cannot give each of the job's 3 phases one"),
        "{e}"
    );
}
