//! One run on the CPU: a scene becomes a chain, the chain is stepped, the events read every
//! step's state, and the run ends with a [`RunSummary`] and a [`Status`].

use crate::cpu::solve::Vec2;
use crate::cpu::step::{StepError, Stepper, node_mass};
use crate::events::liftoff::{LiftOffDetector, LiftOffRule};
use crate::events::series::{Recorded, SeriesRecorder};
use crate::events::snap::{SnapDetector, SnapEnd, SnapWatch};
use crate::exact::Exact;
use crate::geometry::{InitialChain, initial_chain};
use crate::scene::{CFL_STABLE_MAX, Scene, Stop};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Largest angle (radians) any segment may turn in one step. The CFL bound alone lets the
/// free tip, which turns fast near the snap, rotate too far per step (MODEL.md).
pub const MAX_ROTATION_PER_STEP: f64 = 0.05;
/// The step may grow by at most this factor from one step to the next.
pub const MAX_DT_GROWTH: f64 = 1.25;
/// The chain is `compressed` once its minimum tension is below `-COMPRESSION_RTOL * max T`.
/// The multipliers' round-off is about `eps * cond ~ 1e-16 * n^2`, far below this; a
/// chain that really goes slack reaches `O(1)` negative tensions within a few steps.
pub const COMPRESSION_RTOL: f64 = 1e-6;
/// The run is `unstable` once `E(t) - E(0) - W_in(t)` (energy gained beyond the work of the
/// pulled end) exceeds this fraction of `W_in`. Contact impacts only dissipate, so a
/// healthy run stays at or below zero up to the O(dt^2) error of the work integral.
pub const ENERGY_GAIN_RTOL: f64 = 0.02;
/// Steps between two energy checks (an energy is a pass over all nodes; a blow-up grows over
/// many steps).
pub const ENERGY_CHECK_INTERVAL: u64 = 8;
/// A Newton stall whose relative length residual is above this is a blow-up (`unstable`), not
/// the stall at a curvature peak, which stops short of round-off (measured 2.5e-10 at 800
/// per L; an unstable step at cfl 1 reached 4e96).
pub const STALL_BLOW_UP: f64 = 1e-3;
/// Measured envelope of the lift-off error against the segments across the pulley radius:
/// `|t_lo / t_lo_theory - 1| <= LIFT_OFF_ERROR_COEFF / (R / ds)`. In the resolution study of
/// the issue-2 note (pi2 = 0.02 and 0.05, pi3 = 0, R/ds = 4 to 32; the four scenes of issue 2
/// up to R/ds = 800) every run with `R/ds >= 8` lay inside it (at R/ds = 8: 7.0e-3 and
/// 6.2e-3 against 1e-2; at 32: 9.1e-4 and 6.2e-4 against 2.5e-3); R/ds = 4 did not (2.3e-2).
pub const LIFT_OFF_ERROR_COEFF: f64 = 0.08;
/// Below this many segments across the radius the envelope was not measured to hold: such a
/// run is `under_resolved` whatever accuracy is requested.
pub const MIN_SEGMENTS_PER_RADIUS: f64 = 8.0;

/// Fewest segments across the pulley radius for a requested lift-off accuracy: the larger of
/// [`MIN_SEGMENTS_PER_RADIUS`] and `LIFT_OFF_ERROR_COEFF / t_lo_rtol`.
pub fn min_segments_per_radius(t_lo_rtol: f64) -> f64 {
    MIN_SEGMENTS_PER_RADIUS.max(LIFT_OFF_ERROR_COEFF / t_lo_rtol)
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Reached `t_end`, or measured every event the scene asked for (`numerics.stop =
    /// "events"`, the default; a snap measured ends `snapped`).
    #[default]
    Completed,
    /// The curvature blow-up was seen and fitted (snapping diagnostics).
    Snapped,
    /// The constraint solve stopped converging while a curvature peak was forming after
    /// lift-off (largest turning angle at least a quarter of
    /// [`crate::events::snap::THETA_RESOLVED`]).
    SolverStalledAtPeak,
    /// The minimum tension went negative: the chain would go slack. Results after
    /// `status_time` are not valid.
    Compressed,
    /// Residual or energy blow-up at `status_time`.
    Unstable,
    /// Too few segments across the pulley radius for the requested lift-off accuracy
    /// (see [`min_segments_per_radius`]); the run was made, its numbers are not trusted.
    UnderResolved,
}

