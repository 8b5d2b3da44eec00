//! Lift-off detection: the root of the smooth contact pressure at C.
//!
//! docs/model.md explains why "first node released" and "first multiplier at zero" fire about a
//! third too early (every node arriving at C is a small inelastic impact and chatters) and
//! why a gap threshold is late. The rule used here:
//!
//! 1. **Main arc.** At every observation, take the longest contiguous run of nodes in contact.
//! 2. **Pressure law on the arc.** Nodes in contact slide along the circle as one body with
//!    a common speed `v(t)` and tangential acceleration, so the tension on the arc is
//!    `T = c0 + c1 psi + g R (c2 sin psi + c3 cos psi)` and the pressure
//!    `P = (T - v^2) / R + g n . e_y` has the form `A + B psi + C sin psi + D cos psi` in the
//!    angle `psi` travelled from C = `(-R, 0)` (`A + B psi` without gravity). This holds
//!    before and after lift-off; it is the structure of contact on a circle, not a fit to the
//!    answer. Least squares over the arc's nodes, leaving out [`ARC_END_SKIP`] nodes at each
//!    end (the node that just arrived and the one about to leave carry half a segment and
//!    the impact), gives the arc's pressure extrapolated to `psi = 0`: `P_C(t)`. With friction
//!    `mu` the term in `psi` is `(e^(mu psi) - 1) / mu` ([`LiftOffDetector::with_friction`]).
//!    The nodes of the arc are `dtheta = 2 asin(ds / 2R)` apart in angle (chords of length
//!    `ds` on the circle), so one `atan2` per observation places them all.
//! 3. **Root in time.** `P_C(t)` carries the step-scale noise of the arrivals; once it first
//!    goes negative at `t_x`, a quadratic least-squares fit of `P_C` over the samples in
//!    `[t_x (1 - LO_WINDOW), t_x]` (the exact `P_C` is quadratic in `t` before lift-off) has
//!    its root nearest `t_x` taken as `t_lo`.
//!
//!    With a falling mass the chain slides as one body with `x'' = A + k^2 x`, and
//!    `P_C = ((x'' + g)(1 - x) - v^2) / R` is quadratic in the length pulled in, `x = A u(t)`
//!    with `u(t) = (cosh(k t) - 1) / k^2` ([`pulled_clock`]; docs/model.md), not in `t`: a
//!    quadratic in `t` over the window misses the root by 0.19 % at `pi1 = 0.3`, at every
//!    mesh (measured 0.25 % to 0.20 % from 100 to 800 per L). So the fit is quadratic in
//!    `u(t)`, with the scene's `k` ([`LiftOffDetector::with_clock`]), and its root is taken
//!    back to `t`. `u` is `t^2 / 2` for the prescribed drive, whose fit stays in `t`.
//!
//! The hanging length `s_C(t)` is the material coordinate where the free side crosses
//! `y = 0`, linearly interpolated between nodes (exact for the straight vertical free side);
//! `s_c_lo` is its linear interpolation in time at `t_lo`.

use crate::math::{NormalEquations, Vec2};
use std::f64::consts::PI;

/// Nodes left out of the pressure fit at each end of the main arc. The end nodes carry only
/// half a segment of contact; their neighbours carry the arrival (or departure) impulse.
/// In the resolution study (100 to 1600 segments per L, the four verification scenes) leaving
/// out 2 or 4 nodes gave the same `t_lo` to within the 800-to-1600 change, 1 did not.
pub const ARC_END_SKIP: usize = 2;
/// Length of the time window of the quadratic fit of `P_C(t)`, relative to the first
/// negative sample time `t_x`: the fit uses `[t_x (1 - LO_WINDOW), t_x]`. Only samples before
/// the crossing are used (after lift-off `P_C` leaves the quadratic law). The window must
/// hold many arrival periods `ds / v` to average their noise. Chosen from self-convergence:
/// windows of 0.1 and 0.2 left the sequence over 100..1600 segments per L non-monotone
/// (noise), windows 0.4 to 0.8 agreed at 1600 segments per L to within the 800-to-1600
/// change; 0.5 (the second half of the pre-lift-off history) is inside that plateau.
pub const LO_WINDOW: f64 = 0.5;
/// Fewest samples in the window of the quadratic fit of `P_C(t)`.
pub const MIN_FIT_SAMPLES: usize = 8;
/// Fewest nodes in the fit of the arc pressure beyond the basis size.
const MIN_EXTRA_FIT_NODES: usize = 2;

