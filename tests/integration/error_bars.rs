//! Error bars from the run at half the resolution (`numerics.error_estimate`) and the
//! resolution chosen from the requested accuracy (`numerics.resolution = "auto"`):
//! docs/numerics.md, "Resolution" and "Error bars".

use atwood::engine::Engine;
use atwood::scene::{Events, Resolution, Scene, auto_segments_per_length};
use atwood::summary::{Health, Regime, RunSummary};
use atwood::sweep::Sweep;
use rayon::prelude::*;
use std::f64::consts::PI;
use std::path::Path;

fn with_bars(pi2: f64, pi3: f64, n: u32, lift_off_only: bool) -> Scene {
    let mut s = Scene {
        t_end: 2.0,
        error_estimate: true,
        ..Scene::with_defaults(pi2, pi3, n)
    };
    if lift_off_only {
        s.events = Events {
            lift_off: true,
            snap: false,
        };
    }
    s
}

/// The fraction of runs whose `t_lo` error bar must bracket the exact value (the issue's
/// target: a two-grid estimate is a bound in most, not all, runs).
const T_LO_BRACKET_FRACTION: f64 = 0.9;

/// Across a sweep of `pi2` (0.03 to 1) and `pi3` (0 to 1.5), at the resolution `"auto"`
/// gives for the default `t_lo_rtol`, the error bar of `t_lo` brackets the exact lift-off
/// time in at least 90 % of the runs, through the engine's own path.
#[test]
fn t_lo_error_bars_bracket_the_exact_value() {
    let mut scenes = Vec::new();
    for pi2 in [0.03, 0.06, 0.12, 0.25, 0.5, 1.0] {
        for pi3 in [0.0, 0.5, 1.0, 1.5] {
            let n = auto_segments_per_length(pi2, 1e-2, None, true, 100);
            scenes.push(Scene {
                resolution: Resolution::Auto,
                ..with_bars(pi2, pi3, n, true)
            });
        }
    }
    let runs = Engine::cpu(None).unwrap().run_all(&scenes).unwrap();
    let mut inside = 0;
    for (s, _) in &runs {
        let (t, err) = (s.t_lo.unwrap(), s.t_lo_err.unwrap());
        let off = (t - s.t_lo_theory).abs();
        eprintln!(
            "pi2 {} pi3 {} n {}: |t_lo - exact| {off:.2e}, bar {err:.2e}",
            s.pi2, s.pi3, s.segments_per_length
        );
        assert_eq!(s.health, Health::Resolved, "{}", s.status_reason);
        inside += (off <= err) as usize;
    }
    let fraction = inside as f64 / runs.len() as f64;
    assert!(
        fraction >= T_LO_BRACKET_FRACTION,
        "{inside} of {} bracketed",
        runs.len()
    );
}

/// The `t_star` accuracy the rule's tests ask for: the finest `numerics.t_star_rtol` allows.
const T_STAR_RTOL: f64 = 1e-2;

/// On the four reference scenes (`pi2` 1/(2 pi) and 0.5, `pi3` 0 and 1) at 800 per L, the
/// error bar of `t_star` brackets its difference from a run at four times the resolution; and
/// at the mesh `"auto"` gives for `t_star_rtol = 1e-2` (322 and 476 per L, below that study's
/// fine reference), `t_star` lies within 1e-2 of the same fine run.
#[test]
fn t_star_error_bars_bracket_a_four_times_finer_run() {
    let mut cases = Vec::new();
    for pi2 in [0.5 / PI, 0.5] {
        for pi3 in [0.0, 1.0] {
            cases.push((pi2, pi3));
        }
    }
    let runs: Vec<(RunSummary, RunSummary, RunSummary)> = cases
        .par_iter()
        .map(|&(pi2, pi3)| {
            let scene = with_bars(pi2, pi3, 800, false);
            let fine = atwood::cpu::run::run_scene(&Scene {
                segments_per_length: 3200,
                error_estimate: false,
                ..scene
            });
            let n = auto_segments_per_length(pi2, 1e-2, Some(T_STAR_RTOL), false, 100);
            let ruled = atwood::cpu::run::run_scene(&Scene {
                segments_per_length: n,
                error_estimate: false,
                resolution: Resolution::Auto,
                t_star_rtol: Some(T_STAR_RTOL),
                ..scene
            });
            let e = Engine::cpu(Some(1)).unwrap();
            (e.run_all(&[scene]).unwrap().remove(0).0, fine, ruled)
        })
        .collect();
    for (s, fine, ruled) in runs {
        let what = format!("pi2 {} pi3 {}", s.pi2, s.pi3);
        let (t, err) = (s.t_star.unwrap(), s.t_star_err.expect("a bar"));
        let t_ref = fine.t_star.unwrap();
        let off = (t - t_ref).abs();
        eprintln!("{what}: |t* - t*(3200 per L)| {off:.2e}, bar {err:.2e}");
        assert!(off <= err, "{what}: {off} > {err}");
        assert_eq!(ruled.health, Health::Resolved, "{}", ruled.status_reason);
        let rel = (ruled.t_star.expect("a fit") / t_ref - 1.0).abs();
        eprintln!(
            "{what}: at {} per L (t_star_rtol {T_STAR_RTOL:e}) |t*/t*(3200) - 1| {rel:.2e}",
            ruled.segments_per_length
        );
        assert!(rel <= T_STAR_RTOL, "{what}: {rel:e}");
    }
}

