//! A falling mass at the pulled end (`drive.mass_ratio = pi1`): before lift-off the mass falls
//! as the exact one-body motion of chain and mass (`atwood::exact::FallingMass`), the energy
//! balance holds with the drive's work, a vanishing mass is the prescribed drive, and the
//! sweep scheduler runs such runs on the single-run path with the single-run results.

use atwood::cpu::run::{run_scene, run_scene_observed};
use atwood::cpu::step::Stepper;
use atwood::cpu::wide::{Width, lanes_take};
use atwood::engine::{CpuWork, plan_cpu_work};
use atwood::events::liftoff::LiftOffRule;
use atwood::scene::Scene;
use atwood::scene::chain::initial_chain;
use atwood::summary::record::falling_mass;
use atwood::summary::{RunSummary, Status};
use std::f64::consts::PI;

fn scene(pi2: f64, pi3: f64, pi1: f64, n: u32) -> Scene {
    Scene {
        mass_ratio: pi1,
        t_end: 1.6,
        ..Scene::with_defaults(pi2, pi3, n)
    }
}

/// Largest relative errors of the mass's fall `y_end(0) - y_end(t)` and of its downward speed
/// against the exact `x(t)` and `x'(t)`, over the observations in `[0.1, 0.9] t_LO`.
fn fall_errors(s: &Scene) -> (f64, f64) {
    let chain = initial_chain(s.pi2, s.pulled_length, s.segments_per_length).unwrap();
    let exact = falling_mass(s, chain.pulled_length).expect("a falling mass");
    let (t_lo, y0) = (exact.t_lo(), chain.x[chain.x.len() - 1].y);
    let short = Scene {
        t_end: 0.95 * t_lo,
        ..*s
    };
    let (mut e_x, mut e_v) = (0.0f64, 0.0f64);
    run_scene_observed(&short, LiftOffRule::default(), &mut |st: &Stepper| {
        let t = st.t_obs;
        if t < 0.1 * t_lo || t > 0.9 * t_lo {
            return;
        }
        assert!(st.end_is_free());
        let end = st.n_segments();
        e_x = e_x.max(((y0 - st.x_obs[end].y) / exact.pulled_in(t) - 1.0).abs());
        e_v = e_v.max((-st.v_obs[end].y / exact.speed(t) - 1.0).abs());
    });
    (e_x, e_v)
}

#[test]
fn the_mass_falls_as_chain_and_mass_slide_as_one_body() {
    for (pi2, pi3, pi1) in [(0.5 / PI, 1.0, 0.3), (0.5, 0.0, 0.05)] {
        let coarse = fall_errors(&scene(pi2, pi3, pi1, 100));
        let fine = fall_errors(&scene(pi2, pi3, pi1, 400));
        eprintln!("pi2 {pi2:.4} pi3 {pi3} pi1 {pi1}: fall, speed errors {coarse:?} -> {fine:?}");
        // Four times finer: measured 13 to 16 times smaller (second order); ask for a factor
        // 8, above first order. At 400 per L measured at most 1.3e-5.
        assert!(fine.0 * 8.0 <= coarse.0, "{coarse:?} {fine:?}");
        assert!(fine.1 * 8.0 <= coarse.1, "{coarse:?} {fine:?}");
        assert!(fine.0 < 1e-4 && fine.1 < 1e-4, "{fine:?}");
    }
}

fn strip(s: &RunSummary) -> serde_json::Value {
    let mut v = serde_json::to_value(s).unwrap();
    let o = v.as_object_mut().unwrap();
    o.remove("wall_s");
    o.remove("mass_ratio");
    v
}

/// Relative differences of the numbers two summaries share (`None` where one lacks it).
fn differences(a: &RunSummary, b: &RunSummary) -> Vec<(&'static str, Option<f64>)> {
    let (a, b) = (strip(a), strip(b));
    let mut out = Vec::new();
    for f in atwood::summary::FIELDS {
        let (Some(x), Some(y)) = (a.get(f.name), b.get(f.name)) else {
            continue;
        };
        if let (Some(x), Some(y)) = (x.as_f64(), y.as_f64()) {
            out.push((f.name, Some((x - y).abs() / x.abs().max(1e-300))));
        } else if x != y {
            out.push((f.name, None));
        }
    }
    out
}

