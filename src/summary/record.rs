//! The bookkeeping of one run that the CPU loop ([`crate::cpu::run`]) and the GPU host
//! ([`crate::gpu::step`]) share: step statistics, the lift-off and snapping detectors, the
//! tension and energy checks, the status and the summary. Both feed it in the same order, once
//! per step; the kernel's twin of the per-step part is `book_step` (kernels/step.wgsl).

use super::{Health, Regime, RunSummary, Status};
use crate::cpu::step::{StepError, node_mass};
use crate::events::liftoff::{LiftOffDetector, LiftOffRule};
use crate::events::snap::{SnapDetector, SnapEnd, SnapWatch};
use crate::exact::{Exact, FallingMass};
use crate::math::Vec2;
use crate::scene::chain::InitialChain;
use crate::scene::{CFL_STABLE_MAX, Scene, Stop};

/// The `t* - t` (units of `sqrt(L/a)`) of the summary's one local exponent, `alpha_tau`: the
/// smallest power of two at which the reference scene's local exponent at 1000 per L had an
/// error bar (from 500 per L, `numerics.error_estimate`) below 0.1 (0.094; at 1/16 it was
/// 0.18, at 1/32 0.25), so that runs compared at it compare converged values.
pub const ALPHA_TAU: f64 = 0.125;
/// The chain is `compressed` once its minimum tension is below `-COMPRESSION_RTOL * max T`.
/// The multipliers' round-off is about `eps * cond ~ 1e-16 * n^2`, far below this; a
/// chain that really goes slack reaches `O(1)` negative tensions within a few steps.
pub const COMPRESSION_RTOL: f64 = 1e-6;
/// The run is `unstable` once `E(t) - E(0) - W_in(t)` (energy gained beyond the work of the
/// pulled end) exceeds this fraction of `W_in`. Contact impacts only dissipate, so a
/// healthy run stays at or below zero up to the O(dt^2) error of the work integral.
pub const ENERGY_GAIN_RTOL: f64 = 0.02;
/// With friction, the energy balance is relative to at least this fraction of the chain's
/// energy scale `(1 + pi3) L_end` (units `rho a L^2`): a chain the friction holds at rest takes
/// almost no work (its arc is stuck; only its pulled side swings below the arc's last chord, at
/// speeds up to 1e-2 near the holding threshold), and the balance over so little work is that
/// swing's integration error, not a gain: at 1e-6 a chain held at `mu = 0.4386` (`pi1 = 0.3`,
/// `pi2 = 0.1`, 100 per L) ended `unstable` at `t = 1.84`. A blow-up grows past the floor within
/// a few checks.
pub const ENERGY_FLOOR_RTOL: f64 = 1e-4;
/// Steps between two energy checks (an energy is a pass over all nodes; a blow-up grows over
/// many steps).
pub const ENERGY_CHECK_INTERVAL: u64 = 8;
/// A Newton stall whose relative length residual is above this is a blow-up (`unstable`), not
/// the stall at a curvature peak, which stops short of round-off (measured 2.5e-10 at 800
/// per L; an unstable step at cfl 1 reached 4e96).
pub const STALL_BLOW_UP: f64 = 1e-3;
/// Measured envelope of the lift-off error against the segments across the pulley radius:
/// `|t_lo / t_lo_theory - 1| <= LIFT_OFF_ERROR_COEFF / (R / ds)`. In the lift-off resolution
/// study (docs/results.md: pi2 = 0.02 and 0.05, pi3 = 0, R/ds = 4 to 32; the four verification
/// scenes up to R/ds = 800) every run with `R/ds >= 8` lay inside it (at R/ds = 8: 7.0e-3 and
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

/// Measured envelope of the snap's error against the mesh, `n` segments per `L`:
/// `|t_star / t_star_ref - 1| <= (SNAP_ERROR_BASE + SNAP_ERROR_PER_PI2 pi2) / n`. In the snap
/// resolution study (docs/numerics.md, "Resolution": `sweeps/snap-resolution.toml`, `pi2` 0.02
/// to 2 at `pi3` 0 and 1, 200 to 1600 per L against 3200), the first-order estimate
/// `n |t*(n) - t*(3200)| 3200 / (3200 - n) / t*` reached 2.2 at `pi2 = 0.063`, 2.6 at 0.2, 3.2
/// at 0.63 and 10.7 at 2 (runs with `R/ds` of at least [`SNAP_MIN_SEGMENTS_PER_RADIUS`]); the
/// line through 2.5 and 4.5 per unit `pi2` lies above every one.
pub const SNAP_ERROR_BASE: f64 = 2.5;
/// See [`SNAP_ERROR_BASE`].
pub const SNAP_ERROR_PER_PI2: f64 = 4.5;
/// Below this many segments across the radius the blow-up fit was not measured to hold: in the
/// snap resolution study it failed at `R/ds` 25 and 32 (`pi2` 0.063 and 0.02) and was 2 to 5 %
/// off at 12.6 and 16; from 40 on it lay inside the envelope.
pub const SNAP_MIN_SEGMENTS_PER_RADIUS: f64 = 40.0;

