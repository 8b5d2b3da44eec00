//! Every run ends with a status, never with a NaN in its results.

use atwood::cpu::run::run_scene;
use atwood::scene::{DEFAULT_CFL, Scene};
use atwood::summary::{RunSummary, Status};
use std::f64::consts::PI;

fn scene(pi2: f64, pi3: f64, n: u32, cfl: f64, t_end: f64) -> Scene {
    Scene {
        cfl,
        t_end,
        ..Scene::with_defaults(pi2, pi3, n)
    }
}

/// No field is NaN or infinite (missing values are `None`).
fn assert_finite(s: &RunSummary) {
    let v = serde_json::to_value(s).unwrap();
    for (k, x) in v.as_object().unwrap() {
        if let Some(f) = x.as_f64() {
            assert!(f.is_finite(), "{k} = {f}");
        }
        // serde_json writes NaN as null: a null must be a field that may be missing.
        if x.is_null() {
            assert!(
                [
                    "status_time",
                    "t_compress",
                    "t_lo_err",
                    "s_c_lo_err",
                    "t_star_err",
                    "alpha_err",
                    "t_kpeak_err",
                    "alpha_tau",
                    "friction_loss",
                    "beta_err",
                    "t_lo",
                    "t_lo_rel_err",
                    "s_c_lo",
                    "s_c_lo_rel_err",
                    "t_lo_window",
                    "energy_balance",
                    "t_star",
                    "alpha",
                    "alpha_window",
                    "alpha_window_kbar",
                    "t_star_p8",
                    "alpha_p8",
                    "t_kpeak",
                    "kbar_peak",
                    "t_reversal",
                    "beta"
                ]
                .contains(&k.as_str()),
                "{k} is null"
            );
        }
    }
}

#[test]
fn a_plain_run_completes() {
    let s = run_scene(&scene(0.5 / PI, 0.0, 100, DEFAULT_CFL, 1.0));
    assert_eq!(s.status, Status::Completed, "{s:?}");
    assert!((s.t_final - 1.0).abs() < 1e-12);
    assert!(s.t_lo.is_some());
    assert!(s.min_tension >= 0.0);
    assert_finite(&s);
}

#[test]
fn strong_gravity_compresses_the_pulled_side_before_lift_off() {
    // Before lift-off the tension falls along the pulled side at (a - g) per length from
    // s_C + pi R (where it is s_C + pi R + g s_C) to the end at 2 + pi R, a side 2 - s_C
    // long: T_end = 2 + pi R - g t^2, negative from t_c = sqrt((2 + pi R) / g) < t_LO.
    let (pi2, g) = (0.5 / PI, 8.0);
    let s = run_scene(&scene(pi2, g, 100, DEFAULT_CFL, 1.5));
    assert_eq!(s.status, Status::Compressed, "{s:?}");
    let t_c = ((2.0 + PI * pi2) / g).sqrt();
    let exact = atwood::exact::Exact { pi2, pi3: g };
    assert!(exact.tension(2.0 + PI * pi2, t_c).abs() < 1e-12);
    let at = s.status_time.unwrap();
    assert!(
        (at - t_c).abs() < 0.02,
        "compressed at {at}, expected {t_c}"
    );
    assert!(at < s.t_lo_theory);
    assert_eq!(
        s.t_lo, None,
        "a lift-off after the chain went slack is not reported"
    );
    assert!(s.min_tension < 0.0);
    assert_finite(&s);
}

#[test]
fn a_pulley_of_two_segments_radius_is_under_resolved() {
    let s = run_scene(&scene(0.02, 0.0, 100, DEFAULT_CFL, 0.9));
    assert_eq!(s.status, Status::UnderResolved, "{s:?}");
    assert!(s.segments_per_radius < 2.5);
    assert_finite(&s);
}

#[test]
fn a_step_above_the_stability_limit_ends_unstable() {
    // cfl 4: the solve fails within steps; cfl 1: a zig-zag grows until the solve blows up
    // (a residual of 1e96, not the stall at a curvature peak).
    for cfl in [4.0, 1.0] {
        let s = run_scene(&scene(0.5 / PI, 0.0, 100, cfl, 1.0));
        assert_eq!(s.status, Status::Unstable, "cfl {cfl}: {s:?}");
        assert!(s.status_time.unwrap() < 1.0);
        assert_finite(&s);
    }
}

#[test]
fn runs_are_deterministic() {
    let sc = scene(0.5, 1.0, 100, DEFAULT_CFL, 1.05);
    let (mut a, mut b) = (run_scene(&sc), run_scene(&sc));
    a.wall_s = 0.0;
    b.wall_s = 0.0;
    assert_eq!(a, b);
}

#[test]
fn contact_only_pushes_nodes_stay_outside_and_the_end_follows_the_pull() {
    use atwood::cpu::run::run_scene_observed;
    use atwood::events::liftoff::LiftOffRule;
    // Through lift-off and into the arch, with gravity.
    let sc = scene(0.5 / PI, 1.0, 100, DEFAULT_CFL, 1.25);
    let (mut min_gap, mut min_push, mut max_end_err) = (f64::INFINITY, f64::INFINITY, 0.0f64);
    let mut observations = 0;
    let s = run_scene_observed(&sc, LiftOffRule::default(), &mut |st| {
        let n = st.n_segments();
        for i in 0..n {
            min_gap = min_gap.min(st.x_obs[i].norm() - st.radius);
            min_push = min_push.min(st.force_obs[i].x);
        }
        max_end_err = max_end_err.max((st.x_obs[n] - st.x_end(st.t_obs)).norm());
        observations += 1;
    });
    assert_eq!(s.status, Status::Completed, "{s:?}");
    assert!(observations as u64 == s.steps);
    // Nodes in contact sit on the circle to round-off; none is inside it.
    assert!(min_gap >= -1e-12, "a node {min_gap:e} inside the disk");
    // A contact force never pulls (multipliers are exactly 0 off contact).
    assert!(min_push >= 0.0, "a contact pulled: {min_push:e}");
    // The pulled end is prescribed, not integrated.
    assert_eq!(max_end_err, 0.0);
}
