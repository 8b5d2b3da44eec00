//! Lift-off converges to the exact `t_LO = sqrt(2 (1 + pi3) / (3 + pi3))` under refinement,
//! for `pi2` in {1/(2 pi), 0.5} and `pi3` in {0, 1} (the engine's lift-off targets, on small meshes).

use atwood::cpu::run::run_scene;
use atwood::exact::FallingMass;
use atwood::scene::Scene;
use atwood::summary::Status;
use std::f64::consts::PI;

/// The lift-off target: relative error of `t_lo` at 400 segments per L.
const T_LO_RTOL_AT_400: f64 = 2e-3;
/// `s_C(t_lo) = 1 - t_lo^2 / 2` before lift-off, so its relative error is
/// `t_lo^2 / s_C` (= 1 at pi3 = 1, 2 at pi3 = 0) times that of `t_lo`, plus the interpolation
/// error of `s_C` in time; the factor 2.5 covers both cases.
const S_C_OVER_T_LO_ERROR: f64 = 2.5;

fn scene(pi2: f64, pi3: f64, n: u32) -> Scene {
    Scene {
        t_end: if pi3 > 0.0 { 1.1 } else { 0.9 },
        ..Scene::with_defaults(pi2, pi3, n)
    }
}

#[test]
fn lift_off_time_converges_to_the_exact_value() {
    for (pi2, pi3) in [(0.5 / PI, 0.0), (0.5 / PI, 1.0), (0.5, 0.0), (0.5, 1.0)] {
        let mut errs = Vec::new();
        for n in [200, 400, 800] {
            let s = run_scene(&scene(pi2, pi3, n));
            assert_eq!(
                s.status,
                Status::Completed,
                "pi2 {pi2} pi3 {pi3} n {n}: {s:?}"
            );
            let e = s.t_lo_rel_err.expect("lift-off found");
            let e_sc = s.s_c_lo_rel_err.expect("hanging length at lift-off");
            assert!(
                e_sc.abs() <= S_C_OVER_T_LO_ERROR * e.abs() + 1e-5,
                "pi2 {pi2} pi3 {pi3} n {n}: s_C error {e_sc:e} vs t_lo error {e:e}"
            );
            errs.push(e.abs());
        }
        eprintln!("pi2 {pi2:.4} pi3 {pi3}: |t_lo/t_lo_theory - 1| at 200, 400, 800 = {errs:?}");
        assert!(errs[1] <= T_LO_RTOL_AT_400, "pi2 {pi2} pi3 {pi3}: {errs:?}");
        assert!(
            errs[2] < errs[0],
            "no convergence for pi2 {pi2} pi3 {pi3}: {errs:?}"
        );
    }
}

#[test]
fn lift_off_does_not_depend_on_the_pulley_radius() {
    // The same time for pulleys 1/(2 pi) and 0.5 of L, within the target.
    let a = run_scene(&scene(0.5 / PI, 0.0, 400)).t_lo.unwrap();
    let b = run_scene(&scene(0.5, 0.0, 400)).t_lo.unwrap();
    assert!(((a - b) / b).abs() <= T_LO_RTOL_AT_400, "{a} vs {b}");
}

/// With a falling mass `pi1` at the pulled end, the lift-off converges to the exact value of
/// the chain and mass sliding as one body (`atwood::exact::FallingMass`), which now depends on
/// `R/L`: the heaviest chain of the studies (0.3) and a light one, with and without gravity.
#[test]
fn with_a_falling_mass_lift_off_converges_to_the_exact_value() {
    for (pi2, pi3, pi1) in [(0.5 / PI, 1.0, 0.3), (0.5, 0.0, 0.05), (0.5, 1.0, 0.1)] {
        let mut errs = Vec::new();
        for n in [200, 400, 800] {
            let mut s = Scene {
                mass_ratio: pi1,
                ..scene(pi2, pi3, n)
            };
            let exact = run_scene(&Scene { t_end: 0.0, ..s }).t_lo_theory;
            s.t_end = 1.05 * exact;
            let r = run_scene(&s);
            assert_eq!(r.status, Status::Completed, "pi1 {pi1} n {n}: {r:?}");
            assert_eq!(r.mass_ratio, pi1);
            let e = r.t_lo_rel_err.expect("lift-off found");
            let e_sc = r.s_c_lo_rel_err.expect("hanging length at lift-off");
            // s_C = 1 - x(t), so its relative error is v t / s_C at t_lo times that of t_lo
            // (t^2 / s_C for the prescribed drive: 2 at pi3 = 0, which S_C_OVER_T_LO_ERROR
            // covers with a quarter to spare for the interpolation in time; the same margin).
            let m = FallingMass {
                pi1,
                pi2,
                pi3,
                pulled: r.pulled_length,
            };
            let t_lo = m.t_lo();
            let ratio = m.speed(t_lo) * t_lo / m.s_c(t_lo);
            assert!(
                e_sc.abs() <= S_C_OVER_T_LO_ERROR / 2.0 * ratio * e.abs() + 1e-5,
                "pi1 {pi1} n {n}: s_C error {e_sc:e} vs t_lo error {e:e}"
            );
            errs.push(e.abs());
        }
        eprintln!(
            "pi2 {pi2:.4} pi3 {pi3} pi1 {pi1}: |t_lo/t_lo_theory - 1| at 200, 400, 800 = {errs:?}"
        );
        assert!(errs[1] <= T_LO_RTOL_AT_400, "pi1 {pi1}: {errs:?}");
        // At pi2 = 0.5, pi3 = 1, pi1 = 0.1 the error is 1e-6 to 6e-6 from 200 per L on
        // (measured), the level of the fit's noise, below what a refinement can show: there
        // the target holds at every mesh, and convergence is asked of the other two.
        if pi1 == 0.1 {
            assert!(errs.iter().all(|&e| e <= T_LO_RTOL_AT_400), "{errs:?}");
        } else {
            assert!(errs[2] < errs[0], "no convergence for pi1 {pi1}: {errs:?}");
        }
    }
}
