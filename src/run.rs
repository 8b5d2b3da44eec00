//! One run on the CPU: a scene becomes a chain, the chain is stepped, the events read every
//! step's state, and the run ends with a [`RunSummary`] and a [`Status`].

use crate::cpu::solve::Vec2;
use crate::cpu::step::{StepError, Stepper};
use crate::events::liftoff::{LiftOffDetector, LiftOffRule};
use crate::events::series::{Recorded, SeriesRecorder};
use crate::events::snap::SnapDetector;
use crate::exact::Exact;
use crate::geometry::initial_chain;
use crate::scene::Scene;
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
    /// Reached `t_end`.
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

/// Chooses the next step from the current tension and rotation rate.
fn next_dt(st: &Stepper, scene: &Scene, tension_bound: f64, dt_prev: Option<f64>) -> f64 {
    let t_max = st.tension_max_latest().unwrap_or(tension_bound).max(1e-300);
    let mut h = scene.cfl * st.ds / t_max.sqrt();
    let w = st.rotation_rate_max();
    if w > 0.0 {
        h = h.min(MAX_ROTATION_PER_STEP / w);
    }
    if let Some(p) = dt_prev {
        h = h.min(MAX_DT_GROWTH * p);
    }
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
    let exact = Exact {
        pi2: scene.pi2,
        pi3: scene.pi3,
    };
    let chain = initial_chain(scene.pi2, scene.pulled_length, scene.segments_per_length)
        .expect("Scene::validate keeps ds below the pulley diameter");
    let n_seg = chain.x.len() - 1;
    let l_end = n_seg as f64 * chain.ds;
    let mut st = Stepper::new(chain.x.clone(), chain.ds, scene.pi2, scene.pi3);
    let mut lo =
        LiftOffDetector::with_rule(rule, scene.pi2, chain.ds, scene.pi3 > 0.0, chain.i_contact);
    // MODEL.md: tension at most about (a + g) L_end; used before the first step only.
    let tension_bound = (1.0 + scene.pi3) * l_end;

    let mut status = Status::Completed;
    let mut status_reason = String::from("reached t_end");
    let mut status_time = None;
    let (mut steps, mut dt_prev) = (0u64, None::<f64>);
    let (mut dt_min, mut dt_max) = (f64::INFINITY, 0.0f64);
    let (mut newton_iters_max, mut max_res) = (0usize, 0.0f64);
    let mut newton_iters_total = 0u64;
    let (mut t_min, mut t_max) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut energy = EnergyLedger::new(&st);
    let mut snap = SnapDetector::new(chain.ds, scene.segments_per_length as usize);
    let mut recorder = SeriesRecorder::new(scene.output);

    while st.t < scene.t_end {
        let h = next_dt(&st, scene, tension_bound, dt_prev);
        match st.step(h) {
            Ok(r) => {
                newton_iters_max = newton_iters_max.max(r.newton_iters);
                newton_iters_total += r.newton_iters as u64;
                max_res = max_res.max(r.length_residual);
            }
            Err(e) => {
                let lifted = lo.first_negative().is_some();
                status_time = Some(st.t);
                (status, status_reason) = match e {
                    StepError::NewtonStalled { residual }
                        if lifted && snap.peak_forming() && residual < STALL_BLOW_UP =>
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
                };
                break;
            }
        }
        steps += 1;
        dt_prev = Some(h);
        dt_min = dt_min.min(h);
        dt_max = dt_max.max(h);

        // Events read the observation (the state at the start of the step).
        observer(&st);
        let t_obs = st.t_obs;
        lo.observe(t_obs, &st.x_obs, &st.contact_obs, &st.force_obs);
        let lifted = lo.first_negative().is_some();
        let need_curvature = lifted || recorder.as_ref().is_some_and(|r| r.needs_curvature());
        let curv = need_curvature.then(|| snap.measure(&st.x_obs));
        if let (true, Some(c)) = (lifted, curv) {
            snap.record(t_obs, c);
        }
        if let Some(r) = recorder.as_mut() {
            r.observe(&st, curv.as_ref(), &snap, lifted);
        }
        let (tmin, tmax) = st.tension_range_obs;
        if tmin < -COMPRESSION_RTOL * tmax.abs() {
            status = Status::Compressed;
            status_reason = format!("minimum tension {tmin:.3e} < 0: the chain would go slack");
            status_time = Some(t_obs);
            t_min = t_min.min(tmin);
            break;
        }
        t_min = t_min.min(tmin);
        t_max = t_max.max(tmax);
        if let Some(gain) = energy.observe(&st, steps) {
            status = Status::Unstable;
            status_reason = format!("energy grew by {gain:.2e} of the work done on the chain");
            status_time = Some(t_obs);
            break;
        }
    }
    lo.finish();
    // The last steps since the previous check are checked too.
    if status == Status::Completed
        && let Some(gain) = energy.check(&st)
    {
        status = Status::Unstable;
        status_reason = format!("energy grew by {gain:.2e} of the work done on the chain");
        status_time = Some(st.t_obs);
    }
    let wall_s = start.elapsed().as_secs_f64();

    let snap = snap.finish();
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
    let segments_per_radius = scene.pi2 / chain.ds;
    let min_spr = min_segments_per_radius(scene.t_lo_rtol);
    if status == Status::Completed && segments_per_radius < min_spr {
        status = Status::UnderResolved;
        status_reason = format!(
            "R/ds = {segments_per_radius:.2} < {min_spr:.1}: contact arc under-resolved for t_lo_rtol = {:e}",
            scene.t_lo_rtol
        );
    }
    // A lift-off after the chain went slack is not valid.
    let valid_until = match status {
        Status::Compressed | Status::Unstable => status_time.unwrap_or(f64::INFINITY),
        _ => f64::INFINITY,
    };
    let liftoff = lo.result().filter(|l| l.t_lo <= valid_until);
    let t_lo_theory = exact.t_lo();
    let s_c_lo_theory = exact.s_c_lo();
    let summary = RunSummary {
        pi2: scene.pi2,
        pi3: scene.pi3,
        pulled_length: chain.pulled_length,
        segments_per_length: scene.segments_per_length,
        segments: n_seg,
        segments_per_radius,
        status,
        status_reason,
        status_time,
        t_end: scene.t_end,
        t_final: st.t,
        steps,
        wall_s,
        dt_min: if steps > 0 { dt_min } else { 0.0 },
        dt_max,
        newton_iters_max,
        newton_iters_mean: newton_iters_total as f64 / steps.max(1) as f64,
        t_lo: liftoff.map(|l| l.t_lo),
        t_lo_theory,
        t_lo_rel_err: liftoff.map(|l| l.t_lo / t_lo_theory - 1.0),
        s_c_lo: liftoff.map(|l| l.s_c_lo),
        s_c_lo_theory,
        s_c_lo_rel_err: liftoff.map(|l| l.s_c_lo / s_c_lo_theory - 1.0),
        t_lo_window: liftoff.map(|l| [l.window.0, l.window.1]),
        max_length_residual: max_res,
        min_tension: if t_min.is_finite() { t_min } else { 0.0 },
        max_tension: if t_max.is_finite() { t_max } else { 0.0 },
        energy_balance: energy.balance(),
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
    };
    (summary, recorder.map(SeriesRecorder::finish))
}

