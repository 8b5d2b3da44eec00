//! `atwood converge`: the ladder is read with errors that name file and line, the lift-off
//! error falls with the mesh, and h5py and h5dump read the table with its units.

use crate::common;

use atwood::cpu::run::run_scene;
use atwood::report::converge::{Ladder, table};
use std::path::Path;

/// A ladder at pi2 = 0.5 to t = 1 (past lift-off, before the snap): cheap.
const LADDER: &str = "[chain]\npi2 = 0.5\n[numerics]\nsegments_per_length = 50\nt_end = 1.0\n\n\
                      [converge]\nsegments_per_length = [50, 100, 200]\nreference_segments_per_length = 400\n";

#[test]
fn the_lift_off_error_falls_with_the_mesh() {
    let ladder = Ladder::from_text(Path::new("l.toml"), LADDER).unwrap();
    assert_eq!(ladder.rungs.len(), 3);
    assert_eq!(ladder.reference.segments_per_length, 400);
    let runs: Vec<_> = ladder.rungs.iter().map(|r| run_scene(&r.scene)).collect();
    let reference = run_scene(&ladder.reference);
    let rows = table(&ladder, "cpu", &runs, &[], &reference);
    for (r, s) in rows.iter().zip(&runs) {
        assert_eq!(r.steps, s.steps);
        // t_lo against the exact value: the summary's own relative error.
        assert!((r.error[0] - s.t_lo_rel_err.unwrap().abs()).abs() < 1e-15);
        // Not measured before the snap: NaN, not a number that looks like an error.
        assert!(r.error[1].is_nan());
    }
    // Each halving of ds lowers the t_lo error by a factor above 2^0.5 (the lift-off study of
    // docs/model.md measured orders of 1 to 2): a property of a converging method.
    for w in rows.windows(2) {
        assert!(w[1].error[0] < w[0].error[0], "{rows:?}");
        assert!(w[1].order[0] > 0.5, "{rows:?}");
    }
    assert!(rows[0].order[0].is_nan());
}

