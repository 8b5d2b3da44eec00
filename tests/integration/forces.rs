//! Forces that do not degrade as the step shrinks: a ladder of CFL numbers down to 0.002, and of
//! fixed steps down to 1e-6, gives the same status, the same largest tension (to 5e-3 relative)
//! and, into the snap, the same `t_kpeak` to within the mesh's error; on the CPU path for both
//! schemes (`t_kpeak` for SHAKE: see `KPEAK_SCHEMES`), and on the GPU path for SHAKE (the only
//! scheme it runs) on a shorter ladder.
//!
//! The largest tension before lift-off exceeds the exact maximum (2.5, at rest) where nodes
//! leave the disk and the discrete chain turns a corner: by 0.22, 0.11, 0.051, 0.027 at 50, 100,
//! 200, 400 per L (cfl 0.02, to t = 0.7), first order in the mesh. A step of cfl 0.5 samples
//! those events coarsely (2.548 where 0.1 to 0.002 give 2.609 at 100 per L); from cfl 0.1 down
//! the value holds to 2.2e-3. Over a short run before the first such event every rung, cfl 0.5
//! included, holds to 1e-6 (the fixed-step ladder).

use crate::common;
use atwood::cpu::run::run_scene;
use atwood::engine::{Backend, Engine};
use atwood::scene::{Scene, Scheme, Stop, tension_max_before_lift_off};
use atwood::summary::{RunSummary, Status};
use std::f64::consts::PI;
use std::sync::Arc;

/// The largest tension of every rung agrees with the reference rung's to this (relative). The
/// tension is the mean over a window of `TENSION_WINDOW ds` of the forces the steps applied
/// (docs/model.md, "Tension and compression"): its largest value samples the corners the
/// chain turns as nodes leave the disk at the window's phase, not at the step's. Measured at
/// 100 per L to t = 0.7: 2.5826, 2.5861, 2.5824, 2.5881 at cfl 0.1, 0.02, 0.005, 0.002
/// (spread 2.2e-3, no trend with the step); on a fixed-step ladder to 1e-6 at 50 per L, 6e-7.
/// Before the window, per-step forces gave 111 at a fixed step of 1e-6 where 2.49 was right.
const TENSION_LADDER_RTOL: f64 = 5e-3;

/// The schemes whose `t_kpeak` the ladder checks. The fast projection's `t_kpeak` moves with the
/// step by more than the mesh's error (measured at 100 per L: 1.4166 at cfl 0.5, 1.4135 at
/// 0.05, 1.4209 at 0.005 against SHAKE's 1.4209): its first-order, dissipative step takes the
/// first maximum of `Kbar` elsewhere, which is the scheme, not the forces; its status and
/// tension are checked.
const KPEAK_SCHEMES: [Scheme; 1] = [Scheme::Shake];

fn reference(n: u32, t_end: f64, scheme: Scheme, step: (Option<f64>, f64)) -> Scene {
    Scene {
        t_end,
        scheme,
        dt: step.0,
        cfl: step.1,
        stop: Stop::Events,
        ..Scene::with_defaults(0.5 / PI, 0.0, n)
    }
}

fn cfl(c: f64) -> (Option<f64>, f64) {
    (None, c)
}

/// The rungs' status and largest tension agree with the `like`th's.
fn same_tension(what: &str, runs: &[RunSummary], like: usize) {
    let first = &runs[like];
    for s in runs {
        eprintln!(
            "{what}: dt {:.1e}..{:.1e}: {} max T {:.6} min T {:.3e}",
            s.dt_min,
            s.dt_max,
            s.status.as_str(),
            s.max_tension,
            s.min_tension
        );
        assert_eq!(s.status, first.status, "{what}: {}", s.status_reason);
        let d = (s.max_tension - first.max_tension).abs() / first.max_tension;
        assert!(
            d <= TENSION_LADDER_RTOL,
            "{what}: max T {} vs {}",
            s.max_tension,
            first.max_tension
        );
        assert!(s.min_tension >= 0.0, "{what}: min T {}", s.min_tension);
    }
}