/// `t_star_rtol` asks the mesh the snap envelope needs (and 40 segments across the radius),
/// and a run past lift-off on a coarser mesh is `under_resolved`.
#[test]
fn t_star_rtol_sets_the_mesh_and_flags_a_coarser_one() {
    let path = Path::new("snap.toml");
    let text = "[chain]\npi2 = 0.05\n[numerics]\nresolution = \"auto\"\nsegments_per_length = 100\nt_star_rtol = 2e-2\n";
    let s = Scene::from_text(path, text, &[]).unwrap();
    assert_eq!(
        s.segments_per_length, 800,
        "40 across the radius: 40 / 0.05"
    );
    let big = Scene::from_text(path, text, &["chain.pi2=2".into()]).unwrap();
    assert_eq!(
        big.segments_per_length, 576,
        "(2.5 + 4.5 * 2) / 2e-2 = 575, even"
    );
    let err = Scene::from_text(path, text, &["numerics.t_star_rtol=5e-3".into()])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("numerics.t_star_rtol") && err.contains("0.01"),
        "{err}"
    );
    // pi2 = 0.5 needs (2.5 + 2.25) / 2e-2 = 237.5 per L: 200 is too coarse, 240 is not.
    let run = |n: u32| {
        atwood::cpu::run::run_scene(&Scene {
            t_star_rtol: Some(2e-2),
            t_end: 2.0,
            ..Scene::with_defaults(0.5, 0.0, n)
        })
    };
    let (coarse, fine) = (run(200), run(240));
    assert_eq!(fine.regime, Regime::Snapped, "{}", fine.status_reason);
    assert_eq!(fine.health, Health::Resolved, "{}", fine.status_reason);
    assert_eq!(coarse.regime, Regime::Snapped, "{}", coarse.status_reason);
    assert_eq!(coarse.health, Health::UnderResolved);
    assert!(
        coarse.status_reason.contains("t_star_rtol"),
        "{}",
        coarse.status_reason
    );
    // Without t_star_rtol the same run is resolved.
    let plain = atwood::cpu::run::run_scene(&Scene {
        t_end: 2.0,
        ..Scene::with_defaults(0.5, 0.0, 200)
    });
    assert_eq!(plain.health, Health::Resolved, "{}", plain.status_reason);
}

/// The regimes of a small sweep hold when every run's resolution is doubled, or the runs
/// whose regime changes are marked `unconverged` (the doubled run's error bars come from the
/// run at the first resolution).
#[test]
fn a_regime_that_changes_with_the_mesh_is_unconverged() {
    let points = [(0.05, 0.0), (0.1, 1.5), (0.3, 2.5), (0.5, 1.0), (0.2, 0.5)];
    let level = |n: u32| -> Vec<RunSummary> {
        let scenes: Vec<Scene> = points
            .iter()
            .map(|&(pi2, pi3)| with_bars(pi2, pi3, n, false))
            .collect();
        Engine::cpu(None)
            .unwrap()
            .run_all(&scenes)
            .unwrap()
            .into_iter()
            .map(|r| r.0)
            .collect()
    };
    let (once, twice) = (level(100), level(200));
    let mut changed = 0;
    for (a, b) in once.iter().zip(&twice) {
        if a.regime != b.regime {
            changed += 1;
            // Unconverged, or already marked otherwise (under-resolved, unstable).
            assert!(
                b.health != Health::Resolved,
                "pi2 {} pi3 {}: {:?} -> {:?} kept as {:?}",
                a.pi2,
                a.pi3,
                a.regime,
                b.regime,
                b.health
            );
        } else if b.health == Health::Unconverged {
            panic!("pi2 {} pi3 {}: unconverged, same regime", a.pi2, a.pi3);
        }
    }
    eprintln!("{changed} of {} changed regime", points.len());
}

/// `"auto"` gives each pulley what it needs, twice that with error bars, at least the given
/// count, even; the dry run's cost counts the second level.
#[test]
fn auto_resolution_follows_the_pulley_and_the_dry_run_counts_the_bars() {
    let text =
        "[chain]\npi2 = 0.05\n[numerics]\nresolution = \"auto\"\nsegments_per_length = 100\n";
    let path = Path::new("auto.toml");
    let s = Scene::from_text(path, text, &[]).unwrap();
    assert_eq!(s.segments_per_length, 160, "8 / 0.05");
    assert!(s.pi2 * s.segments_per_length as f64 >= 8.0);
    let bars = Scene::from_text(path, text, &["numerics.error_estimate=true".into()]).unwrap();
    assert_eq!(bars.segments_per_length, 320);
    let big = Scene::from_text(path, text, &["chain.pi2=2".into()]).unwrap();
    assert_eq!(big.segments_per_length, 100, "the floor");
    let odd = Scene::from_text(path, text, &["chain.pi2=0.07".into()]).unwrap();
    assert_eq!(odd.segments_per_length % 2, 0);
    assert!(0.07 * odd.segments_per_length as f64 >= 8.0);
    let err = Scene::from_text(path, text, &["numerics.resolution=\"fine\"".into()])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("numerics.resolution") && err.contains("\"auto\""),
        "{err}"
    );
    let err = Scene::from_text(path, text, &["numerics.error_estimate=1".into()])
        .unwrap_err()
        .to_string();
    assert!(err.contains("error_estimate"), "{err}");
    // The dry run's estimate: the second level costs a quarter more.
    let sweep = |extra: &str| {
        let t = format!(
            "[chain]\npi2 = 0.2\n[numerics]\nsegments_per_length = 100\n{extra}\n[[sweep.axis]]\nkey = \"chain.pi3\"\nlin = [0.0, 1.0]\nn = 3\n"
        );
        Sweep::from_text(Path::new("s.toml"), &t)
            .unwrap()
            .estimate(1)
    };
    let (plain, with) = (sweep(""), sweep("error_estimate = true"));
    assert!((with.node_steps / plain.node_steps - 1.25).abs() < 1e-12);
}