/// Fewest segments per `L` for a requested snap accuracy on a pulley of radius `pi2`: the
/// envelope [`SNAP_ERROR_BASE`] solved for `n`, and [`SNAP_MIN_SEGMENTS_PER_RADIUS`] across the
/// radius.
pub fn snap_segments_per_length(pi2: f64, t_star_rtol: f64) -> f64 {
    ((SNAP_ERROR_BASE + SNAP_ERROR_PER_PI2 * pi2) / t_star_rtol)
        .max(SNAP_MIN_SEGMENTS_PER_RADIUS / pi2)
}

/// The energy of `chain` at rest under gravity `pi3` with bending stiffness `bending`, as
/// `energy_of` reads it from a stepper at rest (the bending energy of the arc's curvature
/// added only with bending).
pub fn rest_energy(chain: &InitialChain, pi3: f64, bending: f64) -> f64 {
    let e = (0..chain.x.len() - 1)
        .map(|i| node_energy(node_mass(i, chain.ds), Vec2::zeros(), chain.x[i].y, pi3))
        .fold(0.0, |e, x| e + x);
    if bending > 0.0 {
        e + crate::cpu::bending::bending_energy(&chain.x, chain.ds, bending)
    } else {
        e
    }
}

/// The exact one-body motion of a scene with a falling mass (`None`: the prescribed drive), on
/// the pulled side as discretised (`pulled_length`).
pub fn falling_mass(scene: &Scene, pulled_length: f64) -> Option<FallingMass> {
    (scene.mass_ratio > 0.0).then_some(FallingMass {
        pi1: scene.mass_ratio,
        pi2: scene.pi2,
        pi3: scene.pi3,
        pulled: pulled_length,
    })
}

/// Kinetic plus gravitational energy of one node of mass `m`, velocity `v`, height `y`.
#[inline]
pub fn node_energy(m: f64, v: Vec2, y: f64, gravity: f64) -> f64 {
    m * (0.5 * v.norm_squared() + gravity * y)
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
    /// Tension bound used before the first step (docs/model.md: at most about `(a + g) L_end`).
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
    /// The first compression after lift-off where the snap is watched, `(time, minimum
    /// tension)`: booked, and the run went on ([`RunRecord::tension`]); [`RunRecord::finish`]
    /// decides whether it was the snap's.
    booked_compression: Option<(f64, f64)>,
    /// With bending: the chain is a rod that may carry compression (it bends, it does not go
    /// slack), so a negative tension neither ends the run nor sets the status; its first time
    /// is `t_compress`.
    rod: bool,
    rod_compression: Option<f64>,
    /// With a fixed step: the largest `c dt / ds` and when it was reached.
    fixed_cfl_max: Option<(f64, f64)>,
    /// With a fixed step: when `c dt / ds` first passed [`CFL_STABLE_MAX`].
    fixed_cfl_over: Option<f64>,
}

impl RunRecord {
    /// A record for a run of `scene` on `chain`.
    pub fn new(scene: &Scene, rule: LiftOffRule, chain: &InitialChain) -> Self {
        let n_seg = chain.x.len() - 1;
        let lo =
            LiftOffDetector::with_rule(rule, scene.pi2, chain.ds, scene.pi3 > 0.0, chain.i_contact);
        Self {
            lo: match falling_mass(scene, chain.pulled_length) {
                Some(f) => lo.with_clock(f.clock_rate()),
                None => lo,
            }
            .with_friction(scene.friction),
            snap: SnapDetector::new(chain.ds, scene.segments_per_length as usize)
                .regularised(scene.bending > 0.0),
            energy: EnergyLedger::new(rest_energy(chain, scene.pi3, scene.bending))
                .with_floor(energy_floor(scene, chain)),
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
            booked_compression: None,
            rod: scene.bending > 0.0,
            rod_compression: None,
            fixed_cfl_max: None,
            fixed_cfl_over: None,
        }
    }