/// One observation of the contact pressure at C and the hanging length.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    t: f64,
    p_c: f64,
    s_c: f64,
}

/// The lift-off event as measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiftOff {
    /// Lift-off time `tbar_LO`.
    pub t_lo: f64,
    /// Hanging length at lift-off (units of `L`).
    pub s_c_lo: f64,
    /// Time window of the fit of `P_C(t)`.
    pub window: (f64, f64),
    /// `d P_C / dt` at `t_lo` from the fit (units of `rho a / sqrt(L/a)`).
    pub dp_dt: f64,
}

/// The free choices of the rule (module docs), with the defaults of the engine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiftOffRule {
    /// Nodes left out at each end of the main arc ([`ARC_END_SKIP`]).
    pub arc_end_skip: usize,
    /// Relative length of the time window of the `P_C(t)` fit ([`LO_WINDOW`]).
    pub window: f64,
}

impl Default for LiftOffRule {
    fn default() -> Self {
        Self {
            arc_end_skip: ARC_END_SKIP,
            window: LO_WINDOW,
        }
    }
}

/// Follows `P_C(t)` run by run; see the module docs.
#[derive(Debug, Clone)]
pub struct LiftOffDetector {
    rule: LiftOffRule,
    ds: f64,
    dtheta: f64,
    with_gravity: bool,
    /// `(sin, cos)` of `k dtheta` for `k = 0, 1, ...` (grown as the fits need them): each fitted
    /// node's `sin psi` and `cos psi` by the angle-addition formulas, one `sin_cos` per fit.
    turn: Vec<(f64, f64)>,
    samples: Vec<Sample>,
    first_negative: Option<f64>,
    result: Option<LiftOff>,
    done: bool,
    /// Node index where the free side last crossed `y = 0` (search hint).
    hint: usize,
    /// With a falling mass, the rate `k` of its one-body motion: the fit of `P_C` is then in
    /// [`pulled_clock`] (module docs).
    clock: Option<f64>,
    /// The pulley's friction coefficient `mu`: the arc's pressure law then grows as
    /// `e^(mu psi)` (module docs, step 2).
    friction: f64,
}

/// Terms of the Taylor series of `sinh(z) / z` kept below [`SINHC_SERIES_BELOW`].
const SINHC_TERMS: [f64; 5] = [1.0, 1.0 / 6.0, 1.0 / 120.0, 1.0 / 5040.0, 1.0 / 362_880.0];
/// Below this `|z|` `sinh(z) / z` is its series (the next term, `z^10 / 11!`, is under
/// 3e-18): `(e^z - e^-z) / 2z` would lose about `eps / z` to cancellation.
pub const SINHC_SERIES_BELOW: f64 = 0.1;
/// Newton iterations that take the root of the `P_C` fit in [`pulled_clock`] back to time,
/// from `t_x` (a step or so away): the error squares at each, from about 1e-3, so 4 reach
/// round-off with room.
pub const CLOCK_NEWTON_ITERS: usize = 4;

/// `sinh(z) / z`, without cancellation near 0. Twin of `sinhc` in kernels/step.wgsl.
pub fn sinhc(z: f64) -> f64 {
    if z.abs() < SINHC_SERIES_BELOW {
        let z2 = z * z;
        SINHC_TERMS.iter().rev().fold(0.0, |acc, c| acc * z2 + c)
    } else {
        let e = z.exp();
        0.5 * (e - 1.0 / e) / z
    }
}

/// The clock of a falling mass's one-body motion, `u(t) = (cosh(k t) - 1) / k^2 = (t^2 / 2)
/// (sinh(k t / 2) / (k t / 2))^2` (units of `t^2`; `t^2 / 2` at `k = 0`): the length pulled in
/// is `A u(t)` (docs/model.md, "With a falling mass"). Twin of `pulled_clock` in
/// kernels/step.wgsl.
pub fn pulled_clock(t: f64, k: f64) -> f64 {
    let s = sinhc(0.5 * k * t);
    0.5 * t * t * s * s
}

/// `du / dt` of [`pulled_clock`], `sinh(k t) / k`.
pub fn pulled_clock_rate(t: f64, k: f64) -> f64 {
    t * sinhc(k * t)
}

