//! `[islands]` in job files: a table loads, and every bad value is refused with the file, the line
//! of its key and what is wrong.

mod common;

use protocol::islands::Topology;
use protocol::Job;

/// The pendulum strategy job (population 10) with `islands` appended.
fn pendulum(islands: &str) -> Result<Job, String> {
    let text = common::read("scenarios/pendulum-strategy.toml") + islands;
    Job::parse(&text, "pendulum.toml").map_err(|e| e.to_string())
}

/// The line of `key` in the appended text, counted in the whole file.
fn line_of(islands: &str, key: &str) -> usize {
    let base = common::read("scenarios/pendulum-strategy.toml")
        .lines()
        .count();
    let at = islands.lines().position(|l| l.starts_with(key)).unwrap();
    base + at + 1
}

#[test]
fn an_islands_table_loads_and_a_job_without_has_none() {
    let job =
        pendulum("[islands]\ncount = 4\nmigrate_every = 5\nmigrants = 3\ntopology = \"full\"\n")
            .unwrap_or_else(|e| panic!("{e}"));
    let i = job.islands().expect("islands");
    assert_eq!((i.count, i.migrate_every, i.migrants), (4, 5, 3));
    assert_eq!((i.topology, i.senders()), (Topology::Full, 3));
    let ring = pendulum("[islands]\ncount = 4\nmigrate_every = 5\nmigrants = 3\n").unwrap();
    assert_eq!(ring.islands().unwrap().topology, Topology::Ring);
    assert!(pendulum("").unwrap().islands().is_none());
}

#[test]
fn bad_islands_are_refused_with_their_line_and_what_is_wrong() {
    let cases = [
        (
            "count = 0\nmigrate_every = 1\nmigrants = 1\n",
            "count",
            "islands.count must be in 1..=1024, found 0",
        ),
        (
            "count = 2\nmigrate_every = 0\nmigrants = 1\n",
            "migrate_every",
            "at least 1 generation",
        ),
        (
            "count = 2\nmigrate_every = 1\nmigrants = 10\n",
            "migrants",
            "10 migrants from each of 1 islands would replace 10 of an island's 10 individuals",
        ),
        (
            "count = 4\nmigrate_every = 1\nmigrants = 4\ntopology = \"full\"\n",
            "migrants",
            "4 migrants from each of 3 islands would replace 12",
        ),
    ];
    for (body, key, message) in cases {
        let table = format!("[islands]\n{body}");
        let err = pendulum(&table).unwrap_err();
        let line = format!("pendulum.toml:{}", line_of(&table, key));
        assert!(
            err.contains(&line) && err.contains(message),
            "{body}: {err}"
        );
    }
    let err =
        pendulum("[islands]\ncount = 2\nmigrate_every = 1\nmigrants = 1\ntopology = \"star\"\n")
            .unwrap_err();
    assert!(err.contains("star"), "{err}");
}