/// `pi1 -> 0` is the prescribed drive. With SHAKE the runs agree to round-off but for the
/// lift-off fit, whose clock with a mass is `u(t) = t^2 / 2` in this limit where the
/// prescribed rule fits in `t`: two quadratic fits of the same samples (measured 1.1e-5 apart
/// on `t_lo`, within the fit's noise). Fast projection moves the mass by its own first-order
/// step where the prescribed end follows its exact path: there they agree to the scheme's
/// order (measured 0.18 % on `t_lo`, 0.12 % on `t_kpeak`).
#[test]
fn a_vanishing_mass_is_the_prescribed_drive() {
    use atwood::scene::Scheme;
    for (scheme, rtol, lo_rtol) in [
        (Scheme::Shake, 1e-9, 1e-4),
        (Scheme::FastProjection, 1e-2, 1e-2),
    ] {
        let base = Scene {
            scheme,
            ..scene(0.5 / PI, 1.0, 0.0, 100)
        };
        let prescribed = run_scene(&base);
        let light = run_scene(&Scene {
            mass_ratio: 1e-12,
            ..base
        });
        eprintln!("{scheme:?}: {:?}", differences(&prescribed, &light));
        assert_eq!(prescribed.status, Status::Snapped, "{prescribed:?}");
        assert_eq!(
            (prescribed.status, prescribed.steps),
            (light.status, light.steps)
        );
        let close = |a: Option<f64>, b: Option<f64>, tol: f64, what: &str| {
            let (a, b) = (a.expect(what), b.expect(what));
            assert!(
                (a - b).abs() <= tol * a.abs(),
                "{scheme:?} {what}: {a} vs {b}"
            );
        };
        close(prescribed.t_lo, light.t_lo, lo_rtol, "t_lo");
        close(prescribed.t_kpeak, light.t_kpeak, rtol, "t_kpeak");
        if scheme == Scheme::Shake {
            close(
                Some(prescribed.max_tension),
                Some(light.max_tension),
                rtol,
                "max_tension",
            );
            close(
                prescribed.energy_balance,
                light.energy_balance,
                1e-6,
                "energy_balance",
            );
        }
    }
}

/// The energy ledger books the work the pulled end does on the rest of the chain, with the
/// mass's velocity: a run with a falling mass keeps the balance at the level of the prescribed
/// drive's (measured 4.3e-5 and -6.4e-5 at 100 per L, the prescribed -2.4e-5).
#[test]
fn the_energy_balance_holds_with_a_falling_mass() {
    for pi1 in [0.05, 0.3] {
        let s = run_scene(&scene(0.5 / PI, 1.0, pi1, 100));
        let b = s.energy_balance.expect("the energy was checked");
        assert!(b.abs() < 1e-3, "pi1 {pi1}: {b:e}");
        assert!(s.status != Status::Unstable, "{s:?}");
    }
}

/// The lanes share the chain's masses, so the sweep scheduler leaves runs with a falling mass
/// to the single-run path (and groups the others as before).
#[test]
fn the_sweep_runs_falling_masses_one_at_a_time() {
    let scenes: Vec<Scene> = [0.0, 0.0, 0.0, 0.0, 0.05, 0.1, 0.2, 0.3]
        .iter()
        .enumerate()
        .map(|(i, &pi1)| Scene {
            pi3: 0.25 * i as f64,
            ..scene(0.5 / PI, 0.0, pi1, 100)
        })
        .collect();
    assert_eq!(
        scenes.iter().map(lanes_take).collect::<Vec<_>>(),
        [true, true, true, true, false, false, false, false]
    );
    let plan = plan_cpu_work(&scenes, 1, Width::best().or(Some(Width::X4)));
    for i in 4..8 {
        assert!(plan.contains(&CpuWork::One(i)), "{plan:?}");
    }
    assert!(
        plan.iter()
            .any(|w| matches!(w, CpuWork::Lanes(_, g) if g.len() == 4)),
        "{plan:?}"
    );
}