/// The time at which [`pulled_clock`] reaches `u`, by Newton from `t0` (near it).
pub fn pulled_clock_inverse(u: f64, k: f64, t0: f64) -> f64 {
    let mut t = t0;
    for _ in 0..CLOCK_NEWTON_ITERS {
        t -= (pulled_clock(t, k) - u) / pulled_clock_rate(t, k);
    }
    t
}

impl LiftOffDetector {
    /// A detector for a pulley of radius `radius`, segments of `ds`, gravity on or off.
    pub fn new(radius: f64, ds: f64, with_gravity: bool, i_contact: usize) -> Self {
        Self::with_rule(LiftOffRule::default(), radius, ds, with_gravity, i_contact)
    }

    /// A detector with another rule (for studies of the rule's dependence).
    pub fn with_rule(
        rule: LiftOffRule,
        radius: f64,
        ds: f64,
        with_gravity: bool,
        i_contact: usize,
    ) -> Self {
        Self {
            rule,
            ds,
            dtheta: 2.0 * (ds / (2.0 * radius)).asin(),
            with_gravity,
            turn: Vec::new(),
            samples: Vec::new(),
            first_negative: None,
            result: None,
            done: false,
            hint: i_contact,
            clock: None,
            friction: 0.0,
        }
    }

    /// The detector for a pulley with Coulomb friction `mu` (`contact.friction`): along the
    /// sliding arc the tension solves `dT/dpsi = mu T + ...` (`crate::exact::Friction`), so the
    /// pressure law's `psi` becomes `(e^(mu psi) - 1) / mu` (its limit at `mu = 0`). Measured
    /// at 100 per L with the frictionless law, `t_lo` came 0.8 %, 3 % and 69 % early at `mu =
    /// 0.5, 0.7, 1`: the law's extrapolation to C missed the exponential.
    pub fn with_friction(mut self, mu: f64) -> Self {
        self.friction = mu;
        self
    }

    /// The detector for a falling mass whose one-body motion has the rate `k`
    /// ([`crate::exact::FallingMass::clock_rate`]): `P_C` is fitted in [`pulled_clock`].
    pub fn with_clock(mut self, k: f64) -> Self {
        self.clock = Some(k);
        self
    }

    /// Whether the detector has finished (found lift-off or given up).
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The lift-off event, once found.
    pub fn result(&self) -> Option<LiftOff> {
        self.result
    }

    /// Time `P_C` first went negative, if it has.
    pub fn first_negative(&self) -> Option<f64> {
        self.first_negative
    }

    /// Reads one observation: time, node positions, contact set and `(mu, lambda)` forces.
    pub fn observe(&mut self, t: f64, x: &[Vec2], contact: &[bool], force: &[Vec2]) {
        self.observe_view(t, &Nodes { x, contact, force });
    }

    /// [`LiftOffDetector::observe`] of a state read where it is, node by node ([`NodeView`]:
    /// a lane group's run is read in its lane, not copied out).
    pub fn observe_view(&mut self, t: f64, v: &impl NodeView) {
        if self.done {
            return;
        }
        let p_c = self.pressure_at_c_view(v);
        let s_c = if p_c.is_some() {
            self.hanging_length(v)
        } else {
            0.0
        };
        self.observe_sample(t, p_c, s_c);
    }

    /// Reads one observation measured elsewhere (the GPU kernel measures `P_C` and `s_C` the
    /// way [`LiftOffDetector::pressure_at_c`] and the hanging length do): `p_c` is `None`
    /// where the arc had too few nodes to fit.
    pub fn observe_sample(&mut self, t: f64, p_c: Option<f64>, s_c: f64) {
        if self.done {
            return;
        }
        let Some(p_c) = p_c else {
            // No arc to fit: the contact is gone or under-resolved.
            self.finish();
            return;
        };
        self.samples.push(Sample { t, p_c, s_c });
        if p_c < 0.0 {
            self.first_negative = Some(t);
            self.finish();
        }
    }

    /// Takes a lift-off measured elsewhere (the GPU kernel fits `P_C(t)` as
    /// [`LiftOffDetector::finish`] does): `P_C` first went negative at `first_negative`, and
    /// the fit gave `result`. The detection is over.
    pub fn set_measured(&mut self, first_negative: f64, result: Option<LiftOff>) {
        self.first_negative = Some(first_negative);
        self.result = result;
        self.done = true;
        self.samples = Vec::new();
    }

    /// Ends the detection with what the samples allow (also at the end of a run).
    pub fn finish(&mut self) {
        if self.done {
            return;
        }
        self.done = true;
        if let Some(tx) = self.first_negative {
            self.result = self.root_near(tx);
        }
        self.samples = Vec::new();
    }

