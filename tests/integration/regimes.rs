//! Regimes decided by physics, not by which check fires first (docs/model.md, "Regimes and
//! health"): the cases that once changed regime with the mesh keep it at 400 and 800 per L,
//! a compression inside a snap's blow-up is booked and not called a regime, and the
//! compression before lift-off follows the exact solution's boundary.

use atwood::cpu::run::run_scene;
use atwood::exact::Exact;
use atwood::scene::{Events, Scene};
use atwood::summary::{Health, Regime, RunSummary, Status};
use rayon::prelude::*;

/// The compression comes at the end of a tension window (at most `TENSION_WINDOW ds` late)
/// after the discrete pulled end, `ds / 2` from the continuum's, goes slack: at 400 per L
/// measured 0.9581 against the exact 0.9574. Allowed: two windows and the end's offset at
/// 400 per L, `4 * 0.5 ds` (5e-3).
const T_COMPRESS_ATOL: f64 = 5e-3;

fn run(pi2: f64, pi3: f64, n: u32) -> RunSummary {
    run_scene(&Scene {
        t_end: 2.0,
        ..Scene::with_defaults(pi2, pi3, n)
    })
}

/// The three cases of the issue that filed this, at 400 and 800 per L.
#[test]
fn a_regime_holds_under_refinement() {
    let cases = [
        // Compressed at t = 1.347 inside the snap's blow-up at 400 per L: a snap.
        (0.0557, 0.0, Regime::Snapped),
        // Peak and the tip's reversal, no exponent fit at 400 per L: a snap.
        (0.4309, 1.0, Regime::Snapped),
        // Compression before lift-off (exact t_c = 0.9574 < t_lo = 1.128).
        (0.0928, 2.5, Regime::CompressedBeforeLiftOff),
    ];
    let runs: Vec<_> = cases
        .par_iter()
        .flat_map(|&(pi2, pi3, want)| [(pi2, pi3, 400, want), (pi2, pi3, 800, want)])
        .map(|(pi2, pi3, n, want)| (pi2, pi3, n, want, run(pi2, pi3, n)))
        .collect();
    for (pi2, pi3, n, want, s) in runs {
        let what = format!("pi2 {pi2} pi3 {pi3} at {n} per L: {}", s.status_reason);
        assert_eq!(s.regime, want, "{what}");
        assert_eq!(s.health, Health::Resolved, "{what}");
        match want {
            Regime::Snapped => {
                assert_eq!(s.status, Status::Snapped, "{what}");
                assert!(s.t_kpeak.is_some() && s.t_reversal.is_some(), "{what}");
            }
            _ => {
                let exact = Exact { pi2, pi3 }.t_compress();
                let t = s.t_compress.expect("a compression time");
                assert!(
                    (t - exact).abs() <= T_COMPRESS_ATOL,
                    "{what}: {t} vs {exact}"
                );
                assert!(s.t_lo.is_none(), "{what}");
            }
        }
    }
}

/// Without gravity the string cannot compress (a maximum principle): a compression there is
/// the snap's, booked in `t_compress` with the run going on, never a regime.
#[test]
fn a_compression_without_gravity_is_never_a_regime() {
    let runs: Vec<RunSummary> = [0.02, 0.0557, 0.159, 0.5]
        .par_iter()
        .map(|&pi2| run(pi2, 0.0, 400))
        .collect();
    let mut booked = 0;
    for s in &runs {
        assert!(
            !matches!(
                s.regime,
                Regime::CompressedBeforeLiftOff | Regime::CompressedAfterLiftOff
            ),
            "pi2 {}: {:?} ({})",
            s.pi2,
            s.regime,
            s.status_reason
        );
        if let Some(t) = s.t_compress {
            // Booked inside the blow-up: after the lift-off, at or after the fit window.
            assert!(t > s.t_lo.unwrap(), "pi2 {}", s.pi2);
            assert!(t >= s.alpha_window.unwrap()[0], "pi2 {}", s.pi2);
            assert!(s.status_reason.contains("compression in the blow-up"));
            booked += 1;
        }
    }
    // The cases that motivated the rule are among them.
    assert!(booked >= 1, "no compression in a blow-up");
}

/// Over a grid across the exact boundary of compression before lift-off, every run on one
/// side compresses before lift-off and no run on the other does.
#[test]
fn compression_before_lift_off_follows_the_exact_boundary() {
    let mut points = Vec::new();
    for pi2 in [0.05, 0.2, 0.8] {
        let g = Exact::compression_boundary(pi2);
        for f in [0.8, 0.95, 1.05, 1.25] {
            points.push((pi2, f * g));
        }
    }
    let runs: Vec<(f64, f64, RunSummary)> = points
        .par_iter()
        .map(|&(pi2, pi3)| {
            let s = run_scene(&Scene {
                events: Events {
                    lift_off: true,
                    snap: false,
                },
                t_end: 2.0,
                ..Scene::with_defaults(pi2, pi3, 200)
            });
            (pi2, pi3, s)
        })
        .collect();
    for (pi2, pi3, s) in runs {
        let before = Exact { pi2, pi3 }.compresses_before_lift_off();
        assert_eq!(
            s.regime == Regime::CompressedBeforeLiftOff,
            before,
            "pi2 {pi2} pi3 {pi3}: {:?} ({})",
            s.regime,
            s.status_reason
        );
        if !before {
            assert_eq!(s.regime, Regime::LiftedOff, "pi2 {pi2} pi3 {pi3}");
        }
    }
}
