//! `atwood bench --breakdown`, `--reference` and `--sweep`: the profile changes no result and
//! books every step; the ratio is read from the reference script's JSON line; the sweep bench
//! times each lane width (docs/benchmarks.md).

use crate::common::{atwood, atwood_ok};
use atwood::cpu::profile::Phase;
use atwood::cpu::run::{run_scene, run_scene_profiled};
use atwood::cpu::wide::Width;
use atwood::scene::Scene;

/// A profiled run gives the run's results bit for bit, books each of its steps to one bank
/// (before or after the lift-off), and finds time in every phase a snapping run goes through,
/// except the constraint forces of each state, which nothing in a plain run reads.
#[test]
fn a_profiled_run_is_the_same_run_and_books_every_step() {
    let scene = Scene {
        t_end: 1.5,
        ..Scene::with_defaults(0.5 / std::f64::consts::PI, 0.0, 100)
    };
    let plain = run_scene(&scene);
    let (profiled, prof) = run_scene_profiled(&scene);
    let strip = |s: &atwood::summary::RunSummary| {
        let mut v = serde_json::to_value(s).unwrap();
        v.as_object_mut().unwrap().remove("wall_s");
        v
    };
    assert_eq!(strip(&plain), strip(&profiled));
    assert_eq!(prof.banks[0].steps + prof.banks[1].steps, plain.steps);
    assert!(prof.banks[0].steps > 0 && prof.banks[1].steps > 0);
    for p in Phase::ALL {
        let t: u64 = prof.banks.iter().map(|b| b.ticks[p as usize]).sum();
        if p == Phase::AccelerationForces {
            assert_eq!(t, 0, "a plain run computed the forces of its states");
        } else if p == Phase::Bending {
            assert_eq!(t, 0, "a string took bending passes");
        } else if p == Phase::Friction {
            assert_eq!(t, 0, "a frictionless run took friction passes");
        } else {
            assert!(t > 0, "no time in {}", p.name());
        }
    }
    // Each step factorises at least twice (position and velocity stages).
    let b = &prof.banks[0];
    assert!(b.factorisations >= 2 * b.steps, "{b:?}");
}

/// A run that skips the constraint forces of its states (nothing reads them) is the run that
/// computes them for an observer, bit for bit; the observer sees forces that change from
/// step to step.
#[test]
fn skipping_the_unread_forces_changes_no_result() {
    use atwood::events::liftoff::LiftOffRule;
    let scene = Scene {
        t_end: 1.2,
        ..Scene::with_defaults(0.1, 1.0, 100)
    };
    let plain = run_scene(&scene);
    let mut tensions = Vec::new();
    let observed =
        atwood::cpu::run::run_scene_observed(&scene, LiftOffRule::default(), &mut |st| {
            tensions.push(st.tension_range_obs.1)
        });
    let strip = |s: &atwood::summary::RunSummary| {
        let mut v = serde_json::to_value(s).unwrap();
        v.as_object_mut().unwrap().remove("wall_s");
        v
    };
    assert_eq!(strip(&plain), strip(&observed));
    assert_eq!(tensions.len() as u64, plain.steps);
    assert!(tensions.windows(2).any(|w| w[0] != w[1]), "{tensions:?}");
}

/// `--breakdown --repeat K` repeats the run and prints each bank's phases, their total the
/// sum of the phases' figures, and no time in the forces a plain run skips.
#[test]
fn the_breakdown_prints_each_phase_of_repeated_runs() {
    let out = atwood(&[
        "bench",
        "--breakdown",
        "--segments-per-length",
        "40",
        "--t-end",
        "1.2",
        "--repeat",
        "2",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("each phase the least of 2 runs"), "{text}");
    let number = |l: &str, k: usize| -> f64 {
        l.split_whitespace()
            .rev()
            .nth(k)
            .and_then(|x| x.parse().ok())
            .unwrap_or_else(|| panic!("a number in {l:?}"))
    };
    let lines: Vec<&str> = text.lines().collect();
    let mut banks = 0;
    for (k, l) in lines.iter().enumerate() {
        if !l.contains("per node-step") {
            continue;
        }
        banks += 1;
        let total: f64 = l
            .split(": ")
            .nth(1)
            .and_then(|x| x.split_whitespace().next())
            .and_then(|x| x.parse().ok())
            .expect("a bank's total");
        // The phase lines follow: "  name  value  share %".
        let phases: Vec<&str> = lines[k + 1..]
            .iter()
            .take_while(|p| p.ends_with('%'))
            .copied()
            .collect();
        assert_eq!(phases.len(), Phase::ALL.len(), "{text}");
        let sum: f64 = phases.iter().map(|p| number(p, 2)).sum();
        assert!((sum - total).abs() <= 0.1 * phases.len() as f64, "{text}");
        let forces = phases
            .iter()
            .find(|p| p.contains(Phase::AccelerationForces.name()))
            .expect("the forces' line");
        assert_eq!(number(forces, 2), 0.0, "{text}");
    }
    assert_eq!(banks, 2, "{text}");
}

/// `--reference` runs the script with the scene's mesh, end time and cfl, and prints the
/// ratio of the two figures; a script that fails is an error naming it.
#[test]
fn the_reference_ratio_comes_from_the_scripts_figure() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("fake_reference.py");
    // A stand-in that checks its arguments and reports a fixed rate: the ratio must be the
    // engine's rate over it.
    std::fs::write(
        &script,
        "import sys, json\nargs = sys.argv[1:]\nassert args[args.index('--nl') + 1] == '50', args\nassert args[args.index('--cfl') + 1] == '0.5', args\nprint(json.dumps(dict(node_steps_per_s=1000.0)))\n",
    )
    .unwrap();
    let bench = || {
        atwood(&[
            "bench",
            "--segments-per-length",
            "50",
            "--t-end",
            "0.3",
            "--repeat",
            "1",
            "--reference",
            script.to_str().unwrap(),
        ])
    };
    let out = bench();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let best: f64 = text
        .lines()
        .find_map(|l| l.strip_prefix("best: "))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|x| x.parse().ok())
        .expect("the engine's figure");
    let ratio: f64 = text
        .lines()
        .find_map(|l| l.split("atwood / reference = ").nth(1))
        .and_then(|x| x.trim().parse().ok())
        .expect("the ratio");
    assert!(
        (ratio - best / 1000.0).abs() <= 0.01 * ratio.max(1.0),
        "{text}"
    );
    std::fs::write(&script, "import sys\nsys.exit(3)\n").unwrap();
    let out = bench();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("fake_reference.py"), "{err}");
}

