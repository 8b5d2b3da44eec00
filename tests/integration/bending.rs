//! Bending stiffness (`chain.bending = B / (rho a L^3)`): the known solution (a pinned-free
//! rod's first flexural mode), the energy balance with bending, the step rule and the
//! validation, a scene with `bending = 0` the string's, and the scheduler keeping rods out of
//! the SIMD lanes. (The GPU path's rods: tests/integration/gpu.rs; that `bending = 0` gives the
//! results of the engine before bending, bit for bit, was checked against that build by hand:
//! docs/numerics.md.)

use atwood::cpu::run::run_scene;
use atwood::cpu::step::Stepper;
use atwood::cpu::wide::lanes_take;
use atwood::math::Vec2;
use atwood::scene::Scene;
use atwood::summary::Status;
use std::path::Path;

/// `beta L` of the first flexural mode of a pinned-free (hinged-free) Euler-Bernoulli beam:
/// the first positive root of `tan x = tanh x` (Blevins, "Formulas for natural frequency and
/// mode shape", table 8-1). Its frequency is `omega = (beta L)^2 sqrt(B / (rho L^4))`.
const PINNED_FREE_BETA_L: f64 = 3.926_602_312_047_919;

/// The mode shape `W(s) = sin(beta s) + (sin(beta L) / sinh(beta L)) sinh(beta s)` (pin at
/// `s = 0`) and its slope, for a rod of length 1.
fn mode(s: f64) -> (f64, f64) {
    let b = PINNED_FREE_BETA_L;
    let c = b.sin() / b.sinh();
    (
        (b * s).sin() + c * (b * s).sinh(),
        b * ((b * s).cos() + c * (b * s).cosh()),
    )
}

/// The relative error of the first flexural frequency of a rod of length 1 in `n` segments,
/// bending stiffness `b`: the rod lies level, held at the pulled end (the pin) far beside
/// the pulley, and falls with it (`pi3 = 1`: the pin's prescribed acceleration is gravity's,
/// so in the falling frame the rod is free of gravity). It starts at rest bent to `eps W(s)`, built
/// from its slope so that every segment is `ds` long; the free end's height over the pin then
/// oscillates as `eps W(1) cos(omega t)`, whose period is read from its zero crossings over
/// two periods.
fn frequency_error(n: usize, b: f64, eps: f64) -> f64 {
    let ds = 1.0 / n as f64;
    // Node n is the pin at (6, 0), far from the pulley (radius 0.1 at the origin); node 0
    // the free end, at s = 1 from the pin.
    let mut x = vec![Vec2::zeros(); n + 1];
    x[n] = Vec2::new(6.0, 0.0);
    for i in (0..n).rev() {
        let s_mid = (n - i) as f64 * ds - 0.5 * ds;
        let slope = eps * mode(s_mid).1;
        let theta = slope.atan();
        x[i] = x[i + 1] + ds * Vec2::new(-theta.cos(), theta.sin());
    }
    let mut st = Stepper::with_terms(x, ds, 0.1, 1.0, 0.0, b, 0.0);
    let omega = PINNED_FREE_BETA_L.powi(2) * b.sqrt();
    let period = 2.0 * std::f64::consts::PI / omega;
    // A tenth of the stability limit ds^2 / (2 sqrt(B)): the time error of mode 1,
    // (h omega)^2 / 24, is then below 1e-7.
    let h = 0.05 * ds * ds / b.sqrt();
    let mut crossings = Vec::new();
    let rel = |st: &Stepper| st.x[0].y - st.x[n].y;
    let mut prev = (st.t, rel(&st));
    while st.t < 2.2 * period {
        st.step(h).expect("the rod steps");
        let now = (st.t, rel(&st));
        if prev.1 != 0.0 && prev.1.signum() != now.1.signum() {
            crossings.push(prev.0 + (now.0 - prev.0) * prev.1 / (prev.1 - now.1));
        }
        prev = now;
    }
    assert!(
        crossings.len() >= 4,
        "{} crossings at {n} segments",
        crossings.len()
    );
    let half_periods: Vec<f64> = crossings.windows(2).map(|w| w[1] - w[0]).collect();
    let measured = 2.0 * half_periods.iter().sum::<f64>() / half_periods.len() as f64;
    measured / period - 1.0
}

#[test]
fn a_pinned_free_rod_oscillates_at_its_first_flexural_frequency() {
    // The discrete rod's error is its second-order spatial error: it falls by about 4 per
    // halving of ds (measured: 8.1e-3, 2.0e-3, 5.2e-4 at 16, 32, 64 segments, orders 1.98
    // and 1.97), and the mode's amplitude (1e-3) puts the nonlinear shift near 1e-6.
    let errors: Vec<f64> = [16, 32, 64]
        .iter()
        .map(|&n| frequency_error(n, 1.0, 1e-3))
        .collect();
    for w in errors.windows(2) {
        let order = (w[0] / w[1]).abs().log2();
        assert!(
            (1.7..2.3).contains(&order),
            "observed order {order:.2} ({errors:?})"
        );
    }
    assert!(errors[2].abs() < 2e-3, "{errors:?}");
    // The frequency scales as sqrt(B): a stiffness 100 times smaller, the same relative error.
    let soft = frequency_error(32, 0.01, 1e-3);
    assert!(
        (soft - errors[1]).abs() < 1e-4,
        "{soft} against {}",
        errors[1]
    );
}