impl Status {
    /// The name used in JSON and summaries.
    pub fn as_str(&self) -> &'static str {
        match self {
            Status::Completed => "completed",
            Status::Snapped => "snapped",
            Status::SolverStalledAtPeak => "solver_stalled_at_peak",
            Status::Compressed => "compressed",
            Status::Unstable => "unstable",
            Status::UnderResolved => "under_resolved",
        }
    }
}

/// The measured results of one run. Times in units of `sqrt(L/a)`, lengths of `L`,
/// forces of `rho a L`. `None` (JSON `null`) where a value was not measured.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RunSummary {
    /// `R / L`.
    pub pi2: f64,
    /// `g / a`.
    pub pi3: f64,
    /// Pulled-side length at rest as discretised (units of `L`).
    pub pulled_length: f64,
    /// Segments per `L`.
    pub segments_per_length: u32,
    /// Segments of the whole chain.
    pub segments: usize,
    /// Segments across the pulley radius, `R / ds`.
    pub segments_per_radius: f64,
    /// How the run ended.
    pub status: Status,
    /// Why, in words.
    pub status_reason: String,
    /// Time of the event that set the status (`None` for `completed`).
    pub status_time: Option<f64>,
    /// Requested end time.
    pub t_end: f64,
    /// Time reached.
    pub t_final: f64,
    /// Time steps taken.
    pub steps: u64,
    /// Wall-clock time of the integration (s).
    pub wall_s: f64,
    /// Smallest and largest step.
    pub dt_min: f64,
    /// Largest step.
    pub dt_max: f64,
    /// Largest Newton iteration count of one step.
    pub newton_iters_max: usize,
    /// Mean Newton iterations (linear solves of the position stage) per step.
    pub newton_iters_mean: f64,
    /// Measured lift-off time.
    pub t_lo: Option<f64>,
    /// `sqrt(2 (1 + pi3) / (3 + pi3))`.
    pub t_lo_theory: f64,
    /// `t_lo / t_lo_theory - 1`.
    pub t_lo_rel_err: Option<f64>,
    /// Hanging length at lift-off.
    pub s_c_lo: Option<f64>,
    /// `2 / (3 + pi3)`.
    pub s_c_lo_theory: f64,
    /// `s_c_lo / s_c_lo_theory - 1`.
    pub s_c_lo_rel_err: Option<f64>,
    /// Time window of the `P_C(t)` fit that gave `t_lo`.
    pub t_lo_window: Option<[f64; 2]>,
    /// Largest relative segment-length residual `| |dx| - ds | / ds` over the run.
    pub max_length_residual: f64,
    /// Smallest tension over the valid part of the run.
    pub min_tension: f64,
    /// Largest tension over the valid part of the run.
    pub max_tension: f64,
    /// `(E(t) - E(0) - W_in(t)) / W_in(t)` at the end (negative: dissipated at contact).
    pub energy_balance: Option<f64>,
    /// Snapping time from the fit of `(d ln Kbar_6 / dt)^(-1)` ([`crate::events::snap`]).
    pub t_star: Option<f64>,
    /// Exponent of `Kbar_6 ~ (t* - t)^(-alpha)` from the same fit.
    pub alpha: Option<f64>,
    /// `[t_from, t_to]` of the fit window.
    pub alpha_window: Option<[f64; 2]>,
    /// `Kbar_6` at both ends of the fit window.
    pub alpha_window_kbar: Option<[f64; 2]>,
    /// `t_star` from `Kbar_8` (a check: must agree with `p = 6`).
    pub t_star_p8: Option<f64>,
    /// `alpha` from `Kbar_8`.
    pub alpha_p8: Option<f64>,
    /// Time of the first maximum of `Kbar_6` in the blow-up (fit-free).
    pub t_kpeak: Option<f64>,
    /// `Kbar_6` at that maximum.
    pub kbar_peak: Option<f64>,
    /// Time the curvature near the free end changed sign (the snap itself).
    pub t_reversal: Option<f64>,
    /// `[t* - t, -d ln Kbar_6 / d ln(t* - t)]` pairs on `t* - t = tau_0 2^-k`.
    pub alpha_local: Vec<[f64; 2]>,
    /// Exponent of `l ~ (t* - t)^beta` (length of the straight free-end part) over the window.
    pub beta: Option<f64>,
}