/// `drive.mass_ratio` is validated as every key is: its range, and a mass too light to pull
/// the chain at rest, each named with its file and line.
#[test]
fn the_mass_ratio_is_validated() {
    use std::path::Path;
    let path = Path::new("scene.toml");
    let text = |pi1: &str, pi3: &str, pulled: &str| {
        format!(
            "[chain]\npi2 = 0.2\npi3 = {pi3}\npulled_length = {pulled}\n[drive]\nmass_ratio = {pi1}\n"
        )
    };
    let ok = Scene::from_text(path, &text("0.3", "1", "1"), &[]).unwrap();
    assert_eq!(ok.mass_ratio, 0.3);
    let e = Scene::from_text(path, &text("1.5", "1", "1"), &[])
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "scene.toml:6: drive.mass_ratio = 1.5 is out of range: allowed [0, 1]"
    );
    let e = Scene::from_text(path, &text("-0.1", "1", "1"), &[])
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("scene.toml:6: drive.mass_ratio = -0.1"),
        "{e}"
    );
    // pi1 pi3 (1 - l_p) = 0.9 * 2.5 * 0.5 > 1: the free side outweighs the mass's pull. The
    // bound is that of the pulled side as discretised (whole segments past the arc's end).
    let e = Scene::from_text(path, &text("0.9", "2.5", "0.5"), &[])
        .unwrap_err()
        .to_string();
    let l_p = initial_chain(0.2, 0.5, 200).unwrap().pulled_length;
    let bound = atwood::scene::parse::number(1.0 / (2.5 * (1.0 - l_p)));
    assert!(
        e.starts_with(&format!(
            "scene.toml:6: drive.mass_ratio = 0.9 is out of range: allowed [0, {bound})"
        )) && e.contains("outweighs")
            && e.contains("(as discretised)"),
        "{e}"
    );
    let e = Scene::from_text(path, &text("0", "1", "1"), &["drive.mass_ratio=2".into()])
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("--set drive.mass_ratio=2: drive.mass_ratio = 2"),
        "{e}"
    );
    let e = Scene::from_text(path, "[drive]\nmass = 0.1\n[chain]\npi2 = 0.2\n", &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("scene.toml:2") && e.contains("mass"), "{e}");
}

/// The `drive_accel` series, the pulled end's mean downward acceleration between samples: the
/// prescribed drive's is 1; a falling mass's follows the exact `x''(t) = A cosh(k t)` before
/// lift-off (compared at the middle of each sample interval), closer on the finer mesh.
#[test]
fn the_drive_acceleration_series_is_the_mass_s_history() {
    use atwood::cpu::run::run_scene_recorded;
    use atwood::scene::Series;
    let recorded = |s: &Scene| {
        let mut s = *s;
        s.output.request(Series::DriveAccel);
        s.output.interval = 0.01;
        let (summary, rec) = run_scene_recorded(&s);
        let rec = rec.expect("the series was asked for");
        let values = rec
            .scalars
            .iter()
            .find(|x| x.0 == Series::DriveAccel)
            .unwrap()
            .1
            .clone();
        (summary, rec.t, values)
    };
    let (_, t, a) = recorded(&scene(0.5 / PI, 1.0, 0.0, 60));
    // NaN at the first sample (no previous one), then exactly 1: the prescribed end's downward
    // speed is t itself.
    assert!(
        t.len() > 100 && a[0].is_nan() && a[1..].iter().all(|&a| a == 1.0),
        "{a:?}"
    );
    let mut errs = Vec::new();
    for n in [100, 400] {
        let s = scene(0.5 / PI, 1.0, 0.3, n);
        let (summary, t, a) = recorded(&s);
        let chain = initial_chain(s.pi2, s.pulled_length, s.segments_per_length).unwrap();
        let exact = falling_mass(&s, chain.pulled_length).unwrap();
        let t_lo = summary.t_lo_theory;
        let mut worst = 0.0f64;
        for (w, &a) in t.windows(2).zip(&a[1..]) {
            let mid = 0.5 * (w[0] + w[1]);
            if (0.1 * t_lo..=0.9 * t_lo).contains(&mid) {
                worst = worst.max((a / exact.acceleration(mid) - 1.0).abs());
            }
        }
        errs.push(worst);
    }
    eprintln!("drive_accel against x''(t) before lift-off, 100 and 400 per L: {errs:?}");
    // Measured 1.3e-2 and 1.2e-3 (the arrivals' impacts within each 0.01 interval): ask for
    // at least first order and the fine mesh within 5e-3.
    assert!(errs[1] * 4.0 <= errs[0] && errs[1] < 5e-3, "{errs:?}");
}

/// The shipped study (`sweeps/falling-mass.toml`, docs/results.md) sweeps `drive.mass_ratio`
/// over `[0, 0.3]` as an axis named `mass_ratio`, with and without gravity.
#[test]
fn the_falling_mass_study_sweeps_the_mass_ratio() {
    let sweep =
        atwood::sweep::Sweep::load(&crate::common::sweep_file("falling-mass.toml")).unwrap();
    assert_eq!(sweep.runs.len(), 14);
    assert_eq!(atwood::sweep::axis_name(&sweep.axes[1].key), "mass_ratio");
    let ratios: Vec<f64> = sweep.runs[..7].iter().map(|s| s.mass_ratio).collect();
    assert_eq!(ratios, [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3]);
    assert!(sweep.runs.iter().all(|s| s.error_estimate));
    assert!(sweep.fields.iter().any(|f| f == "mass_ratio"));
}
