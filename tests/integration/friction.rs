//! Coulomb friction on the pulley (`contact.friction = mu`): before lift-off the chain slides
//! as the exact solution with friction (`atwood::exact::Friction`) says, a prescribed pull's
//! lift-off does not move with `mu` while a falling mass's does, a mass is held exactly where
//! the capstan bound holds it, the friction only takes energy, `mu -> 0` is the frictionless
//! run, a stretch sliding between two stuck nodes sticks, and the key is validated and kept to
//! the paths that have it.

use atwood::cpu::run::{run_scene, run_scene_observed};
use atwood::cpu::step::Stepper;
use atwood::cpu::wide::lanes_take;
use atwood::events::liftoff::LiftOffRule;
use atwood::exact::Friction;
use atwood::report::verify::pre_liftoff_errors;
use atwood::scene::chain::initial_chain;
use atwood::scene::{Scene, Scheme};
use atwood::summary::Status;
use std::f64::consts::PI;

fn scene(pi2: f64, pi3: f64, pi1: f64, mu: f64, n: u32) -> Scene {
    Scene {
        mass_ratio: pi1,
        friction: mu,
        t_end: 1.6,
        ..Scene::with_defaults(pi2, pi3, n)
    }
}

/// The tension profile, the arc's pressure, the contact point and the speed before lift-off
/// converge to the exact solution with friction, for the prescribed drive and a falling mass.
#[test]
fn pre_lift_off_with_friction_converges_to_the_exact_solution() {
    const TIMES: [f64; 3] = [0.2, 0.4, 0.6];
    for (pi2, pi3, pi1, mu) in [(0.5 / PI, 1.0, 0.0, 0.3), (0.5 / PI, 1.0, 0.2, 0.2)] {
        let at = |n| {
            pre_liftoff_errors(
                &Scene {
                    t_end: 0.7,
                    ..scene(pi2, pi3, pi1, mu, n)
                },
                &TIMES,
            )
        };
        let (coarse, fine) = (at(100), at(400));
        for (c, f) in coarse.iter().zip(&fine) {
            eprintln!("pi1 {pi1} mu {mu} t {:.2}: coarse {c:?}\n  fine {f:?}", f.t);
            // Four times finer: ask for first order (a factor 4) on the window means, as the
            // frictionless test asks for a factor 8 at eight times finer.
            assert!(
                f.tension_mean_rel_l2 * 4.0 <= c.tension_mean_rel_l2,
                "T: {c:?}\n{f:?}"
            );
            assert!(
                f.pressure_mean_rel_l2 * 4.0 <= c.pressure_mean_rel_l2,
                "P: {c:?}\n{f:?}"
            );
            assert!(f.s_c_rel_err * 8.0 <= c.s_c_rel_err, "s_C: {c:?}\n{f:?}");
            assert!(f.tension_mean_rel_l2 < 1e-3, "{f:?}");
            assert!(f.s_c_rel_err < 1e-5 && f.speed_rel_err < 1e-3, "{f:?}");
        }
    }
}

/// The pressure at C is the free side's, `((A + g) s_C - v^2) / R`, whatever the friction: a
/// prescribed pull lifts off at the frictionless time for any `mu`, where a falling mass,
/// which the friction slows, lifts off later, at the time of its own exact motion.
#[test]
fn friction_moves_a_falling_mass_s_lift_off_only() {
    let t_lo = |pi1, mu| {
        let s = run_scene(&scene(0.5 / PI, 1.0, pi1, mu, 200));
        assert!(s.t_lo.is_some(), "pi1 {pi1} mu {mu}: {s:?}");
        (s.t_lo.unwrap(), s.t_lo_theory)
    };
    let (free, _) = t_lo(0.0, 0.0);
    for mu in [0.1, 0.3] {
        let (t, theory) = t_lo(0.0, mu);
        eprintln!("prescribed mu {mu}: t_lo {t} (frictionless {free}, exact {theory})");
        assert!((theory - 1.0).abs() < 1e-12);
        // Measured 7.1e-5 and 6.7e-4 apart at 200 per L, against a lift-off error of 2.3e-4
        // without friction: within the rule's envelope 0.08 / (R/ds) = 2.5e-3.
        assert!((t / free - 1.0).abs() < 2.5e-3, "{t} {free}");
    }
    let (t0, _) = t_lo(0.1, 0.0);
    let (t1, theory) = t_lo(0.1, 0.3);
    eprintln!("pi1 0.1: t_lo {t0} -> {t1} at mu 0.3 (exact {theory})");
    assert!(theory > 1.15 * t0, "{theory} {t0}");
    assert!((t1 / theory - 1.0).abs() < 2.5e-3, "{t1} {theory}");
}