/// Chooses the next step from the current tension and rotation rate, or the scene's fixed
/// `dt`; the last step ends at `t_end`.
pub fn next_dt(st: &Stepper, scene: &Scene, tension_bound: f64, dt_prev: Option<f64>) -> f64 {
    let mut h = match scene.dt {
        Some(dt) => dt,
        None => {
            let t_max = st.tension_max_latest().unwrap_or(tension_bound).max(1e-300);
            let mut h = scene.cfl * st.ds / t_max.sqrt();
            let w = st.rotation_rate_max();
            if w > 0.0 {
                h = h.min(MAX_ROTATION_PER_STEP / w);
            }
            if let Some(p) = dt_prev {
                h = h.min(MAX_DT_GROWTH * p);
            }
            h
        }
    };
    let left = scene.t_end - st.t;
    // Avoid a sliver of a last step.
    if h >= left || left - h < 1e-3 * h {
        h = left;
    }
    h
}

/// Runs one scene on the CPU.
pub fn run_scene(scene: &Scene) -> RunSummary {
    run_scene_with(scene, LiftOffRule::default())
}

/// Runs one scene on the CPU with a non-default lift-off rule.
pub fn run_scene_with(scene: &Scene, rule: LiftOffRule) -> RunSummary {
    run_scene_observed(scene, rule, &mut |_| {})
}

/// Runs one scene on the CPU; `observer` reads the stepper after every step (its
/// observation fields hold the state and forces at `t_obs`).
pub fn run_scene_observed(
    scene: &Scene,
    rule: LiftOffRule,
    observer: &mut dyn FnMut(&Stepper),
) -> RunSummary {
    run_scene_full(scene, rule, observer).0
}

/// Runs one scene on the CPU, with the series its `[output]` asks for (`None` when it asks
/// for none).
pub fn run_scene_recorded(scene: &Scene) -> (RunSummary, Option<Recorded>) {
    run_scene_full(scene, LiftOffRule::default(), &mut |_| {})
}

