//! The second scheme (`numerics.scheme = "fast_projection"`) and fixed steps (`numerics.dt`):
//! lift-off converges to the exact value under both schemes, the projection keeps the
//! constraints and dissipates, a fixed step is taken as given and refused above the bound the
//! engine knows, and the GPU path refuses what it does not run.

use atwood::cpu::run::run_scene;
use atwood::scene::{Scene, Scheme, Stop, dt_stable_max};
use atwood::summary::Status;
use std::f64::consts::PI;
use std::path::Path;

/// The lift-off target of the first scheme, kept for the second: relative error of `t_lo` at 400
/// segments per L.
const T_LO_RTOL_AT_400: f64 = 2e-3;

fn projection(pi2: f64, pi3: f64, n: u32) -> Scene {
    Scene {
        scheme: Scheme::FastProjection,
        t_end: if pi3 > 0.0 { 1.1 } else { 0.9 },
        ..Scene::with_defaults(pi2, pi3, n)
    }
}

/// As tests/lift_off.rs for SHAKE: the four scenes at 200, 400, 800 per L.
#[test]
fn lift_off_converges_to_the_exact_value_under_fast_projection() {
    for (pi2, pi3) in [(0.5 / PI, 0.0), (0.5 / PI, 1.0), (0.5, 0.0), (0.5, 1.0)] {
        let errs: Vec<f64> = [200, 400, 800]
            .into_iter()
            .map(|n| {
                let s = run_scene(&projection(pi2, pi3, n));
                assert_eq!(
                    s.status,
                    Status::Completed,
                    "pi2 {pi2} pi3 {pi3} n {n}: {s:?}"
                );
                s.t_lo_rel_err.expect("lift-off found").abs()
            })
            .collect();
        eprintln!("pi2 {pi2:.4} pi3 {pi3}: |t_lo/t_lo_theory - 1| at 200, 400, 800 = {errs:?}");
        assert!(errs[1] <= T_LO_RTOL_AT_400, "pi2 {pi2} pi3 {pi3}: {errs:?}");
        assert!(
            errs[2] < errs[1] && errs[1] < errs[0],
            "pi2 {pi2} pi3 {pi3}: {errs:?}"
        );
    }
}

/// The projection, first order with velocities from positions, loses energy where SHAKE keeps
/// it to its second-order error: on the reference scene past lift-off the projection's balance
/// is negative and at least ten times SHAKE's.
#[test]
fn fast_projection_dissipates() {
    let shake = Scene {
        t_end: 1.2,
        stop: Stop::TEnd,
        ..Scene::with_defaults(0.5 / PI, 0.0, 200)
    };
    let fp = run_scene(&Scene {
        scheme: Scheme::FastProjection,
        ..shake
    });
    let sh = run_scene(&shake);
    assert_eq!(fp.status, Status::Completed, "{fp:?}");
    let (b_fp, b_sh) = (fp.energy_balance.unwrap(), sh.energy_balance.unwrap());
    assert!(
        b_fp < 0.0 && b_fp.abs() > 10.0 * b_sh.abs(),
        "{b_fp} vs {b_sh}"
    );
}

/// A fixed step is taken as given (the last one ends at t_end), under both schemes.
#[test]
fn a_fixed_step_is_taken_as_given() {
    for scheme in [Scheme::Shake, Scheme::FastProjection] {
        let s = run_scene(&Scene {
            dt: Some(1e-3),
            scheme,
            t_end: 0.5,
            stop: Stop::TEnd,
            ..Scene::with_defaults(0.5 / PI, 0.0, 100)
        });
        assert_eq!(s.status, Status::Completed, "{s:?}");
        assert_eq!(s.steps, 500);
        assert!(
            (s.dt_max - 1e-3).abs() < 1e-15 && s.dt_min > 0.999e-3,
            "{s:?}"
        );
        assert_eq!(s.t_final, 0.5);
    }
}

fn parse(text: &str, set: &[&str]) -> Result<Scene, String> {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Scene::from_text(Path::new("s.toml"), text, &set).map_err(|e| e.to_string())
}