/// Energy of the dynamic nodes against the work done by the pulled end.
struct EnergyLedger {
    e0: f64,
    work_in: f64,
    last: Option<(f64, f64)>,
    balance: Option<f64>,
}

impl EnergyLedger {
    fn new(st: &Stepper) -> Self {
        Self {
            e0: Self::energy(st),
            work_in: 0.0,
            last: None,
            balance: None,
        }
    }

    /// Kinetic plus gravitational energy of the dynamic nodes at the observation.
    fn energy(st: &Stepper) -> f64 {
        let n = st.n_segments();
        let mut e = 0.0;
        for i in 0..n {
            e += st.mass[i] * (0.5 * st.v_obs[i].norm_squared() + st.gravity * st.x_obs[i].y);
        }
        e
    }

    /// Books one observation (the pull's work every step, the energy every
    /// [`ENERGY_CHECK_INTERVAL`] steps); returns the relative energy gain if it is too large.
    fn observe(&mut self, st: &Stepper, step: u64) -> Option<f64> {
        let n = st.n_segments();
        let e: Vec2 = (st.x_obs[n] - st.x_obs[n - 1]) / st.ds;
        let power = st.force_obs[n - 1].y * e.dot(&st.v_end(st.t_obs));
        if let Some((t_prev, p_prev)) = self.last {
            self.work_in += 0.5 * (power + p_prev) * (st.t_obs - t_prev);
        }
        self.last = Some((st.t_obs, power));
        if self.work_in <= 0.0 || !step.is_multiple_of(ENERGY_CHECK_INTERVAL) {
            return None;
        }
        self.check(st)
    }

    /// The relative energy gain at the observation, if it is too large.
    fn check(&mut self, st: &Stepper) -> Option<f64> {
        if self.work_in <= 0.0 {
            return None;
        }
        let gain = (Self::energy(st) - self.e0 - self.work_in) / self.work_in;
        self.balance = Some(gain);
        (gain > ENERGY_GAIN_RTOL).then_some(gain)
    }

    fn balance(&self) -> Option<f64> {
        self.balance
    }
}
