//! Snapping diagnostics on real runs: t* converges, p = 6 and p = 8 agree, the status says
//! so, and the arch is born at lift-off.

use atwood::cpu::run::{run_scene, run_scene_observed};
use atwood::events::arch::arch;
use atwood::events::liftoff::LiftOffRule;
use atwood::scene::Scene;
use atwood::summary::Status;
use std::f64::consts::PI;

fn reference(n: u32, t_end: f64) -> Scene {
    Scene {
        t_end,
        ..Scene::with_defaults(0.5 / PI, 0.0, n)
    }
}

#[test]
fn t_star_agrees_across_resolutions_and_between_p6_and_p8() {
    let coarse = run_scene(&reference(500, 1.45));
    let fine = run_scene(&reference(1000, 1.45));
    for s in [&coarse, &fine] {
        assert_eq!(s.status, Status::Snapped, "{s:?}");
        assert!(s.alpha.unwrap() > 0.0 && s.alpha_window.is_some());
        let (t6, t8) = (s.t_star.unwrap(), s.t_star_p8.unwrap());
        // p = 6 and p = 8 weigh the peak differently; measured 5e-4 (500) and 1.6e-4 (1000)
        // apart, against t* - t of the window end of 4e-3..9e-3.
        assert!((t6 - t8).abs() < 1e-3, "p6 {t6} vs p8 {t8}");
        let (a6, a8) = (s.alpha.unwrap(), s.alpha_p8.unwrap());
        assert!((a6 / a8 - 1.0).abs() < 3e-2, "alpha p6 {a6} vs p8 {a8}");
        // The fit-free estimates sit just after the fitted t*: the peak and the reversal
        // happen within the unresolved last steps.
        let (tk, tr) = (s.t_kpeak.unwrap(), s.t_reversal.unwrap());
        assert!(
            (tk - t6).abs() < 5e-3 && (tr - t6).abs() < 5e-3,
            "{t6} {tk} {tr}"
        );
        // The window ends before t* and leaves out the last steps.
        let w = s.alpha_window.unwrap();
        assert!(w[0] < w[1] && w[1] < t6, "window {w:?} vs t* {t6}");
        assert!(!s.alpha_local.is_empty() && s.beta.is_some());
    }
    // Ladder 250..2000 of the snap study (docs/results.md): t* = 1.40191, 1.41365, 1.41510, 1.41506; the
    // 500 -> 1000 change is 1.5e-3.
    let (a, b) = (coarse.t_star.unwrap(), fine.t_star.unwrap());
    assert!((a - b).abs() < 3e-3, "t* {a} at 500 vs {b} at 1000 per L");
}

#[test]
fn a_run_that_stops_before_the_snap_reports_no_t_star() {
    let s = run_scene(&reference(200, 1.2));
    assert_eq!(s.status, Status::Completed, "{s:?}");
    assert_eq!(s.t_star, None);
    assert_eq!(s.alpha, None);
    assert!(s.alpha_local.is_empty());
}

#[test]
fn the_arch_is_born_at_lift_off_and_grows() {
    let sc = reference(200, 1.3);
    let ds = 1.0 / 200.0;
    let t_lo = (2.0f64 / 3.0).sqrt();
    let mut before = 0.0f64;
    let mut after: Vec<(f64, f64, f64)> = Vec::new();
    run_scene_observed(&sc, LiftOffRule::default(), &mut |st| {
        let Some(a) = arch(&st.x_obs, &st.contact_obs, st.ds, st.radius) else {
            return;
        };
        // By construction, exactly.
        assert_eq!(a.delta_l, a.delta_s - st.radius * a.theta_star);
        if st.t_obs < 0.95 * t_lo {
            before = before.max(a.delta_s.abs());
            assert!(
                a.delta_l.abs() < 1e-6,
                "Delta L {:e} at {}",
                a.delta_l,
                st.t_obs
            );
        } else if st.t_obs > t_lo + 0.05 {
            after.push((st.t_obs, a.delta_s, a.delta_l));
        }
    });
    // The nodes arriving at C chatter on and off the disk (docs/model.md), so the main arc can
    // start a node or two late: measured at most 2.35 ds before lift-off at 200 per L.
    assert!(
        before < 3.0 * ds,
        "before lift-off Delta s = {before:e} >= 3 ds"
    );
    let (first, last) = (after[0], *after.last().unwrap());
    assert!(
        first.1 > 5.0 * ds,
        "Delta s {:e} just after lift-off",
        first.1
    );
    assert!(
        last.1 > first.1 && last.2 > first.2,
        "{first:?} -> {last:?}"
    );
    assert!(last.2 > 0.0);
}