    /// Books the CFL number `c dt / ds` of a fixed step taken at `t` (the kernel's twin is in
    /// `book_fixed_step`, kernels/step.wgsl).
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
                "the software adapter's loop budget (half its limit of 65535 trips per dispatch) was reached inside one step: the mesh is too large for it".to_string(),
            ),
        };
    }

    /// Whether the pressure at C has gone negative.
    pub fn lifted(&self) -> bool {
        self.lo.first_negative().is_some()
    }

    /// Books the tension range at `t_obs`; true when the chain is compressed (stop). Where the
    /// snap is watched (`goes_on`: after lift-off) the first compression is booked instead and
    /// the run goes on: [`RunRecord::finish`] decides whether it was the snap's (at or after
    /// the snap: the earliest of `t*`, `t_kpeak`, `t_reversal`) or ends the valid run (docs/model.md, "Regimes and health"). The
    /// largest tension is not booked after it. The kernel's twin is in `book_step`.
    pub fn tension(&mut self, t_obs: f64, (tmin, tmax): (f64, f64), goes_on: bool) -> bool {
        self.t_min = self.t_min.min(tmin);
        let slack = tmin < -COMPRESSION_RTOL * tmax.abs();
        if self.rod {
            if slack && self.rod_compression.is_none() {
                self.rod_compression = Some(t_obs);
            }
            self.t_max = self.t_max.max(tmax);
            return false;
        }
        if slack && self.booked_compression.is_none() {
            if !goes_on {
                self.compressed(t_obs, tmin);
                return true;
            }
            self.booked_compression = Some((t_obs, tmin));
        }
        if self.booked_compression.is_none() {
            self.t_max = self.t_max.max(tmax);
        }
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
        (self.energy.work_in, self.energy.friction_work) = t.work;
        // A rod's compression is its first time only (`RunRecord::tension`).
        if self.rod {
            self.rod_compression = t.booked_compression.map(|(t, _)| t);
        } else {
            self.booked_compression = t.booked_compression;
        }
        self.fixed_cfl_max = t.fixed_cfl_max;
        self.fixed_cfl_over = t.fixed_cfl_over;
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
        let mut snap = self.snap.finish();
        let (mut status, mut status_reason) = (self.status, self.status_reason);
        let status_time = self.status_time;
        // The snap: the blow-up fitted, or a curvature peak and the tip's reversal after it
        // (the exponent fit failed: `alpha` is missing, the run has snapped). A run that
        // failed afterwards (the whip after the snap compresses the chain, or the solve stalls
        // at the peak) keeps that time.
        // The curvature peak: the fit window's end, where the peak first turns by
        // THETA_RESOLVED between two segments (the tip's reversal is looked for after it).
        let seen = match (snap.fit_p6, snap.window, snap.t_reversal) {
            (Some(fit), _, _) => Some(format!("blow-up fitted, t* = {:.6}", fit.t_star)),
            (None, Some([_, tp]), Some(tr)) => Some(format!(
                "curvature peak at t = {tp:.6} and tip reversal at t = {tr:.6}; no exponent fit"
            )),
            // A rod whose peak stayed resolved (`SnapDetector::finish`'s regularised peak):
            // the peak's arrival at the free end and the reversal after it.
            (None, None, Some(tr)) if self.rod && snap.t_kpeak.is_some() => Some(format!(
                "resolved curvature peak (bending) at t = {:.6} and tip reversal at t = {tr:.6}",
                snap.t_kpeak.unwrap_or(f64::NAN)
            )),
            _ => None,
        };
        // The time after which a failure leaves the snap valid: the fit window's end, or a
        // rod's resolved peak.
        let peak_end = snap
            .window
            .map(|w| w[1])
            .or(snap.t_kpeak.filter(|_| self.rod));
        // A compression is the snap's if it came at or after the snap itself: the earliest of
        // the fitted t*, the curvature peak and the tip's reversal.
        let snap_time = [snap.fit_p6.map(|f| f.t_star), snap.t_kpeak, snap.t_reversal]
            .into_iter()
            .flatten()
            .fold(f64::INFINITY, f64::min);
        let before_snap = self.booked_compression.is_some_and(|(t, _)| t < snap_time);
        let snapped = match (seen, peak_end) {
            (Some(what), Some(end)) if status_time.is_none_or(|t| t > end) && !before_snap => {
                status_reason = match status {
                    Status::Completed => what,
                    _ => format!("{what}; then {} ({status_reason})", status.as_str()),
                };
                status = Status::Snapped;
                true
            }
            _ => false,
        };
        let mut status_time = status_time;
        match (snapped, self.booked_compression) {
            (true, Some((t, tmin))) => {
                status_reason = format!(
                    "{status_reason}; compression in the blow-up at t = {t:.6} (minimum tension {tmin:.3e})"
                );
            }
            // No snap after it: the compression ends the valid run, and what was measured after
            // it (the snap's history) is not reported.
            (false, Some((t, tmin))) if status_time.is_none_or(|s| s > t) => {
                snap = Default::default();
                status = Status::Compressed;
                status_time = Some(t);
                status_reason = format!("minimum tension {tmin:.3e} < 0: the chain would go slack");
            }
            _ => {}
        }
        // A fixed step that the tension took past the stability limit: said, not hidden (also
        // where the run is under-resolved, below), with where that lies against the fit
        // window (values fitted before it are not affected).
        let fixed_step_note = match (self.fixed_cfl_over, self.fixed_cfl_max) {
            (Some(t_over), Some((c, t))) => {
                let against = match snap.window {
                    Some([_, w1]) if t_over > w1 => {
                        format!(" (after the fit window's end {w1:.4})")
                    }
                    Some([_, w1]) => format!(" (before the fit window's end {w1:.4})"),
                    None => String::new(),
                };
                format!(
                    "; fixed dt: c dt/ds passed {CFL_STABLE_MAX} (the stability limit measured for scheme \"shake\") at t = {t_over:.4}{against} and reached {c:.3} at t = {t:.4}"
                )
            }
            _ => String::new(),
        };
        let segments_per_radius = scene.pi2 / self.chain_ds;
        let min_spr = min_segments_per_radius(scene.t_lo_rtol);
        let resolved = segments_per_radius >= min_spr;
        // Also a snap: its numbers are not trusted on an unresolved pulley either.
        if matches!(status, Status::Completed | Status::Snapped) && !resolved {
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
        status_reason.push_str(&fixed_step_note);
        // A lift-off after the chain went slack is not valid.
        let valid_until = match status {
            Status::Compressed | Status::Unstable => status_time.unwrap_or(f64::INFINITY),
            _ => f64::INFINITY,
        };
        let liftoff = self.lo.result().filter(|l| l.t_lo <= valid_until);
        let lifted_at = liftoff.map(|l| l.t_lo).or(self.lo.first_negative());
        let compressed_at = match (self.status, self.booked_compression) {
            (Status::Compressed, _) => status_time,
            (_, Some((t, _))) => Some(t),
            _ => None,
        };
        let regime = if snapped {
            Regime::Snapped
        } else if let Some(tc) = compressed_at {
            match lifted_at {
                Some(tl) if tl <= tc => Regime::CompressedAfterLiftOff,
                _ => Regime::CompressedBeforeLiftOff,
            }
        } else if lifted_at.is_some_and(|t| t <= valid_until) {
            Regime::LiftedOff
        } else {
            Regime::NoLiftOff
        };
        // The snap's accuracy, where asked: a run past lift-off on a mesh coarser than the snap
        // envelope needs for `t_star_rtol` (its snap, or the absence of one, is not trusted).
        let past_lift_off = matches!(
            regime,
            Regime::Snapped | Regime::LiftedOff | Regime::CompressedAfterLiftOff
        );
        // `(t_star_rtol, segments per L it needs)` where the mesh is coarser than that.
        let snap_short = scene
            .t_star_rtol
            .filter(|_| scene.events.snap && past_lift_off)
            .map(|r| (r, snap_segments_per_length(scene.pi2, r)))
            .filter(|&(_, need)| (scene.segments_per_length as f64) < need);
        if let Some((rtol, need)) = snap_short
            && resolved
            && matches!(status, Status::Completed | Status::Snapped)
        {
            status = Status::UnderResolved;
            status_reason = format!(
                "{} per L < {:.0}: the snap is under-resolved for t_star_rtol = {rtol:e} ({status_reason})",
                scene.segments_per_length,
                need.ceil(),
            );
        }
        let health = match status {
            Status::Unstable => Health::Unstable,
            Status::SolverStalledAtPeak if !snapped => Health::Unstable,
            _ if !resolved || snap_short.is_some() => Health::UnderResolved,
            _ => Health::Resolved,
        };
        // With a falling mass the exact solution is the chain and mass as one body, on the
        // pulled side as discretised.
        let (t_lo_theory, s_c_lo_theory) = match falling_mass(scene, self.pulled_length) {
            _ if scene.friction > 0.0 => {
                let f = crate::exact::Friction::of(scene, self.pulled_length);
                (f.t_lo(), f.s_c_lo())
            }
            Some(f) => (f.t_lo(), f.s_c_lo()),
            None => (exact.t_lo(), exact.s_c_lo()),
        };
        let steps = self.steps;
        RunSummary {
            pi2: scene.pi2,
            pi3: scene.pi3,
            mass_ratio: scene.mass_ratio,
            bending: scene.bending,
            friction: scene.friction,
            pulled_length: self.pulled_length,
            segments_per_length: scene.segments_per_length,
            segments: self.n_seg,
            segments_per_radius,
            status,
            status_reason,
            status_time,
            regime,
            health,
            t_compress: compressed_at.or(self.rod_compression),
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
            friction_loss: (scene.friction > 0.0 && self.energy.work_in() > 0.0)
                .then(|| 0.0 - self.energy.friction_work() / self.energy.work_in()),
            t_star: snap.fit_p6.map(|f| f.t_star),
            alpha: snap.fit_p6.map(|f| f.alpha),
            alpha_window: snap.window,
            alpha_window_kbar: snap.window_kbar,
            t_star_p8: snap.fit_p8.map(|f| f.t_star),
            alpha_p8: snap.fit_p8.map(|f| f.alpha),
            t_kpeak: snap.t_kpeak,
            kbar_peak: snap.kbar_peak,
            t_reversal: snap.t_reversal,
            alpha_tau: snap
                .alpha_local
                .iter()
                .find(|r| r[0] == ALPHA_TAU)
                .map(|r| r[1]),
            alpha_local: snap.alpha_local,
            beta: snap.beta,
            // Set by `error::with_error_bars` where the scene asks for them.
            ..RunSummary::default()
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
    /// Work done by the pull and by the pulley's friction (units of `rho a L^2`).
    pub work: (f64, f64),
    /// The first compression booked instead of ending the run: `(time, minimum tension)`.
    pub booked_compression: Option<(f64, f64)>,
    /// With a fixed step: the largest `c dt / ds` and its time ([`RunRecord::fixed_step_cfl`]).
    pub fixed_cfl_max: Option<(f64, f64)>,
    /// With a fixed step: when `c dt / ds` first passed [`CFL_STABLE_MAX`].
    pub fixed_cfl_over: Option<f64>,
}

/// The floor under the work the energy balance of a run of `scene` on `chain` is relative to
/// (units of `rho a L^2`): [`ENERGY_FLOOR_RTOL`] of the chain's energy scale with friction, 0
/// without.
pub fn energy_floor(scene: &Scene, chain: &InitialChain) -> f64 {
    if scene.friction > 0.0 {
        let n_seg = chain.x.len() - 1;
        ENERGY_FLOOR_RTOL * (1.0 + scene.pi3) * chain.ds * n_seg as f64
    } else {
        0.0
    }
}

/// Energy of the dynamic nodes against the work done by the pulled end, and by the pulley's
/// friction where it has any.
#[derive(Debug, Clone, Default)]
pub struct EnergyLedger {
    e0: f64,
    work_in: f64,
    last: Option<(f64, f64)>,
    balance: Option<f64>,
    friction_work: f64,
    friction_last: Option<(f64, f64)>,
    floor: f64,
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

    /// The ledger with a floor under the work the balance is relative to (see
    /// [`ENERGY_FLOOR_RTOL`]).
    pub fn with_floor(self, floor: f64) -> Self {
        Self { floor, ..self }
    }

    /// Work done by the pulley's friction on the chain so far (never positive).
    pub fn friction_work(&self) -> f64 {
        self.friction_work
    }

    /// Books the friction's power on the chain at `t` (trapezoidal, as the pull's).
    pub fn book_friction(&mut self, t: f64, power: f64) {
        if let Some((t_prev, p_prev)) = self.friction_last {
            self.friction_work += 0.5 * (power + p_prev) * (t - t_prev);
        }
        self.friction_last = Some((t, power));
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
        let gain = (e - self.e0 - self.work_in - self.friction_work) / self.work_in.max(self.floor);
        self.balance = Some(gain);
        (gain > ENERGY_GAIN_RTOL).then_some(gain)
    }
}