/// `numerics.dt` and `numerics.scheme` are read and checked: exactly one of cfl and dt; a SHAKE
/// step above the bound known before lift-off is refused with the bound; a step within it is
/// accepted with a warning; an unknown scheme is named.
#[test]
fn fixed_steps_and_schemes_are_read_and_checked() {
    let base = "[chain]\npi2 = 0.5\n[numerics]\nsegments_per_length = 100\n";
    let s = parse(
        base,
        &[
            "numerics.dt = 1e-3",
            "numerics.scheme = \"fast_projection\"",
        ],
    )
    .unwrap();
    assert_eq!((s.dt, s.scheme), (Some(1e-3), Scheme::FastProjection));
    assert!(
        s.warnings()[0].contains("no stability bound is known"),
        "{:?}",
        s.warnings()
    );
    let e = parse(&format!("{base}cfl = 0.4\ndt = 1e-3\n"), &[]).unwrap_err();
    assert!(
        e.starts_with(
            "s.toml:6: numerics.dt = 0.001 and numerics.cfl = 0.4 (at s.toml:5) are both given"
        ),
        "{e}"
    );
    // The bound: 0.6 ds / sqrt(max T) with max T = 1 + pi/2 + 1 (the whole chain pulled at a,
    // no gravity) at pi2 = 0.5.
    let s = parse(base, &["numerics.dt = 1e-4"]).unwrap();
    let bound = 0.6 / 100.0 / (2.0 + PI * 0.5f64).sqrt();
    assert!(
        (dt_stable_max(&s) / bound - 1.0).abs() < 1e-12,
        "{}",
        dt_stable_max(&s)
    );
    assert!(
        s.warnings()[0].contains("may pass the limit before t*"),
        "{:?}",
        s.warnings()
    );
    let e = parse(base, &[&format!("numerics.dt = {}", 1.01 * bound)]).unwrap_err();
    assert!(
        e.contains(&format!(
            "allowed (0, {bound:.4e}] at 100 segments per L: c dt/ds <= 0.6"
        )),
        "{e}"
    );
    // The projection has no known bound: accepted.
    assert!(
        parse(
            base,
            &[
                &format!("numerics.dt = {}", 2.0 * bound),
                "numerics.scheme = \"fast_projection\""
            ]
        )
        .is_ok()
    );
    let e = parse(base, &["numerics.scheme = \"rk4\""]).unwrap_err();
    assert!(
        e.contains("numerics.scheme has no value \"rk4\": allowed \"shake\""),
        "{e}"
    );
    assert!(parse(base, &[]).unwrap().warnings().is_empty());
}

/// A fixed step that the growing tension takes past the limit is said in the status reason.
#[test]
fn a_fixed_step_past_the_limit_after_lift_off_is_reported() {
    let mut s = Scene {
        t_end: 1.3,
        stop: Stop::TEnd,
        ..Scene::with_defaults(0.5 / PI, 0.0, 100)
    };
    // Within the bound before lift-off, by a factor 0.9.
    s.dt = Some(0.9 * dt_stable_max(&s));
    let r = run_scene(&s);
    assert!(
        r.status_reason.contains("fixed dt: c dt/ds passed 0.6"),
        "{r:?}"
    );
}

/// A fixed step that the tension takes past the CFL limit is said in the reason also where the
/// run ends under-resolved, whose reason is the resolution's (40 per L on R = 1/(2 pi): R/ds =
/// 6.4 < 8; dt = 6e-3 passes c dt/ds = 0.6 at t = 1.32).
#[test]
fn an_under_resolved_run_still_says_its_fixed_step_passed_the_limit() {
    let sc = Scene {
        dt: Some(6e-3),
        t_end: 1.35,
        stop: Stop::TEnd,
        ..Scene::with_defaults(0.5 / PI, 0.0, 40)
    };
    let s = run_scene(&sc);
    assert_eq!(s.status, Status::UnderResolved, "{}", s.status_reason);
    assert!(
        s.status_reason.contains("under-resolved")
            && s.status_reason.contains("fixed dt: c dt/ds passed 0.6"),
        "{}",
        s.status_reason
    );
}
