//! Verification against the exact pre-lift-off solution (docs/model.md): at chosen times the
//! simulated tension profile, contact pressure on the arc, contact point `s_C(t)` and speed
//! are compared with [`crate::exact::Exact`] (with a falling mass, with
//! [`crate::exact::FallingMass`]).
//!
//! Tension and pressure are compared two ways. A *snapshot* takes the first observation at
//! or after the requested time. Its error is dominated by the step-scale noise of the nodes
//! arriving on the disk (each one a small inelastic impact, docs/model.md), whose phase differs
//! from mesh to mesh. A *window mean* averages the signed difference, node by node, over the
//! observations within [`AVERAGING_HALF_WIDTH`] of the requested time, so that noise cancels
//! and the systematic discretisation error shows its order.

use crate::cpu::run::run_scene_observed;
use crate::cpu::step::Stepper;
use crate::events::liftoff::{ARC_END_SKIP, LiftOffRule, main_arc_interior};
use crate::exact::{Exact, Friction, PreLiftOff};
use crate::scene::Scene;
use crate::scene::chain::initial_chain;
use crate::summary::record::falling_mass;
use serde::Serialize;

/// Half-width of the averaging window (units of `sqrt(L/a)`). It must hold several arrival
/// periods `ds / v` at the coarsest mesh compared (100 per L at `t >= 0.2`: 0.05 or less).
pub const AVERAGING_HALF_WIDTH: f64 = 0.1;

/// Errors at one time against the exact solution. Relative errors are discrete L2 norms of
/// the difference over the L2 norm of the exact profile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SnapshotErrors {
    /// Requested time.
    pub t_requested: f64,
    /// Time of the snapshot (the first observation at or after the request).
    pub t: f64,
    /// Snapshot: relative L2 error of the tension over all segments (segment midpoints).
    pub tension_rel_l2: f64,
    /// Snapshot: relative L2 error of the contact pressure over the main arc's interior
    /// (the nodes the lift-off rule uses: [`ARC_END_SKIP`] left out at each end).
    pub pressure_rel_l2: f64,
    /// Window mean: relative L2 norm of the mean tension difference.
    pub tension_mean_rel_l2: f64,
    /// Window mean: relative L2 norm of the mean pressure difference, over the nodes inside
    /// the arc's interior for the whole window.
    pub pressure_mean_rel_l2: f64,
    /// Snapshot: `|s_C / s_C_exact - 1|`, `s_C` where the free side crosses `y = 0`.
    pub s_c_rel_err: f64,
    /// Snapshot: `| |v_free_end| / v - 1 |`, `v` the exact speed (`a t` for the prescribed
    /// drive).
    pub speed_rel_err: f64,
    /// Window mean of `|v_free_end| / v - 1`, in absolute value.
    pub speed_mean_rel_err: f64,
}

/// Accumulates the signed differences of one window.
struct Window {
    t: f64,
    samples: u32,
    d_speed: f64,
    d_tension: Vec<f64>,
    d_pressure: Vec<f64>,
    n_pressure: Vec<u32>,
    snapshot: Option<SnapshotErrors>,
}

