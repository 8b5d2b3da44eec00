//! The simulation before lift-off against the exact solution of docs/model.md: tension profile,
//! contact pressure on the arc, contact point `s_C(t)` and speed, at several times, with
//! errors that shrink under refinement; the segment lengths stay at round-off.

use atwood::cpu::run::run_scene;
use atwood::report::verify::pre_liftoff_errors;
use atwood::scene::Scene;
use std::f64::consts::PI;

fn scene(pi2: f64, pi3: f64, n: u32) -> Scene {
    Scene {
        t_end: 0.7,
        ..Scene::with_defaults(pi2, pi3, n)
    }
}

/// With a falling mass `pi1 = mass_ratio` at the pulled end (its exact solution:
/// `atwood::exact::FallingMass`).
fn with_mass(pi2: f64, pi3: f64, pi1: f64, n: u32) -> Scene {
    Scene {
        mass_ratio: pi1,
        ..scene(pi2, pi3, n)
    }
}

const TIMES: [f64; 3] = [0.2, 0.4, 0.6];

#[test]
fn pre_lift_off_state_converges_to_the_exact_solution() {
    // The prescribed drive, and a falling mass (a heavy one with gravity, a light one without).
    for (pi2, pi3, pi1) in [
        (0.5 / PI, 0.0, 0.0),
        (0.5, 1.0, 0.0),
        (0.5 / PI, 1.0, 0.3),
        (0.5, 0.0, 0.05),
    ] {
        let coarse = pre_liftoff_errors(&with_mass(pi2, pi3, pi1, 100), &TIMES);
        let fine = pre_liftoff_errors(&with_mass(pi2, pi3, pi1, 800), &TIMES);
        assert_eq!(coarse.len(), TIMES.len());
        assert_eq!(fine.len(), TIMES.len());
        for (c, f) in coarse.iter().zip(&fine) {
            eprintln!(
                "pi2 {pi2:.3} pi3 {pi3} pi1 {pi1} t {:.2}: coarse {c:?}\n  fine {f:?}",
                f.t
            );
            // Eight times finer. The window means (signed differences averaged over
            // +-AVERAGING_HALF_WIDTH) converge at about second order in the study of the
            // lift-off study of docs/results.md; ask for at least first order (a factor 8).
            assert!(
                f.tension_mean_rel_l2 * 8.0 <= c.tension_mean_rel_l2,
                "T: {c:?}\n{f:?}"
            );
            assert!(
                f.pressure_mean_rel_l2 * 8.0 <= c.pressure_mean_rel_l2,
                "P: {c:?}\n{f:?}"
            );
            // The contact point of the straight free side: second order, 64 expected.
            assert!(f.s_c_rel_err * 32.0 <= c.s_c_rel_err, "s_C: {c:?}\n{f:?}");
            assert!(
                f.speed_mean_rel_err * 8.0 <= c.speed_mean_rel_err,
                "v: {c:?}\n{f:?}"
            );
            // Snapshots carry the arrival noise, whose phase differs between meshes: only
            // their level is bounded (measured at most 1.1e-2 at 800 per L).
            assert!(f.tension_rel_l2 < 2e-2, "{f:?}");
            assert!(f.pressure_rel_l2 < 2e-2, "{f:?}");
            assert!(f.tension_mean_rel_l2 < 1e-4, "{f:?}");
            assert!(f.s_c_rel_err < 1e-6, "{f:?}");
            assert!(f.speed_rel_err < 1e-4, "{f:?}");
        }
    }
}

#[test]
fn segment_lengths_stay_at_round_off() {
    for n in [100, 400] {
        let s = run_scene(&scene(0.5 / PI, 0.0, n));
        // Round-off floor of a length from coordinates of size ~2: eps * 2 / ds.
        let floor = f64::EPSILON * 2.0 * n as f64;
        assert!(
            s.max_length_residual <= 64.0 * floor,
            "n {n}: {:e} vs floor {floor:e}",
            s.max_length_residual
        );
    }
}