#[test]
fn the_tension_does_not_degrade_as_the_step_shrinks_before_lift_off() {
    let exact = tension_max_before_lift_off(0.5 / PI, 0.0, 1.0);
    let ladder = |scheme| -> Vec<RunSummary> {
        [0.1, 0.02, 0.005, 0.002, 0.5]
            .into_iter()
            .map(|c| run_scene(&reference(100, 0.7, scheme, cfl(c))))
            .collect()
    };
    let shake = ladder(Scheme::Shake);
    for scheme in Scheme::ALL {
        // CFL numbers to 0.002 at 100 per L, to t = 0.7 (before lift-off at 0.816): the same
        // status throughout; SHAKE's largest tension the same from cfl 0.1 down (module docs).
        let runs = if scheme == Scheme::Shake {
            shake.clone()
        } else {
            ladder(scheme)
        };
        for s in &runs {
            assert_eq!(s.status, runs[0].status, "{}", s.status_reason);
        }
        if scheme == Scheme::Shake {
            same_tension(scheme.name(), &runs[..4], 3);
        } else {
            // The fast projection is first order in the step: its state, and so its tension,
            // moves with the step (2.645, 2.624, 2.586, 2.591 at cfl 0.1 to 0.002) towards
            // SHAKE's: its finest rungs lie within the ladder's tolerance of SHAKE's finest,
            // nearer than its coarsest.
            let off: Vec<f64> = runs[..4]
                .iter()
                .map(|s| (s.max_tension - shake[3].max_tension).abs())
                .collect();
            let tol = TENSION_LADDER_RTOL * shake[3].max_tension;
            assert!(off[2] <= tol && off[3] <= tol && off[3] < off[0], "{off:?}");
        }
        // SHAKE's excess over the exact maximum is the mesh's error: it halves with the mesh
        // (the fast projection's step error, above, is larger than that at cfl 0.02).
        if scheme == Scheme::Shake {
            let fine = run_scene(&reference(200, 0.7, scheme, cfl(0.02)));
            let ratio = (runs[1].max_tension - exact) / (fine.max_tension - exact);
            assert!(ratio >= 1.6, "excess ratio {ratio}");
        }
        // Fixed steps to 1e-6 on a coarse mesh, to t = 0.05, against cfl 0.5.
        let mut runs = vec![run_scene(&reference(50, 0.05, scheme, cfl(0.5)))];
        for dt in [1e-4, 1e-5, 1e-6] {
            runs.push(run_scene(&reference(50, 0.05, scheme, (Some(dt), 0.5))));
        }
        // The fast projection's cfl-0.5 rung starts with a transient of its first-order step
        // (2.538 against 2.490: its first window holds one or two steps' impulses); the fixed
        // rungs are compared with each other. SHAKE's every rung agrees (to 1e-6 measured).
        let from = if scheme == Scheme::Shake { 0 } else { 1 };
        same_tension(&format!("{} fixed dt", scheme.name()), &runs[from..], 0);
        assert!(
            (runs[from].max_tension - exact).abs() <= 1.0 / 50.0,
            "{} vs exact {exact}: the chain at 50 per L is shorter by ds / 2",
            runs[from].max_tension
        );
    }
}

#[test]
fn the_snap_keeps_its_status_and_t_kpeak_as_the_step_shrinks() {
    // The mesh's error of t_kpeak: this mesh against twice it, at cfl 0.5 (SHAKE).
    let kpeak = |s: &RunSummary| s.t_kpeak.expect("a curvature peak");
    let coarse = run_scene(&reference(100, 1.6, Scheme::Shake, cfl(0.5)));
    let fine = run_scene(&reference(200, 1.6, Scheme::Shake, cfl(0.5)));
    let mesh_error = (kpeak(&coarse) - kpeak(&fine)).abs();
    for scheme in Scheme::ALL {
        let runs: Vec<RunSummary> = [0.5, 0.05, 0.01]
            .into_iter()
            .map(|c| run_scene(&reference(100, 1.6, scheme, cfl(c))))
            .collect();
        for s in &runs {
            eprintln!(
                "{}: dt {:.1e}: {} t_kpeak {:?} (mesh error {mesh_error:.1e})",
                scheme.name(),
                s.dt_max,
                s.status.as_str(),
                s.t_kpeak
            );
            assert_eq!(s.status, Status::Snapped, "{}", s.status_reason);
            if KPEAK_SCHEMES.contains(&scheme) {
                assert!(
                    (kpeak(s) - kpeak(&runs[0])).abs() <= mesh_error,
                    "t_kpeak {} vs {}",
                    kpeak(s),
                    kpeak(&runs[0])
                );
            }
        }
    }
}

#[test]
fn the_gpu_path_keeps_its_forces_as_the_step_shrinks() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let engine = Engine::on(Backend::Gpu(Arc::new(ctx)), Some(1)).unwrap();
    // Before lift-off: cfl 0.05 to 0.002 at 40 per L on a large pulley, to t = 0.3.
    let scenes: Vec<Scene> = [0.05, 0.02, 0.005, 0.002]
        .into_iter()
        .map(|c| Scene {
            t_end: 0.3,
            cfl: c,
            ..Scene::with_defaults(0.5, 0.0, 40)
        })
        .collect();
    let runs: Vec<RunSummary> = engine
        .run_all(&scenes)
        .unwrap()
        .into_iter()
        .map(|r| r.0)
        .collect();
    same_tension("gpu", &runs, 3);
    for (s, sc) in runs.iter().zip(&scenes) {
        let cpu = run_scene(sc);
        // The GPU-vs-CPU tolerance of the forces (tests/integration/gpu.rs).
        let d = (s.max_tension - cpu.max_tension).abs() / cpu.max_tension;
        assert!(
            d <= crate::gpu::NODE_FORCE_RTOL,
            "gpu {} vs cpu {}",
            s.max_tension,
            cpu.max_tension
        );
    }
}