/// The device check (`scripts/gpu-check`, which runs `atwood bench --gpu --check`) runs on any
/// adapter with SHADER_F64 (here, in CI, lavapipe, on a few small runs) and leaves the adapters
/// in info.txt and its figures as one JSON line in check.json: the comparison with the CPU path
/// and the timing.
#[test]
fn the_device_check_writes_its_json_line() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(root.join("scripts/gpu-check"))
        .args(["--runs", "2", "--segments-per-length", "40"])
        .args(["--compare-runs", "3"])
        .env("ATWOOD_BIN", env!("CARGO_BIN_EXE_atwood"))
        .env("OUT", dir.path())
        .current_dir(root)
        .output()
        .unwrap();
    if crate::common::gpu_missing(&out) {
        return;
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let info = std::fs::read_to_string(dir.path().join("info.txt")).unwrap();
    assert!(info.contains("SHADER_F64"), "{info}");
    let last = std::fs::read_to_string(dir.path().join("check.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&last).expect("check.json is one JSON line");
    assert_eq!(v["compare"]["runs"], 3);
    assert_eq!(v["compare"]["segments_per_length"], 40);
    assert_eq!(v["compare"]["agree"], 3, "{last}");
    assert_eq!(v["timing"]["runs"], 2);
    // lavapipe, a software adapter, runs at the verified 64 invocations.
    assert_eq!(v["timing"]["workgroup_size"], 64);
    // The traffic count of the reference scene at the timed resolution: every phase that
    // touches the nodes moves bytes, and lavapipe is no card the model knows.
    let t = &v["model"]["traffic"];
    assert_eq!(t["segments_per_length"], 40);
    assert!(t["bytes_per_node_step"].as_f64().unwrap() > 0.0, "{last}");
    assert!(v["model"]["predicted_node_steps_per_s"].is_null(), "{last}");
    let statuses: u64 = v["timing"]["statuses"]
        .as_object()
        .unwrap()
        .values()
        .map(|n| n.as_u64().unwrap())
        .sum();
    assert_eq!(statuses, 2, "{last}");
    assert!(v["timing"]["node_steps_per_s"].as_f64().unwrap() > 0.0);
    assert!(!v["adapter"].as_str().unwrap().is_empty());
}

/// `--sweep THREADS` times one run per worker, each lane width the processor has and the
/// threads, checks that all of them give the same summaries (it fails otherwise), and prints
/// each width's figure and gain.
#[test]
fn the_sweep_bench_times_each_width_and_checks_the_results() {
    let text = atwood_ok(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")),
        &[
            "bench",
            "--sweep",
            "2",
            "--runs",
            "8",
            "--segments-per-length",
            "40",
            "--t-end",
            "0.5",
            "--repeat",
            "1",
        ],
    );
    let best = text
        .lines()
        .find(|l| l.starts_with("best of 1 rounds"))
        .unwrap_or_else(|| panic!("no summary line in {text}"));
    let fitting: Vec<Width> = Width::fitting().collect();
    for w in &fitting {
        assert!(best.contains(&format!("with up to {}", w.name())), "{best}");
    }
    if fitting.is_empty() {
        assert!(best.contains(Width::X4.name()), "{best}");
    }
    assert!(best.contains("on 2 threads"), "{best}");
    assert!(text.contains("lanes / one run per worker"), "{text}");
}
