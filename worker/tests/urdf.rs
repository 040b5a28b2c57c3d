//! A URDF robot simulates as its TOML twin: arm-reach with `robots/arm.urdf` gives the same
//! fitness and measurements, bit for bit, as with `robots/arm.toml` (the conversion yields the
//! same `Robot`, and the worker builds the world from that alone).

mod common;

use common::repo;
use protocol::{Includes, Job};

#[test]
fn arm_reach_with_the_urdf_arm_is_bit_identical_to_the_toml_arm() {
    let origin = repo("scenarios/arm-reach.toml");
    let toml = Job::load(&origin).unwrap_or_else(|e| panic!("{e}"));
    let text = toml.source().replace("robots/arm.toml", "robots/arm.urdf");
    let urdf_text = std::fs::read_to_string(repo("scenarios/robots/arm.urdf")).unwrap();
    let includes: Includes = [("robots/arm.urdf".to_string(), urdf_text)]
        .into_iter()
        .collect();
    let urdf = Job::parse_with(&text, &origin.display().to_string(), includes)
        .unwrap_or_else(|e| panic!("{e}"));
    assert_ne!(
        urdf.digest(),
        toml.digest(),
        "a different robot file is a different job"
    );
    for genome in [[0.7, -1.2, 0.4], [-1.5, 2.0, -0.9], [0.68, 1.29, 0.0]] {
        let a = worker::evaluate(&toml, &genome, 0, 0).unwrap();
        let b = worker::evaluate(&urdf, &genome, 0, 0).unwrap();
        assert_eq!(a.fitness.to_bits(), b.fitness.to_bits(), "{genome:?}");
        assert_eq!(a, b, "{genome:?}");
        assert!(!a.exploded && a.steps == 150, "{a:?}");
    }
}
