//! `atwood run`: the readable summary, `--json` with the documented keys, and errors that
//! name file, line, key and range.

use crate::common::{self, atwood};

#[test]
fn run_json_has_the_documented_keys() {
    let out = atwood(&[
        "run",
        "sweeps/reference.toml",
        "--set",
        "numerics.segments_per_length=100",
        "--set",
        "numerics.t_end=0.9",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    for key in [
        "pi2",
        "pi3",
        "segments",
        "status",
        "t_end",
        "steps",
        "wall_s",
        "t_lo",
        "t_lo_theory",
        "t_lo_rel_err",
        "s_c_lo",
        "max_length_residual",
        "min_tension",
    ] {
        assert!(v.get(key).is_some(), "missing key {key} in {v}");
    }
    assert_eq!(v["status"], "completed");
    assert_eq!(v["segments_per_length"], 100);
    assert!((v["t_lo_theory"].as_f64().unwrap() - (2.0f64 / 3.0).sqrt()).abs() < 1e-12);
    assert!(v["t_lo_rel_err"].as_f64().unwrap().abs() < 2e-2);
}

#[test]
fn run_prints_a_readable_summary() {
    let out = atwood(&[
        "run",
        "sweeps/gravity.toml",
        "--set",
        "numerics.segments_per_length=100",
        "--set",
        "numerics.t_end=1.1",
    ]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("status        completed"), "{text}");
    assert!(text.contains("tbar_LO = "), "{text}");
}

#[test]
fn bad_input_names_file_line_key_and_range() {
    let dir = common::tmp();
    let file = dir.path().join("bad.toml");
    std::fs::write(&file, "[chain]\npi2 = 0.5\npi3 = -2\n").unwrap();
    let out = atwood(&["run", file.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("bad.toml:3: chain.pi3 = -2 is out of range: allowed [0, 100]"),
        "{err}"
    );
    let out = atwood(&[
        "run",
        "sweeps/reference.toml",
        "--set",
        "numerics.segments=3",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("--set numerics.segments=3: unknown field `segments`"),
        "{err}"
    );
}