/// The capstan relation, in a static scene: a falling mass at rest is held exactly where
/// `1/pi1 + g l_p <= e^(mu pi) g + g R G` (the capstan `T2 = T1 e^(mu pi)` with the arc's
/// weight, `atwood::exact::Friction::holds`). Five per cent above the threshold nothing moves
/// and nothing lifts off; five per cent below, the mass falls.
#[test]
fn a_mass_is_held_where_the_capstan_bound_holds() {
    let (pi2, pi1, n) = (0.1, 0.3, 100);
    let chain = initial_chain(pi2, 1.0, n).unwrap();
    let exact = |mu| Friction {
        pi1,
        pi2,
        pi3: 1.0,
        pulled: chain.pulled_length,
        mu,
    };
    let (mut lo, mut hi) = (0.0, 2.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if exact(mid).holds() {
            hi = mid
        } else {
            lo = mid
        }
    }
    let mu_c = 0.5 * (lo + hi);
    let capstan = (1.0 / pi1 + chain.pulled_length).ln() / PI;
    eprintln!("held from mu = {mu_c:.4} (the bare capstan without the arc's weight: {capstan:.4})");
    let fall = |mu: f64, bending: f64, t_end: f64| {
        let s = Scene {
            t_end,
            bending,
            ..scene(pi2, 1.0, pi1, mu, n)
        };
        let mut y = (f64::NAN, f64::NAN);
        // The nodes on the arc at rest, and how far they moved.
        let (mut arc, mut moved) = (Vec::new(), 0.0f64);
        let summary = run_scene_observed(&s, LiftOffRule::default(), &mut |st: &Stepper| {
            let end = st.n_segments();
            if st.t_obs == 0.0 {
                y.0 = st.x_obs[end].y;
                arc = (0..end)
                    .filter(|&i| st.contact_obs[i])
                    .map(|i| (i, st.x_obs[i]))
                    .collect();
            }
            y.1 = st.x_obs[end].y;
            for &(i, p) in &arc {
                moved = moved.max((st.x_obs[i] - p).norm());
            }
        });
        assert!(arc.len() > 20, "{}", arc.len());
        (summary, y.0 - y.1, moved)
    };
    // Held: 5 % above the threshold, 1 % above it (where the pulled side swings most below
    // the stuck arc) for longer, and with bending (whose forces a stuck node must not feel).
    for (f, bending, t_end) in [(1.05, 0.0, 0.5), (1.01, 0.0, 2.5), (1.05, 1e-4, 0.5)] {
        let (held, drop, moved) = fall(f * mu_c, bending, t_end);
        eprintln!(
            "mu {:.4}, B {bending}: {:?}, the arc moved {moved:e}, the mass fell {drop:e}",
            f * mu_c,
            held.status
        );
        assert_eq!(held.status, Status::Completed, "{held:?}");
        assert!(held.t_lo.is_none() && held.t_lo_theory.is_nan(), "{held:?}");
        // The arc sticks where it is; the mass only settles with its pulled side, whose first
        // node hangs off the vertical below the arc's last chord (measured 1.2e-7 by t = 0.5).
        // 1 % above the threshold that swing's tension can pass the bound for a moment: the arc
        // slips and sticks again (measured 3.8e-9 by t = 2.5), as a real held chain would.
        // A rod at rest is not in equilibrium where its straight sides meet the arc: its bending
        // forces settle the nodes there (measured 7.4e-5 at B = 1e-4); the run must not stall.
        if bending > 0.0 {
            assert!(moved < 1e-3, "{moved:e}");
        } else if f > 1.02 {
            assert_eq!(moved, 0.0);
        } else {
            assert!(moved < 1e-6, "{moved:e}");
        }
        assert!(drop.abs() < 1e-5, "{drop:e}");
    }
    let (slides, drop, moved) = fall(0.95 * mu_c, 0.0, 0.5);
    assert!(moved > 1e-3, "{moved:e}");
    let want = exact(0.95 * mu_c).motion(0.5).0;
    eprintln!(
        "mu {:.4}: the mass fell {drop:e} (exact {want:e})",
        0.95 * mu_c
    );
    assert_eq!(slides.status, Status::Completed, "{slides:?}");
    // It starts slowly (A(0) is small near the threshold): within 10 % of the exact fall.
    assert!(
        drop > 0.0 && (drop / want - 1.0).abs() < 0.1,
        "{drop:e} {want:e}"
    );
}