    /// Pressure of the main arc extrapolated to `psi = 0` (units of `rho a`), or `None`
    /// without enough nodes.
    pub fn pressure_at_c(&mut self, x: &[Vec2], contact: &[bool], force: &[Vec2]) -> Option<f64> {
        self.pressure_at_c_view(&Nodes { x, contact, force })
    }

    /// [`LiftOffDetector::pressure_at_c`] of a [`NodeView`].
    fn pressure_at_c_view(&mut self, v: &impl NodeView) -> Option<f64> {
        let arc = main_arc_by(v.contacts(), |i| v.contact(i));
        let (lo, hi) = interior(arc, self.rule.arc_end_skip);
        let basis = if self.with_gravity { 4 } else { 2 };
        if hi <= lo || hi - lo < basis + MIN_EXTRA_FIT_NODES {
            return None;
        }
        // Angle travelled from C of the first fitted node; the others follow by dtheta.
        let p0 = v.x(lo);
        let psi0 = PI - p0.y.atan2(p0.x).rem_euclid(2.0 * PI);
        let (sin0, cos0) = if self.with_gravity {
            self.turn_table(hi - lo);
            psi0.sin_cos()
        } else {
            (0.0, 0.0)
        };
        let mut ne = NormalEquations::new(basis);
        for i in lo..hi {
            let mut psi = psi0 + (i - lo) as f64 * self.dtheta;
            if self.friction > 0.0 {
                let z = self.friction * psi;
                psi = if z == 0.0 {
                    psi
                } else {
                    z.exp_m1() / self.friction
                };
            }
            let p = v.force(i).x / self.ds;
            if self.with_gravity {
                // sin and cos of psi0 + k dtheta: within a few ulp of `psi.sin()` and
                // `psi.cos()` (tested), for a tenth of their cost.
                let (sin, cos) = turned((sin0, cos0), self.turn[i - lo]);
                ne.add_fixed(&[1.0, psi, sin, cos], p);
            } else {
                ne.add_fixed(&[1.0, psi], p);
            }
        }
        let c = ne.solve()?;
        Some(if self.with_gravity { c[0] + c[3] } else { c[0] })
    }

    /// Grows [`Self::turn`] to at least `len` entries.
    fn turn_table(&mut self, len: usize) {
        while self.turn.len() < len {
            self.turn
                .push((self.turn.len() as f64 * self.dtheta).sin_cos());
        }
    }