/// [`run_scene_observed`] that also returns the recorded series.
pub fn run_scene_full(
    scene: &Scene,
    rule: LiftOffRule,
    observer: &mut dyn FnMut(&Stepper),
) -> (RunSummary, Option<Recorded>) {
    let start = Instant::now();
    let chain = initial_chain(scene.pi2, scene.pulled_length, scene.segments_per_length)
        .expect("Scene::validate keeps ds below the pulley diameter");
    let mut st = Stepper::new(chain.x.clone(), chain.ds, scene.pi2, scene.pi3);
    st.scheme = scene.scheme;
    let mut rec = RunRecord::new(scene, rule, &chain);
    let mut recorder = SeriesRecorder::new(scene.output);

    while st.t < scene.t_end {
        let h = next_dt(&st, scene, rec.tension_bound, rec.dt_prev);
        if scene.dt.is_some() {
            // A fixed step: how far past the CFL number the tension takes it.
            let t_max = st.tension_max_latest().unwrap_or(rec.tension_bound);
            rec.fixed_step_cfl(st.t, h * t_max.max(0.0).sqrt() / st.ds);
        }
        match st.step(h) {
            Ok(r) => rec.step_ok(h, r.newton_iters, r.length_residual),
            Err(e) => {
                rec.step_failed(st.t, e);
                break;
            }
        }
        // Events read the observation (the state at the start of the step).
        observer(&st);
        let t_obs = st.t_obs;
        rec.lo
            .observe(t_obs, &st.x_obs, &st.contact_obs, &st.force_obs);
        let lifted = rec.lifted();
        // The snap's history only where the scene asks for the snap.
        let watch_snap = lifted && scene.events.snap;
        let need_curvature = watch_snap || recorder.as_ref().is_some_and(|r| r.needs_curvature());
        let curv = need_curvature.then(|| rec.snap.measure(&st.x_obs));
        if let (true, Some(c)) = (watch_snap, curv) {
            rec.snap.record(t_obs, c);
        }
        if let Some(r) = recorder.as_mut() {
            r.observe(&st, curv.as_ref(), &rec.snap, lifted);
        }
        if rec.tension(t_obs, st.tension_range_obs) {
            break;
        }
        // A run that may end at its events has its energy checked there too.
        let candidate = rec.events_candidate(t_obs);
        let due = rec.energy_due(t_obs, power_of(&st));
        if (due || candidate) && rec.energy_check(t_obs, energy_of(&st)) {
            break;
        }
        if candidate && rec.events_over(t_obs) {
            break;
        }
    }
    // The last steps since the previous check are checked too.
    if rec.status == Status::Completed {
        rec.energy_check(st.t_obs, energy_of(&st));
    }
    let wall_s = start.elapsed().as_secs_f64();
    (
        rec.finish(st.t, wall_s),
        recorder.map(SeriesRecorder::finish),
    )
}

/// Kinetic plus gravitational energy of the dynamic nodes at the observation.
fn energy_of(st: &Stepper) -> f64 {
    let n = st.n_segments();
    let mut e = 0.0;
    for i in 0..n {
        e += node_energy(st.mass[i], st.v_obs[i], st.x_obs[i].y, st.gravity);
    }
    e
}

/// The energy of `chain` at rest under gravity `pi3`, as `energy_of` reads it from a stepper
/// at rest.
pub fn rest_energy(chain: &InitialChain, pi3: f64) -> f64 {
    (0..chain.x.len() - 1)
        .map(|i| node_energy(node_mass(i, chain.ds), Vec2::zeros(), chain.x[i].y, pi3))
        .fold(0.0, |e, x| e + x)
}

/// Kinetic plus gravitational energy of one node of mass `m`, velocity `v`, height `y`.
#[inline]
fn node_energy(m: f64, v: Vec2, y: f64, gravity: f64) -> f64 {
    m * (0.5 * v.norm_squared() + gravity * y)
}

/// Power of the pulled end at the observation: the last segment's tension times the end's
/// speed along it.
fn power_of(st: &Stepper) -> f64 {
    let n = st.n_segments();
    let e: Vec2 = (st.x_obs[n] - st.x_obs[n - 1]) / st.ds;
    st.force_obs[n - 1].y * e.dot(&st.v_end(st.t_obs))
}

/// The bookkeeping of one run that the CPU loop and the GPU host loop share: step statistics,
/// the lift-off and snapping detectors, the tension and energy checks, the status, and the
/// summary. Both feed it in the same order, once per step.
pub struct RunRecord {
    /// Lift-off detector.
    pub lo: LiftOffDetector,
    /// Snapping detector.
    pub snap: SnapDetector,
    /// Energy ledger.
    pub energy: EnergyLedger,
    /// Status so far.
    pub status: Status,
    status_reason: String,
    status_time: Option<f64>,
    /// Tension bound used before the first step (MODEL.md: at most about `(a + g) L_end`).
    pub tension_bound: f64,
    /// Last step, `None` before the first.
    pub dt_prev: Option<f64>,
    /// Steps taken.
    pub steps: u64,
    dt_min: f64,
    dt_max: f64,
    newton_iters_max: usize,
    newton_iters_total: u64,
    max_res: f64,
    t_min: f64,
    t_max: f64,
    scene: Scene,
    chain_ds: f64,
    n_seg: usize,
    pulled_length: f64,
    /// The run may not end at its events before this time (the fitted `t*`).
    events_not_before: f64,
    /// The run goes on to `t_end` (the snap was not fitted where the searches ended).
    events_declined: bool,
    /// With a fixed step: the largest `c dt / ds` and when it was reached.
    fixed_cfl_max: Option<(f64, f64)>,
    /// With a fixed step: when `c dt / ds` first passed [`CFL_STABLE_MAX`].
    fixed_cfl_over: Option<f64>,
}