/// The friction takes energy and never gives it: its power on the chain is never positive at
/// any step, no node on the disk slides against its own motion within a step (the friction
/// opposes the slide it acts on: a slide it would reverse sticks), the run loses a share of the
/// pull's work to it, and the balance with the friction's work booked stays small (first order
/// in the mesh: measured -3.8e-4 at 100 per L, -9.8e-5 at 400, while the run loses 54 % of the
/// work by `t = 0.9`).
#[test]
fn friction_dissipates_energy_and_never_gains_it() {
    for (pi1, mu) in [(0.0, 0.3), (0.1, 0.15)] {
        let (mut worst, mut against, mut sliding) = (f64::NEG_INFINITY, 0usize, 0usize);
        let s = run_scene_observed(
            &scene(0.5 / PI, 1.0, pi1, mu, 100),
            LiftOffRule::default(),
            &mut |st: &Stepper| {
                worst = worst.max(st.friction_power_obs);
                // A node on the disk before and after the step, sliding: its displacement along
                // the tangent has the sign of its velocity there.
                for i in 0..st.n_segments() {
                    if !(st.contact_obs[i] && st.contact[i]) || st.pinned[i] {
                        continue;
                    }
                    let t = atwood::cpu::step::tangent(st.x_obs[i] / st.x_obs[i].norm());
                    let (v_t, d_t) = (st.v_obs[i].dot(&t), (st.x[i] - st.x_obs[i]).dot(&t));
                    if v_t.abs() > 1e-6 {
                        sliding += 1;
                        against += (v_t * d_t < 0.0) as usize;
                    }
                }
            },
        );
        eprintln!(
            "pi1 {pi1} mu {mu}: {against} of {sliding} sliding node-steps against their motion"
        );
        assert!(sliding > 1000 && against == 0, "{against} of {sliding}");
        let balance = s.energy_balance.expect("checked");
        let loss = s.friction_loss.expect("friction");
        eprintln!(
            "pi1 {pi1} mu {mu}: {:?}, balance {balance:e}, loss {loss}, largest power {worst:e}",
            s.status
        );
        assert!(
            matches!(s.status, Status::Snapped | Status::Completed),
            "{s:?}"
        );
        assert!(worst <= 0.0, "the friction gave energy: {worst:e}");
        assert!(loss > 0.05, "{loss}");
        assert!(balance.abs() < 2e-3, "{balance:e}");
    }
}

/// A stretch of sliding contacts held at both ends by stuck nodes cannot slide (its nodes on the
/// disk have one constraint more than coordinates: a singular system) and sticks: a falling mass
/// held at `mu = 0.5` on a coarse mesh (50 per L), whose second step failed so (two nodes sliding
/// back between stuck ones), steps on to `t = 0.5`, and after no step is such a stretch left.
#[test]
fn a_stretch_held_at_both_ends_sticks() {
    use atwood::cpu::step::Slip;
    let s = Scene {
        t_end: 0.5,
        ..scene(0.1, 1.0, 0.3, 0.5, 50)
    };
    let chain = initial_chain(s.pi2, s.pulled_length, s.segments_per_length).unwrap();
    let mut st = Stepper::for_scene(&s, &chain);
    let bound = (1.0 + s.pi3) * (chain.x.len() - 1) as f64 * chain.ds;
    let (mut prev, mut steps, mut held) = (None, 0, 0);
    while st.t < s.t_end {
        let h = atwood::cpu::run::next_dt(&st, &s, bound, prev);
        prev = Some(h);
        st.step(h).unwrap_or_else(|e| panic!("step {steps}: {e:?}"));
        steps += 1;
        // The step's contacts (at its start) as runs of sliding nodes between stuck ones.
        let n = st.n_segments();
        let stuck = |i: usize| st.slip(i) == Slip::Stuck;
        held += (0..n).filter(|&i| stuck(i)).count();
        let mut i = 0;
        while i < n {
            if !st.contact_obs[i] || stuck(i) {
                i += 1;
                continue;
            }
            let start = i;
            while i < n && st.contact_obs[i] && !stuck(i) {
                i += 1;
            }
            assert!(
                !(start > 0 && stuck(start - 1) && i < n && stuck(i)),
                "step {steps}: nodes {start}..{i} slide between stuck nodes"
            );
        }
    }
    assert!(held > 0, "no node stuck");
}

