//! Runs end at their own events (`numerics.stop = "events"`, the default) and measure what a
//! run continued to `t_end` measures; a scene asking only for the lift-off ends there (on the
//! CPU path; tests/integration/gpu.rs checks that the GPU path stops at the same step).

use atwood::cpu::run::run_scene;
use atwood::scene::{Events, Scene, Stop};
use atwood::summary::{RunSummary, Status};
use std::f64::consts::PI;

fn scene(pi2: f64, pi3: f64, n: u32) -> Scene {
    Scene {
        t_end: 2.0,
        ..Scene::with_defaults(pi2, pi3, n)
    }
}

/// Every event field of two summaries, as printed (bit for bit: the run that ends at its
/// events fits a prefix of the same history).
fn event_fields(s: &RunSummary) -> String {
    format!(
        "{:?} {:?} {:?} {:?} | {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?}",
        s.status,
        s.t_lo,
        s.s_c_lo,
        s.t_lo_window,
        s.t_star,
        s.alpha,
        s.alpha_window,
        s.alpha_window_kbar,
        s.t_star_p8,
        s.alpha_p8,
        s.t_kpeak,
        s.kbar_peak,
        s.t_reversal,
        s.alpha_local,
        s.beta,
        s.segments_per_radius,
    )
}

/// 24 scenes (pi2 from 0.1 to 0.5, pi3 from 0 to 1, 60 and 100 per L): the run that ends at
/// its events has every event field of the run continued to t = 2, and ends earlier where it
/// snapped. Among them: runs that end soon after the snap, runs whose fit asks them to go on
/// to its t*, runs without a fit that go on to t_end.
#[test]
fn a_run_that_ends_at_its_events_measures_what_a_run_to_t_end_measures() {
    let (mut early, mut to_end) = (0, 0);
    for n in [60, 100] {
        for pi2 in [0.1, 0.5 / PI, 0.25, 0.5] {
            for pi3 in [0.0, 0.5, 1.0] {
                let at_events = scene(pi2, pi3, n);
                assert_eq!(at_events.stop, Stop::Events, "the default");
                let e = run_scene(&at_events);
                let full = run_scene(&Scene {
                    stop: Stop::TEnd,
                    ..at_events
                });
                assert_eq!(
                    event_fields(&e),
                    event_fields(&full),
                    "pi2 {pi2} pi3 {pi3} n {n}"
                );
                assert!(e.steps <= full.steps && e.t_final <= full.t_final);
                // A snap without an exponent fit (a peak and the tip's reversal) goes on to
                // t_end as a run without a snap does.
                if let (Status::Snapped, Some(t_star)) = (e.status, e.t_star) {
                    assert!(e.t_final < full.t_final, "pi2 {pi2} pi3 {pi3} n {n}");
                    // Not before the fitted t*.
                    assert!(e.t_final >= t_star);
                    assert!(
                        e.status_reason.starts_with("blow-up fitted"),
                        "{}",
                        e.status_reason
                    );
                    early += 1;
                } else {
                    // No fit where the searches ended, or a failure first: as the full run.
                    assert_eq!(e.steps, full.steps, "pi2 {pi2} pi3 {pi3} n {n}");
                    to_end += 1;
                }
            }
        }
    }
    assert!(
        early >= 6 && to_end >= 6,
        "{early} early, {to_end} to the end"
    );
}

/// A scene asking only for the lift-off ends at the step it is measured: the same t_lo as a
/// full run, no snapping diagnostics, status `completed` with the reason.
#[test]
fn a_scene_asking_only_for_the_lift_off_ends_there() {
    for (pi2, pi3) in [(0.5 / PI, 0.0), (0.5, 1.0)] {
        let full = run_scene(&scene(pi2, pi3, 100));
        let lo = run_scene(&Scene {
            events: Events {
                lift_off: true,
                snap: false,
            },
            ..scene(pi2, pi3, 100)
        });
        assert_eq!(lo.status, Status::Completed);
        assert_eq!(
            lo.status_reason,
            "measured every requested event (lift_off)"
        );
        assert_eq!((lo.t_lo, lo.s_c_lo), (full.t_lo, full.s_c_lo));
        let t_lo = lo.t_lo.expect("lift-off measured");
        // It ends at the observation where P_C first went negative: within the fit's
        // reach of t_lo, long before the snap.
        assert!(
            lo.t_final < t_lo + 0.05 && lo.t_final < 0.8 * full.t_final,
            "{lo:?}"
        );
        assert!(lo.t_star.is_none() && lo.t_kpeak.is_none() && lo.alpha_local.is_empty());
    }
}

/// Without the snap asked for, a run to t_end measures no snap: no history is kept.
#[test]
fn a_run_to_t_end_without_the_snap_measures_none() {
    let s = run_scene(&Scene {
        events: Events {
            lift_off: true,
            snap: false,
        },
        stop: Stop::TEnd,
        t_end: 1.5,
        ..scene(0.5 / PI, 0.0, 100)
    });
    assert_eq!(s.t_final, 1.5);
    assert!(s.t_lo.is_some() && s.t_star.is_none() && s.t_reversal.is_none());
    assert_ne!(s.status, Status::Snapped);
}