impl RunRecord {
    /// A record for a run of `scene` on `chain`.
    pub fn new(scene: &Scene, rule: LiftOffRule, chain: &InitialChain) -> Self {
        let n_seg = chain.x.len() - 1;
        Self {
            lo: LiftOffDetector::with_rule(
                rule,
                scene.pi2,
                chain.ds,
                scene.pi3 > 0.0,
                chain.i_contact,
            ),
            snap: SnapDetector::new(chain.ds, scene.segments_per_length as usize),
            energy: EnergyLedger::new(rest_energy(chain, scene.pi3)),
            status: Status::Completed,
            status_reason: String::from("reached t_end"),
            status_time: None,
            tension_bound: (1.0 + scene.pi3) * n_seg as f64 * chain.ds,
            dt_prev: None,
            steps: 0,
            dt_min: f64::INFINITY,
            dt_max: 0.0,
            newton_iters_max: 0,
            newton_iters_total: 0,
            max_res: 0.0,
            t_min: f64::INFINITY,
            t_max: f64::NEG_INFINITY,
            scene: *scene,
            chain_ds: chain.ds,
            n_seg,
            pulled_length: chain.pulled_length,
            events_not_before: f64::NEG_INFINITY,
            events_declined: false,
            fixed_cfl_max: None,
            fixed_cfl_over: None,
        }
    }

    /// Books the CFL number `c dt / ds` of a fixed step taken at `t` (the CPU path only: the
    /// GPU path refuses a fixed step).
    pub fn fixed_step_cfl(&mut self, t: f64, cfl: f64) {
        if self.fixed_cfl_max.is_none_or(|(c, _)| cfl > c) {
            self.fixed_cfl_max = Some((cfl, t));
        }
        if cfl > CFL_STABLE_MAX && self.fixed_cfl_over.is_none() {
            self.fixed_cfl_over = Some(t);
        }
    }

    /// Whether the run may end at its events at the observation `t_obs`: it stops at its
    /// events (`numerics.stop`), and the lift-off watch is over or, where the snap is asked
    /// for, the snap's searches are ([`SnapWatch::searches_over`]). The GPU kernel's twin is
    /// in `book_step`.
    pub fn events_candidate(&self, t_obs: f64) -> bool {
        let scene = &self.scene;
        if scene.stop != Stop::Events || self.events_declined {
            return false;
        }
        if scene.events.snap {
            t_obs >= self.events_not_before && self.snap.watch().searches_over(t_obs)
        } else {
            scene.events.lift_off && self.lo.is_done()
        }
    }

    /// At a candidate ([`RunRecord::events_candidate`]): whether the run ends here, with its
    /// status reason set. Where the snap is asked for, its fit on the history so far decides
    /// ([`SnapWatch::judge`]): the run goes on to the fitted `t*`, or to `t_end` without a fit.
    pub fn events_over(&mut self, t_obs: f64) -> bool {
        if self.scene.events.snap {
            match SnapWatch::judge(t_obs, &self.snap.finish()) {
                SnapEnd::Over => {}
                SnapEnd::NotBefore(t) => {
                    self.events_not_before = t;
                    return false;
                }
                SnapEnd::Never => {
                    self.events_declined = true;
                    return false;
                }
            }
        }
        self.status_reason = if self.scene.events.lift_off && self.lo.result().is_none() {
            "the lift-off watch ended without a lift-off (no contact arc left to fit)".to_string()
        } else {
            format!(
                "measured every requested event ({})",
                self.scene.events.names().join(", ")
            )
        };
        true
    }

