//! `atwood check`: every case of the small suite behaves as its file says, a case that does
//! not is reported and fails the command, and suite errors name file and line.

use crate::common::{self, atwood, sweep_file};
use atwood::cpu::run::run_scene;
use atwood::report::check::{Expect, Suite, promises};
use atwood::summary::Status;
use std::path::Path;

/// The small suite case by case, through the library: each case's expectation holds and
/// every run keeps the promises. Both suites load, and the small one has every kind of case
/// of case (tiny and huge pulleys, strong gravity, a coarse mesh, a cfl at the limit
/// and one above it, refused, short and long pulled sides, a run past the snap). `unstable`
/// is left to scenes the files refuse (a cfl above the limit: tests/statuses.rs runs them
/// through the library).
#[test]
fn every_case_of_the_small_suite_behaves_as_expected() {
    let full = Suite::load(&sweep_file("extreme.toml")).unwrap();
    assert!(full.cases.len() >= 15);
    let suite = Suite::load(&sweep_file("extreme-quick.toml")).unwrap();
    let mut statuses = Vec::new();
    for case in &suite.cases {
        let summary = case.scene.as_ref().ok().map(run_scene);
        if let Some(s) = &summary {
            statuses.push(s.status);
        }
        let o = case.judge(summary);
        assert!(o.problems.is_empty(), "{}: {:?}", case.name, o.problems);
    }
    for s in [
        Status::Compressed,
        Status::UnderResolved,
        Status::Snapped,
        Status::Completed,
    ] {
        assert!(statuses.contains(&s), "no case ends {}", s.as_str());
    }
    assert!(
        suite
            .cases
            .iter()
            .any(|c| matches!(c.expect, Expect::Refused(_)) && c.scene.is_err())
    );
}

#[test]
fn the_check_command_reports_each_case_and_the_count() {
    let out = atwood(&["check", "sweeps/extreme-quick.toml"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let suite = Suite::load(&sweep_file("extreme-quick.toml")).unwrap();
    let n = suite.cases.len();
    assert!(
        text.contains(&format!("{n} of {n} cases behaved as expected")),
        "{text}"
    );
    for c in &suite.cases {
        let line = text
            .lines()
            .find(|l| l.starts_with(&c.name))
            .unwrap_or_else(|| panic!("no row for {}", c.name));
        assert!(line.ends_with("as expected"), "{line}");
    }
}

/// A case whose expectation is wrong is reported with what happened, and the command fails.
#[test]
fn a_case_that_misbehaves_is_reported_and_fails_the_command() {
    let dir = common::tmp();
    let path = dir.path().join("wrong.toml");
    std::fs::write(
        &path,
        "[chain]\npi2 = 0.5\n[numerics]\nsegments_per_length = 40\nt_end = 0.5\n\n\
         [[case]]\nname = \"claims a snap\"\nexpect = [\"snapped\"]\n\n\
         [[case]]\nname = \"claims a refusal\"\nrefused = \"out of range\"\n",
    )
    .unwrap();
    let out = atwood(&["check", path.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success());
    assert!(text.contains("0 of 2 cases behaved as expected"), "{text}");
    assert!(
        text.contains("UNEXPECTED: status completed where snapped is expected"),
        "{text}"
    );
    assert!(
        text.contains("UNEXPECTED: ran (status completed) where it must be refused"),
        "{text}"
    );
}

#[test]
fn suite_errors_name_file_line_and_key() {
    let p = Path::new("s.toml");
    let base = "[chain]\npi2 = 0.5\n[numerics]\nsegments_per_length = 40\n";
    // A case without an expectation.
    let e = Suite::from_text(p, &format!("{base}\n[[case]]\nname = \"x\"\n"))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("s.toml:6: case \"x\" needs exactly one of"),
        "{e}"
    );
    // An unknown key in a case.
    let e = Suite::from_text(
        p,
        &format!("{base}\n[[case]]\nname = \"x\"\nexpect = [\"completed\"]\ncolour = 1\n"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("s.toml:") && e.contains("colour"), "{e}");
    // A status that does not exist.
    let e = Suite::from_text(
        p,
        &format!("{base}\n[[case]]\nname = \"x\"\nexpect = [\"fine\"]\n"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("s.toml:") && e.contains("fine"), "{e}");
    // A base table after the cases.
    let e = Suite::from_text(
        p,
        "[chain]\npi2 = 0.5\n[[case]]\nname = \"x\"\nexpect = [\"completed\"]\n[numerics]\nt_end = 1\n",
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("s.toml:6: the base scene's tables"), "{e}");
    // A string may hold text that looks like a table header.
    let s = Suite::from_text(
        p,
        &format!("{base}\n[[case]]\nname = \"x\"\nexpect = [\"completed\"]\nwhy = \"\"\"\n[1] see\n[[2]]\n\"\"\"\n"),
    )
    .unwrap();
    assert!(s.cases[0].why.contains("[1] see") && s.cases[0].scene.is_ok());
    // A bad override is the case's error, with the case's line, the key and the range.
    let s = Suite::from_text(
        p,
        &format!(
            "{base}\n[[case]]\nname = \"x\"\nset = [\"chain.pi3 = -1\"]\nexpect = [\"completed\"]\n"
        ),
    )
    .unwrap();
    let e = s.cases[0].scene.as_ref().unwrap_err().to_string();
    assert!(
        e.starts_with("s.toml:6: chain.pi3 = -1 is out of range"),
        "{e}"
    );
}

/// The promises catch a NaN and a lift-off outside the envelope of a run that claims it.
#[test]
fn the_promises_catch_nan_and_a_lift_off_outside_the_envelope() {
    let mut s = run_scene(&atwood::scene::Scene {
        t_end: 0.9,
        ..atwood::scene::Scene::with_defaults(0.5, 0.0, 40)
    });
    assert_eq!(s.status, Status::Completed);
    assert!(promises(&s).is_empty(), "{:?}", promises(&s));
    s.t_star = Some(f64::NAN);
    s.t_lo_rel_err = Some(1.0);
    let p = promises(&s);
    assert!(p.iter().any(|x| x.starts_with("t_star = NaN")), "{p:?}");
    assert!(p.iter().any(|x| x.contains("above the envelope")), "{p:?}");
}

/// The same suite on the GPU path (lavapipe in CI): every case as expected there too.
#[test]
fn the_small_suite_behaves_as_expected_on_the_gpu_path() {
    let out = atwood(&["check", "sweeps/extreme-quick.toml", "--backend", "gpu"]);
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    if common::gpu_missing(&out) {
        return;
    }
    assert!(out.status.success(), "{text}{err}");
    assert!(text.contains("GPU path: "), "{text}");
    let n = Suite::load(&sweep_file("extreme-quick.toml"))
        .unwrap()
        .cases
        .len();
    assert!(
        text.contains(&format!("{n} of {n} cases behaved as expected")),
        "{text}"
    );
}
