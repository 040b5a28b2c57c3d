//! An MJCF robot simulates as its TOML twin: the quadruped exported as MJCF and read back gives
//! the same fitness and measurements, bit for bit, as `robots/quadruped.toml`; and the hopper
//! written as a MuJoCo user would (tests/jobs/robots/hopper.xml) lands and stands on its foot.

mod common;

use common::repo;
use protocol::mjcf_export::{export, MjcfOptions};
use protocol::scene::Scene;
use protocol::{Includes, Job};

/// `job` (the file `job_file`) with its robot description `from` replaced by its own MJCF
/// export.
fn exported(job_file: &str, from: &str) -> (Job, Job) {
    let origin = repo(job_file);
    let toml = Job::load(&origin).unwrap_or_else(|e| panic!("{e}"));
    let Scene::Robot(scene) = toml.scene() else {
        panic!("a robot scene")
    };
    let options = MjcfOptions {
        timestep: toml.dt() / scene.spec.substeps as f64,
        gravity: scene.spec.gravity,
    };
    let name = from.replace(".toml", ".xml");
    let text = toml.source().replace(from, &name);
    let includes: Includes = [(name, export(&scene.robot, &options))]
        .into_iter()
        .collect();
    let mjcf = Job::parse_with(&text, &origin.display().to_string(), includes)
        .unwrap_or_else(|e| panic!("{e}"));
    (toml, mjcf)
}

#[test]
fn the_quadruped_and_the_biped_exported_as_mjcf_are_bit_identical_to_their_toml_twins() {
    for (file, robot) in [
        ("scenarios/quadruped-guided.toml", "robots/quadruped.toml"),
        ("scenarios/biped.toml", "robots/biped.toml"),
    ] {
        let (toml, mjcf) = exported(file, robot);
        let genes = toml.layout().genes().len();
        assert_eq!(mjcf.layout().genes().len(), genes);
        for k in 0..2 {
            let genome: Vec<f64> = (0..genes)
                .map(|i| ((i * 7 + k * 13) % 11) as f64 / 110.0 - 0.05)
                .collect();
            let a = worker::evaluate(&toml, &genome, k as u64, 0).unwrap();
            let b = worker::evaluate(&mjcf, &genome, k as u64, 0).unwrap();
            assert_eq!(
                a.fitness.to_bits(),
                b.fitness.to_bits(),
                "{file}, genome {k}"
            );
            assert_eq!(a, b, "{file}, genome {k}");
        }
    }
}

#[test]
fn the_mjcf_hopper_lands_on_its_foot_and_stays_up() {
    let job = Job::load(&repo("tests/jobs/hopper.toml")).unwrap_or_else(|e| panic!("{e}"));
    let e = worker::evaluate(&job, &[], 0, 0).unwrap();
    let m = |name: &str| {
        let found = e.measurements.iter().find(|(n, _)| n == name);
        found.unwrap_or_else(|| panic!("no measurement {name}")).1
    };
    assert!(!e.exploded && e.steps == 60 && m("fallen") == 0.0, "{e:?}");
    // It starts 8 cm up (the foot's sole at z = 0.08) and settles on its sole.
    assert!(m("foot_clearance").abs() < 0.005, "{e:?}");
    assert!((m("drop") + 0.08).abs() < 0.01, "{e:?}");
    assert!((m("toe_z") - 0.0).abs() < 0.01, "{e:?}");
}