    /// Where the run may next end at its events: `(not before, declined)` (the GPU path
    /// writes them to the device when a run goes on).
    pub fn events_gate(&self) -> (f64, bool) {
        (self.events_not_before, self.events_declined)
    }

    /// Books a successful step of size `h`.
    pub fn step_ok(&mut self, h: f64, newton_iters: usize, length_residual: f64) {
        self.newton_iters_max = self.newton_iters_max.max(newton_iters);
        self.newton_iters_total += newton_iters as u64;
        self.max_res = self.max_res.max(length_residual);
        self.steps += 1;
        self.dt_prev = Some(h);
        self.dt_min = self.dt_min.min(h);
        self.dt_max = self.dt_max.max(h);
    }

    /// Books a failed step started at `t`.
    pub fn step_failed(&mut self, t: f64, e: StepError) {
        let lifted = self.lifted();
        self.status_time = Some(t);
        (self.status, self.status_reason) = match e {
            StepError::NewtonStalled { residual }
                if lifted && self.snap.peak_forming() && residual < STALL_BLOW_UP =>
            {
                (
                    Status::SolverStalledAtPeak,
                    format!(
                        "constraint solve stalled at the curvature peak (residual {residual:.1e})"
                    ),
                )
            }
            StepError::NewtonStalled { residual } => (
                Status::Unstable,
                format!("constraint solve stalled (residual {residual:.1e})"),
            ),
            StepError::Singular(s) => (
                Status::Unstable,
                format!("singular constraint system at block row {}", s.row),
            ),
            StepError::NonFinite => (Status::Unstable, "non-finite state".to_string()),
            StepError::DeviceLimit => (
                Status::Unstable,
                "the software adapter's loop limit (65535 trips per dispatch) was reached inside one step: the mesh is too large for it".to_string(),
            ),
        };
    }

    /// Whether the pressure at C has gone negative.
    pub fn lifted(&self) -> bool {
        self.lo.first_negative().is_some()
    }

    /// Books the tension range at `t_obs`; true when the chain is compressed (stop).
    pub fn tension(&mut self, t_obs: f64, (tmin, tmax): (f64, f64)) -> bool {
        self.t_min = self.t_min.min(tmin);
        if tmin < -COMPRESSION_RTOL * tmax.abs() {
            self.compressed(t_obs, tmin);
            return true;
        }
        self.t_max = self.t_max.max(tmax);
        false
    }

    /// Ends the run `compressed` at `t_obs`, the minimum tension being `tmin`.
    pub fn compressed(&mut self, t_obs: f64, tmin: f64) {
        self.status = Status::Compressed;
        self.status_reason = format!("minimum tension {tmin:.3e} < 0: the chain would go slack");
        self.status_time = Some(t_obs);
    }

    /// Ends the run `unstable` at `t_obs` for an energy gain of `gain` (relative to the work).
    pub fn energy_gained(&mut self, t_obs: f64, gain: f64) {
        self.status = Status::Unstable;
        self.status_reason = format!("energy grew by {gain:.2e} of the work done on the chain");
        self.status_time = Some(t_obs);
    }

    /// Takes the step statistics, the tension range and the energy balance that the device
    /// booked (the GPU path's twin of the calls to [`RunRecord::step_ok`],
    /// [`RunRecord::tension`] and [`RunRecord::energy_check`]).
    pub fn set_totals(&mut self, t: &Totals) {
        self.steps = t.steps;
        self.dt_min = t.dt_min;
        self.dt_max = t.dt_max;
        self.newton_iters_max = t.newton_iters_max;
        self.newton_iters_total = t.newton_iters_total;
        self.max_res = t.max_length_residual;
        self.t_min = t.min_tension;
        self.t_max = t.max_tension;
        self.energy.balance = t.energy_balance;
    }