    /// Material coordinate where the free side crosses `y = 0` (the hanging length).
    fn hanging_length(&mut self, v: &impl NodeView) -> f64 {
        let nodes = v.nodes();
        let mut j = self.hint.min(nodes - 2);
        // Move to the segment j -> j+1 with y_j < 0 <= y_{j+1}.
        while j > 0 && v.x(j).y >= 0.0 {
            j -= 1;
        }
        while j + 2 < nodes && v.x(j + 1).y < 0.0 {
            j += 1;
        }
        self.hint = j;
        let (ya, yb) = (v.x(j).y, v.x(j + 1).y);
        let frac = if yb > ya {
            (-ya / (yb - ya)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (j as f64 + frac) * self.ds
    }

    /// Root of a quadratic fit of `P_C(t)` (with a falling mass, of `P_C(u(t))`) over the
    /// window around `tx`.
    fn root_near(&self, tx: f64) -> Option<LiftOff> {
        let (ta, tb) = (tx * (1.0 - self.rule.window), tx);
        // The fit's clock: time, or the falling mass's u(t).
        let clock = |t: f64| self.clock.map_or(t, |k| pulled_clock(t, k));
        let cx = clock(tx);
        let mut ne = NormalEquations::new(3);
        let mut n = 0;
        for s in self.samples.iter().filter(|s| s.t >= ta && s.t <= tb) {
            // Centred and scaled time keeps the normal equations well conditioned.
            let u = (clock(s.t) - cx) / cx;
            ne.add(&[1.0, u, u * u], s.p_c);
            n += 1;
        }
        if n < MIN_FIT_SAMPLES {
            return None;
        }
        let c = ne.solve()?;
        let u = quadratic_root_near_zero(c[0], c[1], c[2])?;
        let dp_du = (c[1] + 2.0 * c[2] * u) / cx;
        let (t_lo, dp_dt) = match self.clock {
            None => (tx + u * tx, dp_du),
            Some(k) => {
                let t_lo = pulled_clock_inverse(cx + u * cx, k, tx);
                (t_lo, dp_du * pulled_clock_rate(t_lo, k))
            }
        };
        let s_c_lo = self.interpolate_s_c(t_lo)?;
        Some(LiftOff {
            t_lo,
            s_c_lo,
            window: (ta, tb.min(self.samples.last()?.t)),
            dp_dt,
        })
    }

    fn interpolate_s_c(&self, t: f64) -> Option<f64> {
        // The root lies at most a step or so past the last sample: extrapolate linearly
        // from the nearest pair there.
        if self.samples.len() < 2 {
            return None;
        }
        let k = self
            .samples
            .partition_point(|s| s.t <= t)
            .clamp(1, self.samples.len() - 1);
        let (a, b) = (self.samples[k - 1], self.samples[k]);
        let f = (t - a.t) / (b.t - a.t);
        Some(a.s_c + f * (b.s_c - a.s_c))
    }
}

/// What the detector reads of a state, node by node: the observed positions, the contact set
/// and the `(mu, lambda)` forces. Slices ([`Nodes`]), or a lane of a lane group read in place
/// (`cpu::wide`).
pub trait NodeView {
    /// Nodes with a position.
    fn nodes(&self) -> usize;
    /// Nodes with a contact flag and a force (the dynamic nodes).
    fn contacts(&self) -> usize;
    /// Position of node `i` (units of `L`).
    fn x(&self, i: usize) -> Vec2;
    /// Whether dynamic node `i` is in contact.
    fn contact(&self, i: usize) -> bool;
    /// The `(mu, lambda)` forces of dynamic node `i`.
    fn force(&self, i: usize) -> Vec2;
}

/// A state held in slices, as a [`NodeView`].
pub struct Nodes<'a> {
    /// Positions.
    pub x: &'a [Vec2],
    /// Contact set.
    pub contact: &'a [bool],
    /// `(mu, lambda)` forces.
    pub force: &'a [Vec2],
}

impl NodeView for Nodes<'_> {
    fn nodes(&self) -> usize {
        self.x.len()
    }
    fn contacts(&self) -> usize {
        self.contact.len()
    }
    fn x(&self, i: usize) -> Vec2 {
        self.x[i]
    }
    fn contact(&self, i: usize) -> bool {
        self.contact[i]
    }
    fn force(&self, i: usize) -> Vec2 {
        self.force[i]
    }
}

/// The main contact arc: the longest contiguous run of nodes in contact, as the node range
/// `[start, end)` (the first such run on a tie; empty when no node is in contact).
pub fn main_arc(contact: &[bool]) -> (usize, usize) {
    main_arc_by(contact.len(), |i| contact[i])
}

/// [`main_arc`] of `len` nodes whose contact flags `contact` gives.
fn main_arc_by(len: usize, contact: impl Fn(usize) -> bool) -> (usize, usize) {
    let (mut best, mut run_start) = ((0usize, 0usize), None);
    for i in 0..=len {
        let on = i < len && contact(i);
        match (on, run_start) {
            (true, None) => run_start = Some(i),
            (false, Some(s)) => {
                if i - s > best.1 - best.0 {
                    best = (s, i);
                }
                run_start = None;
            }
            _ => {}
        }
    }
    best
}

/// The main arc without `skip` nodes at each end, as `[lo, hi)` (possibly empty: `hi <= lo`).
pub fn main_arc_interior(contact: &[bool], skip: usize) -> (usize, usize) {
    interior(main_arc(contact), skip)
}

/// The arc `[a, b)` without `skip` nodes at each end.
fn interior((a, b): (usize, usize), skip: usize) -> (usize, usize) {
    (a + skip, b.saturating_sub(skip))
}

/// `(sin, cos)` of `a + b` from those of `a` and `b`.
fn turned((sin_a, cos_a): (f64, f64), (sin_b, cos_b): (f64, f64)) -> (f64, f64) {
    (sin_a * cos_b + cos_a * sin_b, cos_a * cos_b - sin_a * sin_b)
}