/// `mu -> 0` is the frictionless run: the friction path (its slides, trials and columns) gives
/// the frictionless results to round-off, and `mu = 0` is the frictionless code path.
#[test]
fn vanishing_friction_is_the_frictionless_run() {
    let base = scene(0.5 / PI, 1.0, 0.0, 0.0, 100);
    let free = run_scene(&base);
    let tiny = run_scene(&Scene {
        friction: 1e-12,
        ..base
    });
    assert_eq!(free.status, Status::Snapped, "{free:?}");
    assert_eq!((free.status, free.steps), (tiny.status, tiny.steps));
    for (what, a, b) in [
        ("t_lo", free.t_lo, tiny.t_lo),
        ("t_kpeak", free.t_kpeak, tiny.t_kpeak),
        (
            "max_tension",
            Some(free.max_tension),
            Some(tiny.max_tension),
        ),
    ] {
        let (a, b) = (a.expect(what), b.expect(what));
        // Measured below 1e-11: the Newton tolerance, from the warm start of the first step.
        assert!((a - b).abs() <= 1e-8 * a.abs(), "{what}: {a} {b}");
    }
    assert!(free.friction_loss.is_none() && tiny.friction_loss.unwrap() < 1e-9);
    let exact = Friction::of(&base, free.pulled_length);
    assert!((exact.t_lo() - free.t_lo_theory).abs() < 1e-12);
}

/// `contact.friction` is validated as every key is, is refused with the fast projection, and
/// its runs take the single-run CPU path on the CPU (not the lanes) and run on the GPU path.
#[test]
fn the_friction_is_validated_and_kept_to_its_path() {
    use std::path::Path;
    let path = Path::new("scene.toml");
    let text = |mu: &str, extra: &str| {
        format!("[chain]\npi2 = 0.2\npi3 = 1\n[contact]\nfriction = {mu}\n{extra}")
    };
    let ok = Scene::from_text(path, &text("0.3", ""), &[]).unwrap();
    assert_eq!(ok.friction, 0.3);
    assert!(!lanes_take(&ok));
    assert!(lanes_take(&Scene {
        friction: 0.0,
        ..ok
    }));
    let e = Scene::from_text(path, &text("1.5", ""), &[])
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "scene.toml:5: contact.friction = 1.5 is out of range: allowed [0, 1]"
    );
    let e = Scene::from_text(path, &text("-0.1", ""), &[])
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("scene.toml:5: contact.friction = -0.1"),
        "{e}"
    );
    let e = Scene::from_text(
        path,
        &text("0.2", "[numerics]\nscheme = \"fast_projection\"\n"),
        &[],
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.starts_with("scene.toml:5: contact.friction = 0.2 needs numerics.scheme = \"shake\""),
        "{e}"
    );
    let fast = Scene::from_text(
        path,
        &text("0", "[numerics]\nscheme = \"fast_projection\"\n"),
        &[],
    )
    .unwrap();
    assert_eq!(fast.scheme, Scheme::FastProjection);
    let e = Scene::from_text(path, &text("0", ""), &["contact.mu=0.1".into()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("mu"), "{e}");
    // A fixed step's bound counts the friction's tension: on a sliding arc it grows by up to
    // e^(mu pi), 23 times at mu = 1, so a step the frictionless chain takes is refused.
    let dt = "[numerics]\nsegments_per_length = 100\ndt = 2e-3\n";
    assert!(Scene::from_text(path, &text("0", dt), &[]).is_ok());
    let e = Scene::from_text(path, &text("1", dt), &[])
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("scene.toml:8: numerics.dt = 0.002 is out of range"),
        "{e}"
    );
    // The GPU path runs it (tests/integration/gpu.rs compares it with the CPU path).
    if let Some(gpu) = super::common::gpu_context() {
        assert!(gpu.check_scenes(&[ok], 64).is_ok());
    }
}