    /// Books the pull's power at `t_obs`; true when the energy is due for a check.
    pub fn energy_due(&mut self, t_obs: f64, power: f64) -> bool {
        self.energy.book_power(t_obs, power);
        self.energy.work_in > 0.0 && self.steps.is_multiple_of(ENERGY_CHECK_INTERVAL)
    }

    /// Checks the energy `energy` at `t_obs`; true when it grew too much (`unstable`, stop).
    pub fn energy_check(&mut self, t_obs: f64, energy: f64) -> bool {
        if let Some(gain) = self.energy.check(energy) {
            self.energy_gained(t_obs, gain);
            return true;
        }
        false
    }

    /// The summary of the run, ended at `t_final` after `wall_s` seconds.
    pub fn finish(mut self, t_final: f64, wall_s: f64) -> RunSummary {
        let scene = &self.scene;
        let exact = Exact {
            pi2: scene.pi2,
            pi3: scene.pi3,
        };
        self.lo.finish();
        let snap = self.snap.finish();
        let (mut status, mut status_reason) = (self.status, self.status_reason);
        let status_time = self.status_time;
        if let (Some(fit), Some(window)) = (snap.fit_p6, snap.window) {
            // The blow-up was seen and fitted. A run that failed afterwards (the whip after the
            // snap compresses the chain, or the solve stalls at the peak) keeps that time.
            let after = status_time.is_none_or(|t| t > window[1]);
            if after && status != Status::UnderResolved {
                status_reason = match status {
                    Status::Completed => format!("blow-up fitted, t* = {:.6}", fit.t_star),
                    _ => format!(
                        "blow-up fitted, t* = {:.6}; then {} ({status_reason})",
                        fit.t_star,
                        status.as_str()
                    ),
                };
                status = Status::Snapped;
            }
        }
        // A fixed step that the tension took past the stability limit: said, not hidden, with
        // where that lies against the fit window (values fitted before it are not affected).
        if let (Some(t_over), Some((c, t))) = (self.fixed_cfl_over, self.fixed_cfl_max) {
            let against = match snap.window {
                Some([_, w1]) if t_over > w1 => format!(" (after the fit window's end {w1:.4})"),
                Some([_, w1]) => format!(" (before the fit window's end {w1:.4})"),
                None => String::new(),
            };
            status_reason = format!(
                "{status_reason}; fixed dt: c dt/ds passed {CFL_STABLE_MAX} (the stability limit measured for scheme \"shake\") at t = {t_over:.4}{against} and reached {c:.3} at t = {t:.4}"
            );
        }
        let segments_per_radius = scene.pi2 / self.chain_ds;
        let min_spr = min_segments_per_radius(scene.t_lo_rtol);
        // Also a snap: its numbers are not trusted on an unresolved pulley either.
        if matches!(status, Status::Completed | Status::Snapped) && segments_per_radius < min_spr {
            let then = if status == Status::Snapped {
                format!(" ({status_reason})")
            } else {
                String::new()
            };
            status = Status::UnderResolved;
            status_reason = format!(
                "R/ds = {segments_per_radius:.2} < {min_spr:.1}: contact arc under-resolved for t_lo_rtol = {:e}{then}",
                scene.t_lo_rtol
            );
        }
        // A lift-off after the chain went slack is not valid.
        let valid_until = match status {
            Status::Compressed | Status::Unstable => status_time.unwrap_or(f64::INFINITY),
            _ => f64::INFINITY,
        };
        let liftoff = self.lo.result().filter(|l| l.t_lo <= valid_until);
        let t_lo_theory = exact.t_lo();
        let s_c_lo_theory = exact.s_c_lo();
        let steps = self.steps;
        RunSummary {
            pi2: scene.pi2,
            pi3: scene.pi3,
            pulled_length: self.pulled_length,
            segments_per_length: scene.segments_per_length,
            segments: self.n_seg,
            segments_per_radius,
            status,
            status_reason,
            status_time,
            t_end: scene.t_end,
            t_final,
            steps,
            wall_s,
            dt_min: if steps > 0 { self.dt_min } else { 0.0 },
            dt_max: self.dt_max,
            newton_iters_max: self.newton_iters_max,
            newton_iters_mean: self.newton_iters_total as f64 / steps.max(1) as f64,
            t_lo: liftoff.map(|l| l.t_lo),
            t_lo_theory,
            t_lo_rel_err: liftoff.map(|l| l.t_lo / t_lo_theory - 1.0),
            s_c_lo: liftoff.map(|l| l.s_c_lo),
            s_c_lo_theory,
            s_c_lo_rel_err: liftoff.map(|l| l.s_c_lo / s_c_lo_theory - 1.0),
            t_lo_window: liftoff.map(|l| [l.window.0, l.window.1]),
            max_length_residual: self.max_res,
            min_tension: if self.t_min.is_finite() {
                self.t_min
            } else {
                0.0
            },
            max_tension: if self.t_max.is_finite() {
                self.t_max
            } else {
                0.0
            },
            energy_balance: self.energy.balance,
            t_star: snap.fit_p6.map(|f| f.t_star),
            alpha: snap.fit_p6.map(|f| f.alpha),
            alpha_window: snap.window,
            alpha_window_kbar: snap.window_kbar,
            t_star_p8: snap.fit_p8.map(|f| f.t_star),
            alpha_p8: snap.fit_p8.map(|f| f.alpha),
            t_kpeak: snap.t_kpeak,
            kbar_peak: snap.kbar_peak,
            t_reversal: snap.t_reversal,
            alpha_local: snap.alpha_local,
            beta: snap.beta,
        }
    }
}