/// Root of `c0 + c1 u + c2 u^2` nearest `u = 0`, computed without cancellation.
fn quadratic_root_near_zero(c0: f64, c1: f64, c2: f64) -> Option<f64> {
    if c2 == 0.0 || (c2 * c0 / (c1 * c1)).abs() < 1e-14 {
        return (c1 != 0.0).then(|| -c0 / c1);
    }
    let disc = c1 * c1 - 4.0 * c2 * c0;
    if disc < 0.0 {
        return None;
    }
    let q = -0.5 * (c1 + c1.signum() * disc.sqrt());
    let (r1, r2) = (q / c2, c0 / q);
    Some(if r1.abs() < r2.abs() { r1 } else { r2 })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fit's `sin psi`, `cos psi` by angle addition against `f64::sin`, `f64::cos` of the
    /// same `psi`: they differ by the rounding of `psi = psi0 + k dtheta` (half an ulp of
    /// `psi <= 2 pi`, about 4.4e-16) and a few roundings of the sums (ulps of 1).
    #[test]
    fn angle_addition_is_sin_and_cos() {
        const ANGLE_ADDITION_TOL: f64 = 8.0 * f64::EPSILON;
        let mut det = LiftOffDetector::new(0.15, 1e-3, true, 0);
        det.turn_table(1200);
        let mut worst: f64 = 0.0;
        for psi0 in [-0.3, 0.0, 1e-3, 0.7, 2.0] {
            let (sin0, cos0) = f64::sin_cos(psi0);
            for (k, &turn) in det.turn.iter().enumerate() {
                let psi = psi0 + k as f64 * det.dtheta;
                let (sin, cos) = turned((sin0, cos0), turn);
                worst = worst
                    .max((sin - psi.sin()).abs())
                    .max((cos - psi.cos()).abs());
            }
        }
        assert!(worst <= ANGLE_ADDITION_TOL, "largest difference {worst:e}");
        assert!(worst > 0.0, "the two ways round differently somewhere");
    }

    /// The falling mass's clock: `sinhc` against `sinh(z) / z` on both sides of the series'
    /// switch, `u(t) -> t^2 / 2` as `k -> 0`, `u` against `(cosh(k t) - 1) / k^2`, and the
    /// inverse taking `u` back to `t` from a start a few steps away.
    #[test]
    fn the_pulled_clock_and_its_inverse() {
        for z in [1e-8, 1e-3, 0.05, 0.099, 0.1, 0.5, 2.0, -0.7] {
            let want = f64::sinh(z) / z;
            assert!((sinhc(z) - want).abs() <= 4.0 * f64::EPSILON * want, "{z}");
        }
        assert_eq!(sinhc(0.0), 1.0);
        for t in [0.3, 1.0, 1.4] {
            assert_eq!(pulled_clock(t, 0.0), 0.5 * t * t);
            for k in [1e-6, 0.2, 0.59, 1.5] {
                let u = pulled_clock(t, k);
                let direct = ((k * t).cosh() - 1.0) / (k * k);
                // The direct form loses eps / (k t)^2 to cancellation; compare where it can.
                if k * t > 0.1 {
                    assert!((u - direct).abs() <= 1e-14 * u, "{t} {k}");
                }
                // Newton stops at the rounding of u (a handful of operations), over u's
                // relative rate t u' / u >= 2: measured 2.7e-16 at t = 0.3, k = 1.5.
                let back = pulled_clock_inverse(u, k, 1.01 * t);
                assert!(
                    (back - t).abs() <= 8.0 * f64::EPSILON * t,
                    "{t} {k}: {back}"
                );
                let h = 1e-6;
                let rate = (pulled_clock(t + h, k) - pulled_clock(t - h, k)) / (2.0 * h);
                assert!((rate - pulled_clock_rate(t, k)).abs() <= 1e-8 * rate);
            }
        }
    }

    #[test]
    fn main_arc_is_the_longest_run() {
        let c = [
            false, true, true, false, true, true, true, true, false, true,
        ];
        assert_eq!(main_arc(&c), (4, 8));
        assert_eq!(main_arc_interior(&c, 1), (5, 7));
        assert_eq!(main_arc(&[false; 4]), (0, 0));
        assert_eq!(main_arc(&[true; 3]), (0, 3));
    }

    #[test]
    fn quadratic_root_is_the_one_near_zero() {
        // (u - 0.01)(u + 50) = u^2 + 49.99 u - 0.5
        let u = quadratic_root_near_zero(-0.5, 49.99, 1.0).unwrap();
        assert!((u - 0.01).abs() < 1e-15);
        assert!((quadratic_root_near_zero(1.0, -2.0, 0.0).unwrap() - 0.5).abs() < 1e-15);
        assert_eq!(quadratic_root_near_zero(1.0, 0.0, 1.0), None);
    }
}