#[test]
fn ladder_errors_name_file_and_line() {
    let p = Path::new("l.toml");
    let base = "[chain]\npi2 = 0.5\n[numerics]\nsegments_per_length = 50\n";
    let e = Ladder::from_text(p, base).unwrap_err().to_string();
    assert!(e.starts_with("l.toml:1: no [converge] table"), "{e}");
    let e = Ladder::from_text(
        p,
        &format!("{base}[converge]\nsegments_per_length = [50]\n"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.starts_with("l.toml:5") && e.contains("at least two"),
        "{e}"
    );
    let e = Ladder::from_text(
        p,
        &format!("{base}[converge]\nsegments_per_length = [50, 100]\nreference_segments_per_length = 100\n"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("must be finer than"), "{e}");
    let e = Ladder::from_text(
        p,
        &format!("{base}[converge]\nsegments_per_length = [50, 100]\ncfl = [9]\n"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("numerics.cfl = 9 is out of range: allowed (0, 0.6]"),
        "{e}"
    );
    // Any spelling of the table header; an inline table is refused with how to write it.
    let l = Ladder::from_text(
        p,
        &format!("{base}[ converge ] # the ladder\nsegments_per_length = [50, 100]\n"),
    )
    .unwrap();
    assert_eq!(l.rungs.len(), 2);
    let e = Ladder::from_text(
        p,
        &format!("converge = {{ segments_per_length = [50, 100] }}\n{base}"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("write the ladder as a [converge] table"), "{e}");
    // Repeated CFL numbers are one.
    let l = Ladder::from_text(
        p,
        &format!("{base}[converge]\nsegments_per_length = [100, 50]\ncfl = [0.5, 0.25, 0.5]\n"),
    )
    .unwrap();
    let ladder: Vec<(u32, f64)> = l
        .rungs
        .iter()
        .map(|r| (r.segments_per_length, r.cfl))
        .collect();
    assert_eq!(ladder, [(50, 0.25), (100, 0.25), (50, 0.5), (100, 0.5)]);
    let e = Ladder::from_text(p, &format!("{base}[converge]\nsegments = [50, 100]\n"))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("l.toml:") && e.contains("segments"), "{e}");
}

#[test]
fn h5py_and_h5dump_read_the_table() {
    if !common::have_h5py() {
        return;
    }
    let tmp = common::tmp();
    let dir = tmp.path();
    std::fs::write(dir.join("l.toml"), LADDER).unwrap();
    let run = common::atwood_in(dir, &["converge", "l.toml", "--out", "wp.h5"]);
    let text = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        text.contains("err t_lo order") && text.contains("reference (400 per L"),
        "{text}"
    );
    common::python(
        dir,
        r#"
import h5py, numpy as np
g = h5py.File("wp.h5", "r")["converge"]
assert list(g["segments_per_length"][()]) == [50, 100, 200], g["segments_per_length"][()]
assert list(g["backend"].asstr()) == ["cpu"] * 3
for k in ["error_t_lo", "order_t_lo", "dt_min", "wall_s", "error_alpha"]:
    assert "units" in g[k].attrs and "description" in g[k].attrs, k
assert g["dt_min"].attrs["units"] == "sqrt(L/a)"
e = g["error_t_lo"][()]
assert (np.diff(e) < 0).all(), e
assert np.isnan(g["error_t_star"][()]).all()
assert g["reference"].attrs["segments_per_length"] == "400"
assert list(g["scheme"].asstr()) == ["shake"] * 3
assert np.isnan(g["dt"][()]).all() and (g["cfl"][()] == 0.5).all()
for k in ["value_t_star", "value_alpha_local_0.01", "value_kbar_0.001"]:
    assert "units" in g[k].attrs and "description" in g[k].attrs, k
assert g["reference"].attrs["step"] == "cfl 0.5, shake", g["reference"].attrs["step"]
print("ok")
"#,
    );
    if let Some(h) = common::h5dump_header(dir, "wp.h5") {
        assert!(h.contains("DATASET \"error_t_lo\""), "{h}");
    }
}

/// `atwood converge FILE --backend both` in `dir`: its output, or `None` where no adapter is
/// there (and none is required).
fn converge_on_both(dir: &Path, file: &str) -> Option<String> {
    let run = common::atwood_in(dir, &["converge", file, "--backend", "both"]);
    if common::gpu_missing(&run) {
        return None;
    }
    let text = String::from_utf8_lossy(&run.stdout).into_owned();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{text}{err}");
    Some(text)
}

/// `--backend both`: the CPU and GPU rows of one table (lavapipe in CI) agree on the steps and
/// the lift-off error (the whole-run tolerance of tests/integration/gpu.rs, 1e-9 on t_lo, is 1e-6 of an
/// error of 1e-3).
#[test]
fn both_backends_share_one_table() {
    let tmp = common::tmp();
    let dir = tmp.path();
    std::fs::write(
        dir.join("l.toml"),
        LADDER
            .replace("[50, 100, 200]", "[50, 100]")
            .replace("400", "200"),
    )
    .unwrap();
    let Some(text) = converge_on_both(dir, "l.toml") else {
        return;
    };
    // The error table (the table of values follows it).
    let errors = text.split("values (").next().unwrap_or_default();
    let rows: Vec<Vec<&str>> = errors
        .lines()
        .filter(|l| l.starts_with("cpu ") || l.starts_with("gpu "))
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(rows.len(), 4, "{text}");
    for k in 0..2 {
        let (c, g) = (&rows[k], &rows[k + 2]);
        // n/L, cfl, steps.
        assert_eq!((c[1], c[2], c[4]), (g[1], g[2], g[4]), "{text}");
        // The printed t_lo error (3 digits) is the same.
        assert_eq!(c[7], g[7], "{text}");
    }
}

/// A ladder over a fixed step and over schemes at one mesh: rungs scheme by scheme, largest
/// step first; the reference at half the smallest step with SHAKE; orders in the step within
/// a scheme, none across schemes; errors name the file.
#[test]
fn a_ladder_over_the_step_and_the_schemes() {
    use atwood::report::converge::Step;
    use atwood::scene::Scheme;
    let p = Path::new("l.toml");
    let base = "[chain]\npi2 = 0.5\n[numerics]\nt_end = 1.0\n";
    let l = Ladder::from_text(
        p,
        &format!(
            "{base}[converge]\nsegments_per_length = [50]\ndt = [5e-4, 1e-3]\nscheme = [\"fast_projection\", \"shake\"]\n"
        ),
    )
    .unwrap();
    let rungs: Vec<(Scheme, Step)> = l.rungs.iter().map(|r| (r.scheme, r.step)).collect();
    assert_eq!(
        rungs,
        [
            (Scheme::Shake, Step::Dt(1e-3)),
            (Scheme::Shake, Step::Dt(5e-4)),
            (Scheme::FastProjection, Step::Dt(1e-3)),
            (Scheme::FastProjection, Step::Dt(5e-4)),
        ]
    );
    assert_eq!(l.rungs[2].scene.scheme, Scheme::FastProjection);
    assert_eq!(l.rungs[1].scene.dt, Some(5e-4));
    assert_eq!(
        (
            l.reference.segments_per_length,
            l.reference.dt,
            l.reference.scheme
        ),
        (50, Some(1.25e-4), Scheme::Shake)
    );
    let runs: Vec<_> = l.rungs.iter().map(|r| run_scene(&r.scene)).collect();
    let reference = run_scene(&l.reference);
    let rows = table(&l, "cpu", &runs, &[], &reference);
    assert_eq!(rows[1].dt, 5e-4);
    assert!(rows[1].cfl.is_nan());
    // Halving the step on the one mesh: an order in the step, from the two rungs' errors; the
    // largest step of each scheme has none.
    for j in [1, 3] {
        let expect = (rows[j - 1].error[0] / rows[j].error[0]).ln() / 2f64.ln();
        assert_eq!(rows[j].order[0], expect, "{rows:?}");
    }
    assert!(
        rows[0].order[0].is_nan() && rows[2].order[0].is_nan(),
        "{rows:?}"
    );
    assert_eq!(rows[2].scheme, "fast_projection");
    for (e, needle) in [
        (
            "segments_per_length = [50]\ndt = [1e-3]\ncfl = [0.5]\n",
            "converge.cfl and converge.dt are both given",
        ),
        (
            "segments_per_length = [50]\ndt = [1e-3]\n",
            "at least two rungs",
        ),
        (
            "segments_per_length = [50]\ndt = [1e-3, 5e-4]\nscheme = [\"euler\"]\n",
            "no scheme \"euler\"",
        ),
        (
            "segments_per_length = [50]\ndt = [1e-3, 5e-4]\nreference_dt = 5e-4\n",
            "the reference step must be smaller",
        ),
    ] {
        let err = Ladder::from_text(p, &format!("{base}[converge]\n{e}"))
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("l.toml:5") && err.contains(needle), "{err}");
    }
}

/// The table of values reads a power law back: `Kbar = (t* - t)^-alpha` sampled every 1e-5
/// gives the local exponent alpha (to the cubic smoothing's 1e-4) and Kbar at t* - t
/// (log-linear interpolation between samples, within its error bound).
#[test]
fn the_table_of_values_reads_a_power_law() {
    use atwood::events::series::Recorded;
    use atwood::report::converge::study_values;
    use atwood::scene::{Output, Series};
    use atwood::summary::RunSummary;
    let (t_star, alpha) = (1.4, 0.75);
    let mut out = Output::default();
    out.request(Series::Kbar);
    let mut rec = Recorded::empty(&out);
    // Off the grid of t* - tau: the interpolation is between samples.
    let mut t = 1.0 + 0.37e-5;
    while t < t_star - 2e-4 {
        rec.t.push(t);
        rec.scalars[0].1.push((t_star - t).powf(-alpha));
        t += 1e-5;
    }
    let s = RunSummary {
        t_star: Some(t_star),
        alpha: Some(alpha),
        ..RunSummary::default()
    };
    let v = study_values(&s, Some(&rec));
    assert_eq!((v[0], v[2]), (t_star, alpha));
    for a in [v[5], v[6]] {
        assert!((a / alpha - 1.0).abs() < 1e-4, "{v:?}");
    }
    // Linear interpolation of ln Kbar = -alpha ln(t* - t) between samples dt apart errs by at
    // most dt^2 / 8 times its second derivative alpha / tau^2: 9.4e-6 at tau = 0.001.
    let dt = 1e-5;
    for (k, tau) in [(v[7], 0.01f64), (v[8], 0.001)] {
        let bound = dt * dt / 8.0 * alpha / (tau * tau);
        assert!((k / tau.powf(-alpha) - 1.0).abs() <= bound, "{v:?}");
    }
    // Without t* nothing but what the summary has.
    let v = study_values(&RunSummary::default(), Some(&rec));
    assert!(v.iter().all(|x| x.is_nan()));
}

/// The scheme study (sweeps/scheme-study.toml, its mesh and steps scaled down) runs on both
/// backends: both schemes at a fixed step on the GPU path give the CPU path's rows, every
/// printed figure but the wall time the same.
#[test]
fn the_scheme_study_runs_on_both_backends() {
    let tmp = common::tmp();
    let dir = tmp.path();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let study = std::fs::read_to_string(root.join("sweeps/scheme-study.toml")).unwrap();
    let small = study
        .replace("segments_per_length = [2000]", "segments_per_length = [50]")
        .replace(
            "dt = [1.1e-4, 5.5e-5, 2.75e-5, 1.375e-5]",
            "dt = [2e-3, 1e-3]",
        );
    assert_ne!(small, study);
    assert!(
        small.contains("[50]") && small.contains("[2e-3, 1e-3]"),
        "{small}"
    );
    std::fs::write(dir.join("s.toml"), small).unwrap();
    let Some(text) = converge_on_both(dir, "s.toml") else {
        return;
    };
    let errors = text.split("values (").next().unwrap_or_default();
    let rows = |backend: &str| -> Vec<Vec<String>> {
        errors
            .lines()
            .filter(|l| l.starts_with(backend))
            .map(|l| {
                let mut f: Vec<String> = l.split_whitespace().map(String::from).collect();
                // The wall time (s) is the one column that may differ.
                f.remove(5);
                f.remove(0);
                f
            })
            .collect()
    };
    let (cpu, gpu) = (rows("cpu "), rows("gpu "));
    assert_eq!(cpu.len(), 4, "{text}");
    assert_eq!(cpu, gpu, "{text}");
    let schemes: Vec<&str> = cpu.iter().map(|r| r.last().unwrap().as_str()).collect();
    assert_eq!(
        schemes,
        ["shake", "shake", "fast_projection", "fast_projection"],
        "{text}"
    );
}