fn scene(bending: f64, n: u32) -> Scene {
    Scene {
        bending,
        t_end: 1.6,
        ..Scene::with_defaults(1.0 / (2.0 * std::f64::consts::PI), 0.0, n)
    }
}

#[test]
fn a_rod_conserves_energy_and_follows_its_bending_wave() {
    let b = 1e-4;
    let s = scene(b, 100);
    let r = run_scene(&s);
    assert_eq!(r.bending, b);
    assert!(
        matches!(r.status, Status::Completed | Status::Snapped),
        "{:?}: {}",
        r.status,
        r.status_reason
    );
    // The ledger books the bending energy and the drive's work through the end's bending
    // force: the balance is that of the string's runs (the energy check ends a run at 2 %).
    let balance = r.energy_balance.expect("checked");
    assert!(balance.abs() < 2e-3, "energy balance {balance:e}");
    // The step follows sqrt(T + 4 B / ds^2) >= 2 sqrt(B) / ds.
    let ds = 1.0 / 100.0;
    let bound = s.cfl * ds / (4.0 * b / (ds * ds)).sqrt();
    assert!(r.dt_max <= bound * (1.0 + 1e-12), "{} > {bound}", r.dt_max);
    // The lift-off is the string's to the bending length's effect: t_lo within 1 %.
    let t_lo = r.t_lo.expect("lifted off");
    assert!((t_lo / r.t_lo_theory - 1.0).abs() < 1e-2, "{t_lo}");
}

#[test]
fn without_bending_the_string_runs_as_before() {
    // `bending = 0` set explicitly is the default scene, and the same run; the lanes take it,
    // and with bending the single-run path does.
    let text =
        "[chain]\npi2 = 0.15915494309189535\n[numerics]\nsegments_per_length = 60\nt_end = 1.5\n";
    let plain = Scene::from_text(Path::new("s.toml"), text, &[]).unwrap();
    let zero =
        Scene::from_text(Path::new("s.toml"), text, &["chain.bending=0".to_string()]).unwrap();
    assert_eq!(plain, zero);
    let (a, b) = (run_scene(&plain), run_scene(&zero));
    assert_eq!(
        serde_json::to_string(&atwood::summary::RunSummary { wall_s: 0.0, ..a }).unwrap(),
        serde_json::to_string(&atwood::summary::RunSummary { wall_s: 0.0, ..b }).unwrap()
    );
    assert!(lanes_take(&plain));
    assert!(!lanes_take(&Scene {
        bending: 1e-5,
        ..plain
    }));
}

#[test]
fn bending_is_validated_with_its_key_and_range() {
    let text = "[chain]\npi2 = 0.2\nbending = 2.0\n";
    let e = Scene::from_text(Path::new("rod.toml"), text, &[])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("rod.toml:3") && e.contains("chain.bending") && e.contains("[0, 1]"),
        "{e}"
    );
    let e = Scene::from_text(
        Path::new("rod.toml"),
        "[chain]\npi2 = 0.2\n",
        &["chain.bending=-1e-3".to_string()],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("chain.bending") && e.contains("[0, 1]"), "{e}");
    // A fixed step beyond the bending wave's limit is refused with the bound, for both
    // schemes; within it, accepted.
    for scheme in ["shake", "fast_projection"] {
        let text = format!(
            "[chain]\npi2 = 0.2\nbending = 1e-2\n[numerics]\nsegments_per_length = 100\nscheme = \"{scheme}\"\ndt = 5e-4\n"
        );
        let e = Scene::from_text(Path::new("rod.toml"), &text, &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("numerics.dt") && e.contains("4 bending S/ds^2") && e.contains("rod.toml:7"),
            "{e}"
        );
        let ok = Scene::from_text(Path::new("rod.toml"), &text.replace("5e-4", "1e-4"), &[]);
        assert!(ok.is_ok(), "{ok:?}");
    }
}

#[test]
fn a_rod_may_carry_compression() {
    // A stiff rod on the pulley is pushed by its own bending at the arc's ends: its tension
    // goes negative early, which for a string ends the run `compressed`. A rod bends instead
    // of going slack: the run goes on, and `t_compress` says when.
    let s = Scene {
        t_end: 0.3,
        ..scene(1e-2, 100)
    };
    let r = run_scene(&s);
    assert_eq!(r.status, Status::Completed, "{}", r.status_reason);
    let t_c = r.t_compress.expect("compressed");
    assert!(t_c < 0.3 && r.min_tension < 0.0, "{t_c} {}", r.min_tension);
    let string = run_scene(&Scene { bending: 0.0, ..s });
    assert!(string.t_compress.is_none());
}