/// Runs `scene` (its `t_end` is cut to just past the last window) and compares with the
/// exact solution at `times`, which must lie before lift-off.
pub fn pre_liftoff_errors(scene: &Scene, times: &[f64]) -> Vec<SnapshotErrors> {
    let chain = initial_chain(scene.pi2, scene.pulled_length, scene.segments_per_length)
        .expect("a valid scene has a chain");
    let exact: Box<dyn PreLiftOff> = match falling_mass(scene, chain.pulled_length) {
        _ if scene.friction > 0.0 => Box::new(Friction::of(scene, chain.pulled_length)),
        Some(f) => Box::new(f),
        None => Box::new(Exact {
            pi2: scene.pi2,
            pi3: scene.pi3,
        }),
    };
    let exact = exact.as_ref();
    let mut s = *scene;
    s.t_end = times.iter().cloned().fold(0.0, f64::max) + 1.01 * AVERAGING_HALF_WIDTH;
    let mut windows: Vec<Window> = times
        .iter()
        .map(|&t| Window {
            t,
            samples: 0,
            d_speed: 0.0,
            d_tension: Vec::new(),
            d_pressure: Vec::new(),
            n_pressure: Vec::new(),
            snapshot: None,
        })
        .collect();
    run_scene_observed(&s, LiftOffRule::default(), &mut |st: &Stepper| {
        for w in windows.iter_mut() {
            if (st.t_obs - w.t).abs() <= AVERAGING_HALF_WIDTH {
                accumulate(w, st, exact);
            }
            if w.snapshot.is_none() && st.t_obs >= w.t {
                w.snapshot = Some(snapshot(st, exact, w.t));
            }
        }
    });
    windows
        .iter()
        .filter_map(|w| {
            let mut e = w.snapshot?;
            let ds = scene_ds(scene);
            let k = w.samples as f64;
            e.tension_mean_rel_l2 = rel_l2(
                w.d_tension
                    .iter()
                    .enumerate()
                    .map(|(i, d)| (d / k, exact.tension((i as f64 + 0.5) * ds, w.t))),
            );
            e.pressure_mean_rel_l2 = rel_l2(
                (0..w.d_pressure.len())
                    .filter(|&i| w.n_pressure[i] == w.samples)
                    .map(|i| (w.d_pressure[i] / k, exact.pressure(i as f64 * ds, w.t))),
            );
            e.speed_mean_rel_err = (w.d_speed / k).abs();
            Some(e)
        })
        .collect()
}

fn scene_ds(scene: &Scene) -> f64 {
    1.0 / scene.segments_per_length as f64
}

fn accumulate(w: &mut Window, st: &Stepper, exact: &dyn PreLiftOff) {
    let (t, ds, n) = (st.t_obs, st.ds, st.n_segments());
    if w.d_tension.is_empty() {
        w.d_tension = vec![0.0; n];
        w.d_pressure = vec![0.0; n];
        w.n_pressure = vec![0; n];
    }
    w.samples += 1;
    w.d_speed += st.v_obs[0].norm() / exact.speed(t) - 1.0;
    for i in 0..n {
        w.d_tension[i] += st.force_work[i].y - exact.tension((i as f64 + 0.5) * ds, t);
    }
    let (lo, hi) = main_arc_interior(&st.contact_obs, ARC_END_SKIP);
    for i in lo..hi.max(lo) {
        w.d_pressure[i] += st.force_work[i].x / ds - exact.pressure(i as f64 * ds, t);
        w.n_pressure[i] += 1;
    }
}

/// Relative L2 norm of `(difference, exact)` pairs.
fn rel_l2(pairs: impl Iterator<Item = (f64, f64)>) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for (d, ex) in pairs {
        num += d * d;
        den += ex * ex;
    }
    (num / den).sqrt()
}

fn snapshot(st: &Stepper, exact: &dyn PreLiftOff, t_requested: f64) -> SnapshotErrors {
    let t = st.t_obs;
    let ds = st.ds;
    let n = st.n_segments();
    let tension_rel_l2 = rel_l2((0..n).map(|i| {
        let ex = exact.tension((i as f64 + 0.5) * ds, t);
        (st.force_work[i].y - ex, ex)
    }));
    let (lo, hi) = main_arc_interior(&st.contact_obs, ARC_END_SKIP);
    let pressure_rel_l2 = rel_l2((lo..hi.max(lo)).map(|i| {
        let ex = exact.pressure(i as f64 * ds, t);
        (st.force_work[i].x / ds - ex, ex)
    }));
    let j = (0..n).find(|&j| st.x_obs[j + 1].y >= 0.0).unwrap_or(0);
    let (ya, yb) = (st.x_obs[j].y, st.x_obs[j + 1].y);
    let s_c = (j as f64 + (-ya / (yb - ya))) * ds;
    SnapshotErrors {
        t_requested,
        t,
        tension_rel_l2,
        pressure_rel_l2,
        tension_mean_rel_l2: f64::NAN,
        pressure_mean_rel_l2: f64::NAN,
        s_c_rel_err: (s_c / exact.s_c(t) - 1.0).abs(),
        speed_rel_err: (st.v_obs[0].norm() / exact.speed(t) - 1.0).abs(),
        speed_mean_rel_err: f64::NAN,
    }
}