/// The step statistics, tension range and energy balance of a run, as the GPU path's device
/// books them ([`RunRecord::set_totals`]). Infinite extremes where nothing was booked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Totals {
    /// Steps taken.
    pub steps: u64,
    /// Smallest step.
    pub dt_min: f64,
    /// Largest step.
    pub dt_max: f64,
    /// Largest Newton iteration count of one step.
    pub newton_iters_max: usize,
    /// Newton iterations of all steps.
    pub newton_iters_total: u64,
    /// Largest relative segment-length residual.
    pub max_length_residual: f64,
    /// Smallest tension.
    pub min_tension: f64,
    /// Largest tension (up to a compression).
    pub max_tension: f64,
    /// Last energy balance checked.
    pub energy_balance: Option<f64>,
}

/// Energy of the dynamic nodes against the work done by the pulled end.
#[derive(Debug, Clone, Default)]
pub struct EnergyLedger {
    e0: f64,
    work_in: f64,
    last: Option<(f64, f64)>,
    balance: Option<f64>,
}

impl EnergyLedger {
    /// A ledger for a chain whose energy at rest is `e0`.
    pub fn new(e0: f64) -> Self {
        Self {
            e0,
            ..Self::default()
        }
    }

    /// Work done by the pull so far.
    pub fn work_in(&self) -> f64 {
        self.work_in
    }

    /// The last balance checked.
    pub fn balance(&self) -> Option<f64> {
        self.balance
    }

    /// Books the pull's power at `t` (trapezoidal work integral).
    pub fn book_power(&mut self, t: f64, power: f64) {
        if let Some((t_prev, p_prev)) = self.last {
            self.work_in += 0.5 * (power + p_prev) * (t - t_prev);
        }
        self.last = Some((t, power));
    }

    /// The relative energy gain for the energy `e` now, if it is too large.
    pub fn check(&mut self, e: f64) -> Option<f64> {
        if self.work_in <= 0.0 {
            return None;
        }
        let gain = (e - self.e0 - self.work_in) / self.work_in;
        self.balance = Some(gain);
        (gain > ENERGY_GAIN_RTOL).then_some(gain)
    }
}
