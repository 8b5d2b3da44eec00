//! Snapping diagnostics after lift-off (docs/model.md, "After lift-off: what to measure").
//!
//! Every observation after lift-off records, over the material free side `sbar in [0, 1]`:
//! the curvature norms `Kbar_p = (int kappabar^p dsbar)^(1/(p-1))` for `p = 6` and `p = 8`,
//! the largest turning angle between two segments (`kappa ds`, how well the peak is
//! resolved), the curvature-weighted position `<sbar>`, the length `l` of the straight part
//! containing the free end, and the signed turning near the free end. At the end of the run
//! [`SnapDetector::finish`] measures:
//!
//! - **Fit window.** It ends at the first sample whose largest turning angle reaches
//!   [`THETA_RESOLVED`] (beyond it the peak is carried by too few segments: the unresolved
//!   last steps) and starts where `Kbar` was [`WINDOW_K_RATIO`] times smaller, walking back.
//!   Under refinement the same angle is reached at larger `Kbar`, so the window moves towards
//!   `t*` as the mesh resolves more of the approach.
//! - **`t*` and `alpha`.** `y = (d ln Kbar / dt)^(-1)` (centred differences between the
//!   neighbouring samples) is fitted by least squares with `y = (t* - t) / alpha` over the
//!   window: `t*` is its zero, `alpha` minus the reciprocal of its slope. For `p = 6` (the
//!   reported values) and `p = 8` (reported beside them as a check).
//! - **`t_kpeak`**: the time of the largest `Kbar_6` over the first excursion of `Kbar_6`
//!   above its window-end value (the blow-up), refined by a parabola through the three samples
//!   around the maximum. A fit-free estimate of `t*`.
//! - **Local exponent** `-d ln Kbar / d ln(t* - t) = (t* - t) d ln Kbar / dt` at
//!   `t* - t = tau_0 2^-k`, from the lift-off to the window end (`alpha_local` pairs).
//! - **`beta`**: `l ~ (t* - t)^beta` fitted on `ln l` against `ln(t* - t)` over the window.
//!   `l` is found walking back from the curvature peak towards the free end to the first node
//!   whose turning angle is below [`STRAIGHT_FRACTION`] of the peak's (docs/model.md: a walk from
//!   the free end is fooled by the zig-zag of the straight part).
//! - **`t_reversal`**: the first time after the window end when the signed turning over the
//!   free end's [`TIP_LENGTH`] has the opposite sign to the one it had while the peak entered
//!   that tip region (the snap itself).

use crate::math::{NormalEquations, Vec2, line_fit};
use serde::Serialize;

/// Largest turning angle between two segments (radians) at which the curvature peak still
/// counts as resolved: the fit window ends where the peak first turns this much per segment.
pub const THETA_RESOLVED: f64 = 0.2;
/// Largest turning angle between two segments (radians) from which a curvature peak counts as
/// forming: a quarter of [`THETA_RESOLVED`]. A solver stall from there on is the blow-up's
/// own (`solver_stalled_at_peak`).
pub const PEAK_FORMING_THETA: f64 = 0.25 * THETA_RESOLVED;
/// The fit window spans this factor in `Kbar` below its end.
pub const WINDOW_K_RATIO: f64 = 4.0;
/// Turning angle, relative to the peak's, below which a segment counts as straight.
pub const STRAIGHT_FRACTION: f64 = 0.1;
/// Material length (units of `L`) of the tip region whose signed turning defines the reversal.
pub const TIP_LENGTH: f64 = 0.02;
/// How far (units of `L`) the curvature-weighted position `<sbar>` of a chain with bending must
/// come back from its closest approach to the free end for the peak's arrival to be over
/// ([`SnapDetector::finish`] with bending): a tenth of the free side, ten times the
/// fluctuation of `<sbar>` seen on its way in at 1000 per L (0.01 to 0.03).
pub const PEAK_RETURN: f64 = 0.1;
/// Smallest `t_kpeak - t` of a regularised peak's local exponents, in sample spacings
/// ([`SnapDetector::finish`] with bending): 5 spacings give the smoothing's half-width
/// `0.2 (t* - t)` at least one spacing.
pub const PEAK_TAU_SAMPLES: f64 = 5.0;
/// Half-width of the smoothing of `d ln Kbar / dt` (first pass), relative to the fit
/// window's length.
pub const DERIVATIVE_SPAN: f64 = 1.0 / 16.0;
/// Half-width of the smoothing of `d ln Kbar / dt` (second pass), relative to `t* - t`.
pub const DERIVATIVE_SPAN_TO_TSTAR: f64 = 0.2;

/// The curvature measures of one configuration over the free side (`t` unset).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time (set when recorded).
    pub t: f64,
    /// `Kbar_6`.
    pub k6: f64,
    /// `Kbar_8`.
    pub k8: f64,
    /// Largest turning angle between two segments (radians).
    pub theta_max: f64,
    /// Node of the largest turning angle.
    pub i_peak: usize,
    /// `<sbar>`, the `kappa^6`-weighted mean position.
    pub s_mean: f64,
    /// Length of the straight part containing the free end (units of `L`).
    pub l_straight: f64,
    /// Signed turning over the tip region (radians).
    pub tip_turn: f64,
}

impl Sample {
    /// The measures from the sums over the free side `[sum w kappa^6, sum w kappa^8,
    /// sum w kappa^6 sbar]` and the peak's data (the GPU kernel measures these sums).
    pub fn from_sums(
        [sum6, sum8, sum_s]: [f64; 3],
        theta_max: f64,
        i_peak: usize,
        l_straight: f64,
        tip_turn: f64,
    ) -> Sample {
        Sample {
            t: 0.0,
            k6: sum6.powf(1.0 / 5.0),
            k8: sum8.powf(1.0 / 7.0),
            theta_max,
            i_peak,
            s_mean: if sum6 > 0.0 { sum_s / sum6 } else { 0.0 },
            l_straight,
            tip_turn,
        }
    }
}

/// A linear fit of `y = (t* - t) / alpha` over a window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BlowUpFit {
    /// Zero of the fitted line (units of `sqrt(L/a)`).
    pub t_star: f64,
    /// Exponent of `Kbar ~ (t* - t)^(-alpha)`.
    pub alpha: f64,
    /// The first pass's zero: the second pass smooths over `DERIVATIVE_SPAN_TO_TSTAR` of the
    /// distance to it, so it reads samples up to `0.8 t_to + 0.2 t_star_first` past the
    /// window's end `t_to` ([`SnapWatch::judge`]).
    pub t_star_first: f64,
}

/// What the snapping diagnostics measured (all `None` when no blow-up was resolved).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct SnapReport {
    /// Fit with `p = 6`.
    pub fit_p6: Option<BlowUpFit>,
    /// Fit with `p = 8`.
    pub fit_p8: Option<BlowUpFit>,
    /// `[t_from, t_to]` of the fit window.
    pub window: Option<[f64; 2]>,
    /// `Kbar_6` at both ends of the window.
    pub window_kbar: Option<[f64; 2]>,
    /// Time of the first maximum of `Kbar_6` in the blow-up.
    pub t_kpeak: Option<f64>,
    /// `Kbar_6` there.
    pub kbar_peak: Option<f64>,
    /// Time the curvature near the free end changed sign.
    pub t_reversal: Option<f64>,
    /// `[t* - t, -d ln Kbar / d ln(t* - t)]` pairs.
    pub alpha_local: Vec<[f64; 2]>,
    /// Exponent of `l ~ (t* - t)^beta` over the window.
    pub beta: Option<f64>,
}

/// Records the post-lift-off curvature history of one run; see the module docs.
#[derive(Debug, Clone)]
pub struct SnapDetector {
    ds: f64,
    n_free: usize,
    tip_nodes: usize,
    samples: Vec<Sample>,
    /// Scratch: `|theta_i|` of the last measured configuration, node `i` at `i - 1`.
    theta_abs: Vec<f64>,
    /// A report made elsewhere (the GPU kernel) and the last sample's largest turning angle.
    measured: Option<(SnapReport, f64)>,
    /// The end of the event, watched sample by sample.
    watch: SnapWatch,
    /// A chain with bending stiffness: its peak may stay resolved ([`SnapDetector::finish`]'s
    /// regularised peak). `false` unless set.
    regularised: bool,
}

/// Signed turning angle between the segments `a` and `b` (radians, counter-clockwise > 0).
#[inline]
pub fn turning_angle(a: Vec2, b: Vec2) -> f64 {
    (a.x * b.y - a.y * b.x).atan2(a.dot(&b))
}

/// Below this `|sin theta|` the turning angle comes from the arcsine series.
const SERIES_BELOW: f64 = 0.05;

/// [`turning_angle`] for two segments of length `sqrt(len2)` each (a chain's, to the
/// constraint residual): `theta = asin(s)` with `s = (a x b) / len2` by its series through
/// `s^9` where `|s| < 0.05` and the segments do not fold back (truncation below 3e-15
/// relative there, plus the length residual's ~1e-11), `atan2` elsewhere. Nearly every node of a
/// chain turns by far less than 0.05 rad, and the series is a few multiplications where
/// `atan2` is a library call.
#[inline]
pub fn turning_angle_chain(a: Vec2, b: Vec2, len2: f64) -> f64 {
    let c = a.x * b.y - a.y * b.x;
    let s = c / len2;
    if s.abs() < SERIES_BELOW && a.dot(&b) > 0.0 {
        let s2 = s * s;
        s * (1.0 + s2 * (1.0 / 6.0 + s2 * (3.0 / 40.0 + s2 * (5.0 / 112.0 + s2 * (35.0 / 1152.0)))))
    } else {
        c.atan2(a.dot(&b))
    }
}

impl SnapDetector {
    /// A detector for a chain of segment `ds` whose free side holds `segments_per_length`
    /// segments.
    pub fn new(ds: f64, segments_per_length: usize) -> Self {
        Self {
            ds,
            n_free: segments_per_length,
            tip_nodes: ((TIP_LENGTH / ds).round() as usize).max(2),
            samples: Vec::new(),
            theta_abs: vec![0.0; segments_per_length],
            measured: None,
            watch: SnapWatch::default(),
            regularised: false,
        }
    }

    /// The detector for a chain with bending (`regularised`): [`SnapDetector::finish`] then
    /// reports a resolved peak too.
    pub fn regularised(mut self, regularised: bool) -> Self {
        self.regularised = regularised;
        self
    }

    /// Whether the last recorded configuration turned by at least [`PEAK_FORMING_THETA`]
    /// between two segments: a curvature peak is forming.
    pub fn peak_forming(&self) -> bool {
        let last = match &self.measured {
            Some((_, theta)) => Some(*theta),
            None => self.samples.last().map(|s| s.theta_max),
        };
        last.is_some_and(|theta| theta >= PEAK_FORMING_THETA)
    }

    /// Takes the report of a history fitted elsewhere (the GPU kernel `snap_fit`, twin of
    /// [`SnapDetector::finish`]), whose last sample turned by `last_theta_max` at most:
    /// [`SnapDetector::finish`] returns it.
    pub fn set_measured(&mut self, report: SnapReport, last_theta_max: f64) {
        self.measured = Some((report, last_theta_max));
    }

    /// Forgets a report taken with [`SnapDetector::set_measured`] (the run goes on).
    pub fn clear_measured(&mut self) {
        self.measured = None;
    }

    /// The watch on the end of the event over the samples recorded here.
    pub fn watch(&self) -> &SnapWatch {
        &self.watch
    }

    /// Records measures taken by [`SnapDetector::measure`] at time `t`.
    pub fn record(&mut self, t: f64, mut s: Sample) {
        s.t = t;
        self.watch.observe(&s, self.tip_nodes);
        self.samples.push(s);
    }

    /// `|theta_i|` (radians) of the last measured configuration, node `i` at index `i - 1`.
    pub fn last_turning_angles(&self) -> &[f64] {
        &self.theta_abs
    }

    /// Measures the curvature of configuration `x` over the free side.
    pub fn measure(&mut self, x: &[Vec2]) -> Sample {
        self.measure_by(x.len(), |i| x[i])
    }

    /// [`SnapDetector::measure`] of the `nodes` positions that `x` gives (a lane group's run
    /// is read in its lane, not copied out).
    #[inline]
    pub fn measure_by(&mut self, nodes: usize, x: impl Fn(usize) -> Vec2) -> Sample {
        let n = self.n_free.min(nodes - 2);
        let ds = self.ds;
        // Node i in 1..=n joins segments i-1 and i; curvature kappa_i = theta_i / ds,
        // trapezoid weights over [0, 1] (node 0, the free end, carries no curvature).
        let (mut sum6, mut sum8, mut sum_s) = (0.0, 0.0, 0.0);
        let (mut theta_max, mut i_peak) = (0.0f64, 1usize);
        let mut tip_turn = 0.0;
        let mut prev = x(1) - x(0);
        self.theta_abs.resize(n, 0.0);
        let len2 = ds * ds;
        for i in 1..=n {
            let next = x(i + 1) - x(i);
            let th = turning_angle_chain(prev, next, len2);
            prev = next;
            let w = if i == n { 0.5 * ds } else { ds };
            let k2 = (th / ds) * (th / ds);
            let k6 = k2 * k2 * k2;
            sum6 += w * k6;
            sum8 += w * k6 * k2;
            sum_s += w * k6 * (i as f64 * ds);
            if th.abs() > theta_max {
                theta_max = th.abs();
                i_peak = i;
            }
            if i <= self.tip_nodes {
                tip_turn += th;
            }
            self.theta_abs[i - 1] = th.abs();
        }
        // Straight part: walk back from the peak to the first node turning less than the
        // fraction of the peak's angle.
        let mut j = i_peak;
        while j > 1 && self.theta_abs[j - 1] >= STRAIGHT_FRACTION * theta_max {
            j -= 1;
        }
        Sample::from_sums(
            [sum6, sum8, sum_s],
            theta_max,
            i_peak,
            j as f64 * ds,
            tip_turn,
        )
    }

    /// Fits and events from the recorded history; see the module docs.
    pub fn finish(&self) -> SnapReport {
        if let Some((report, _)) = &self.measured {
            return report.clone();
        }
        let s = &self.samples;
        let mut out = SnapReport::default();
        // With bending only the peak's first arrival at the free end counts: a later whip
        // that turns by THETA_RESOLVED is not the snap.
        let arrival = if self.regularised {
            self.peak_return().unwrap_or(s.len())
        } else {
            s.len()
        };
        let Some(i_end) = s[..arrival]
            .iter()
            .position(|x| x.theta_max >= THETA_RESOLVED)
        else {
            if self.regularised {
                return self.regularised_peak();
            }
            return out;
        };
        if i_end < 3 {
            return out;
        }
        let k_end = s[i_end].k6;
        let mut i_start = i_end;
        while i_start > 1 && s[i_start - 1].k6 >= k_end / WINDOW_K_RATIO {
            i_start -= 1;
        }
        if i_end - i_start < 4 {
            return out;
        }
        out.window = Some([s[i_start].t, s[i_end].t]);
        out.window_kbar = Some([s[i_start].k6, k_end]);
        out.fit_p6 = fit_blow_up(s, i_start, i_end, |x| x.k6);
        out.fit_p8 = fit_blow_up(s, i_start, i_end, |x| x.k8);

        // First maximum of the blow-up excursion above the window-end value.
        let mut i_max = i_end;
        let mut i = i_end;
        while i < s.len() && s[i].k6 >= k_end {
            if s[i].k6 > s[i_max].k6 {
                i_max = i;
            }
            i += 1;
        }
        if i_max > 0 && i_max + 1 < s.len() && i < s.len() {
            let (t, k) = peak_vertex(s, i_max);
            out.t_kpeak = Some(t);
            out.kbar_peak = Some(k);
        }

        out.t_reversal = self.reversal_from(i_end);

        if let Some(fit) = out.fit_p6 {
            out.alpha_local = local_exponents(s, i_end, fit.t_star);
            out.beta = fit_power(s, i_start, i_end, fit.t_star, |x| x.l_straight);
        }
        out
    }
}

impl SnapDetector {
    /// The tip's reversal searched from sample `i0`: the first time the tip's signed turning
    /// has the opposite sign to the one it had once the peak was inside the tip region.
    fn reversal_from(&self, i0: usize) -> Option<f64> {
        let s = &self.samples;
        let i_tip = (i0..s.len()).find(|&i| s[i].i_peak <= self.tip_nodes)?;
        let sign = s[i_tip].tip_turn.signum();
        (i_tip..s.len())
            .find(|&i| s[i].tip_turn * sign < 0.0)
            .map(|i| s[i].t)
    }

    /// The first sample whose curvature-weighted position `<sbar>` has come back by
    /// [`PEAK_RETURN`] from its running minimum: the end of the peak's first arrival at the free
    /// end (`None`: still approaching).
    fn peak_return(&self) -> Option<usize> {
        let mut s_min = f64::INFINITY;
        self.samples.iter().position(|x| {
            s_min = s_min.min(x.s_mean);
            x.s_mean > s_min + PEAK_RETURN
        })
    }

    /// The snap of a chain with bending whose curvature peak stays resolved (no sample of its
    /// arrival turns by [`THETA_RESOLVED`]): there is no blow-up to fit, and the snap is the peak's first
    /// arrival at the free end. The arrival ends at the first sample whose curvature-weighted
    /// position `<sbar>` has come back by [`PEAK_RETURN`] from its running minimum (the peak
    /// has left the tip); `t_kpeak` and `kbar_peak` are the largest `Kbar_6` up to there
    /// (refined by the parabola through its neighbours, as for the string), not a later whip of
    /// the free chain. Without such a return (the peak still approaching at the end) nothing is
    /// reported. The reversal is searched from the peak as for the string; the local exponents
    /// are read against `t_kpeak` up to the peak, from `t_kpeak - t` no smaller than
    /// [`PEAK_TAU_SAMPLES`] sample spacings (the derivative's smoothing over `0.2 (t* - t)` then
    /// spans at least one spacing on either side). The fits (`t*`, `alpha`, `beta`) and the
    /// window stay unset.
    fn regularised_peak(&self) -> SnapReport {
        let s = &self.samples;
        let mut out = SnapReport::default();
        let Some(i_back) = self.peak_return() else {
            return out;
        };
        let i_max = (0..i_back)
            .max_by(|&a, &b| s[a].k6.total_cmp(&s[b].k6))
            .unwrap_or(0);
        if i_max < 3 || i_max + 1 >= s.len() {
            return out;
        }
        let (t, k) = peak_vertex(s, i_max);
        out.t_kpeak = Some(t);
        out.kbar_peak = Some(k);
        out.t_reversal = self.reversal_from(i_max);
        let spacing = s[i_max].t - s[i_max - 1].t;
        let i_end = s[..i_max]
            .iter()
            .rposition(|x| t - x.t >= PEAK_TAU_SAMPLES * spacing)
            .unwrap_or(0);
        out.alpha_local = local_exponents(s, i_end, t);
        out
    }
}

/// Watches the curvature history as it is recorded for the end of the snap event, twin of the
/// searches of [`SnapDetector::finish`] (kernels/step.wgsl, `book_step`, keeps the same state in
/// `Book`). The event may end once every sample the fits read is in: the window end (the first
/// sample turning by [`THETA_RESOLVED`]) and two samples after it; the end of the `Kbar_6`
/// excursion above its window-end value (`t_kpeak`); the tip's reversal (`t_reversal`); and the
/// first pass's smoothing, [`DERIVATIVE_SPAN`] of the window past its end (bounded here by the
/// span from the first sample, which is longer). The run then checks the fit itself: the second
/// pass reads up to `0.8 t_end + 0.2 t*` of the window, so the run goes on at least to the
/// fitted `t*` ([`SnapWatch::judge`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SnapWatch {
    /// Samples seen.
    pub n: u64,
    /// Time of the first.
    pub t_first: f64,
    /// Index, time and `Kbar_6` of the window-end sample.
    pub end: Option<(u64, f64, f64)>,
    /// The excursion above the window-end value has ended.
    pub excursion_over: bool,
    /// Sign of the tip's turning once the peak is in the tip region.
    pub tip_sign: Option<f64>,
    /// The tip's turning has changed sign since.
    pub reversed: bool,
}

impl SnapWatch {
    /// Reads the next recorded sample of a run whose tip region has `tip_nodes` nodes.
    pub fn observe(&mut self, s: &Sample, tip_nodes: usize) {
        let i = self.n;
        self.n += 1;
        if i == 0 {
            self.t_first = s.t;
        }
        if self.end.is_none() && s.theta_max >= THETA_RESOLVED {
            self.end = Some((i, s.t, s.k6));
        }
        let Some((_, _, k_end)) = self.end else {
            return;
        };
        if s.k6 < k_end {
            self.excursion_over = true;
        }
        if self.tip_sign.is_none() && s.i_peak <= tip_nodes {
            self.tip_sign = Some(if s.tip_turn < 0.0 { -1.0 } else { 1.0 });
        }
        if let Some(sign) = self.tip_sign
            && s.tip_turn * sign < 0.0
        {
            self.reversed = true;
        }
    }

    /// Whether the fit-free searches are over at time `t`: the event may end here if the fit
    /// agrees ([`SnapWatch::judge`]).
    pub fn searches_over(&self, t: f64) -> bool {
        let Some((i_end, t_end, _)) = self.end else {
            return false;
        };
        i_end >= 3
            && self.n >= i_end + 3
            && self.excursion_over
            && self.reversed
            && t >= t_end + DERIVATIVE_SPAN * (t_end - self.t_first)
    }

    /// What the fit `report`, made on the history up to time `t`, says of the event's end:
    /// over once `t` is past the fitted `t*` (the local exponents read up to
    /// `0.8 t_to + 0.2 t*`) and past what the second passes of both fits read
    /// (`0.8 t_to + 0.2 t_star_first`, `t_to` the window's end); never without a `p = 6` fit,
    /// a peak or a reversal (the searches' twins in [`SnapWatch`] found them, so the fit's
    /// own searches missing one means a tie between the two: the run goes on to `t_end`).
    pub fn judge(t: f64, report: &SnapReport) -> SnapEnd {
        let (Some(f6), Some([_, t_to]), Some(_), Some(_)) = (
            report.fit_p6,
            report.window,
            report.t_kpeak,
            report.t_reversal,
        ) else {
            return SnapEnd::Never;
        };
        let reads = |f: &BlowUpFit| {
            f.t_star
                .max(t_to + DERIVATIVE_SPAN_TO_TSTAR * (f.t_star_first - t_to))
        };
        let until = report.fit_p8.iter().map(reads).fold(reads(&f6), f64::max);
        if t >= until {
            SnapEnd::Over
        } else {
            SnapEnd::NotBefore(until)
        }
    }
}

/// The end of the snap event, once the searches are over ([`SnapWatch::judge`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SnapEnd {
    /// The event is measured: the run may stop.
    Over,
    /// Not before this time (the fitted `t*`): ask again then.
    NotBefore(f64),
    /// No blow-up fitted: the run goes on to `t_end`.
    Never,
}

/// `d ln K / dt` at sample `i`: slope at `t_i` of the least-squares cubic through `ln K` over
/// the samples within `half_width` of `t_i` (at least two on each side). The curvature of the
/// free side carries step-scale noise from the arrivals of nodes at C before lift-off, which
/// a two-sample difference amplifies by `1/dt`; a cubic leaves the slope of a smooth `ln K`
/// with a relative error of order `(half_width / (t* - t))^4 / 10` for a power law.
fn dlnk_dt(s: &[Sample], i: usize, half_width: f64, k: impl Fn(&Sample) -> f64) -> f64 {
    let t = s[i].t;
    let mut lo = i.saturating_sub(2);
    while lo > 0 && t - s[lo - 1].t <= half_width {
        lo -= 1;
    }
    let mut hi = (i + 2).min(s.len() - 1);
    while hi + 1 < s.len() && s[hi + 1].t - t <= half_width {
        hi += 1;
    }
    let pts: Vec<(f64, f64)> = (lo..=hi).map(|j| (s[j].t - t, k(&s[j]).ln())).collect();
    cubic_slope_at_zero(&pts)
}

/// Slope at `x = 0` of the least-squares cubic through `pts` (`NaN` if under-determined).
pub fn cubic_slope_at_zero(pts: &[(f64, f64)]) -> f64 {
    if pts.len() < 4 {
        return f64::NAN;
    }
    // Scale x for conditioning.
    let scale = pts.iter().fold(0.0f64, |m, p| m.max(p.0.abs()));
    let mut ne = NormalEquations::new(4);
    for &(x, y) in pts {
        let u = x / scale;
        ne.add(&[1.0, u, u * u, u * u * u], y);
    }
    ne.solve().map_or(f64::NAN, |c| c[1] / scale)
}

/// Least-squares fit of `(d ln K/dt)^-1 = a + b t` over samples `i_start..=i_end`. A first
/// pass smooths the derivative over [`DERIVATIVE_SPAN`] of the window; the second over
/// [`DERIVATIVE_SPAN_TO_TSTAR`] of each sample's distance to the first pass's `t*`, so that
/// the smoothing shrinks with `t* - t` as the power law steepens.
fn fit_blow_up(
    s: &[Sample],
    i_start: usize,
    i_end: usize,
    k: impl Fn(&Sample) -> f64 + Copy,
) -> Option<BlowUpFit> {
    let width = s[i_end].t - s[i_start].t;
    let pass = |half_width: &dyn Fn(f64) -> f64| -> Option<BlowUpFit> {
        let pts: Vec<(f64, f64)> = (i_start..=i_end)
            .map(|i| (s[i].t, 1.0 / dlnk_dt(s, i, half_width(s[i].t), k)))
            .filter(|p| p.1.is_finite())
            .collect();
        let (a, b) = line_fit(&pts)?;
        (b < 0.0).then(|| BlowUpFit {
            t_star: -a / b,
            alpha: -1.0 / b,
            t_star_first: f64::NAN,
        })
    };
    // A zero before the window's end is no blow-up ahead of the data: no fit.
    let first = pass(&|_| DERIVATIVE_SPAN * width).filter(|f| f.t_star > s[i_end].t)?;
    pass(&|t| DERIVATIVE_SPAN_TO_TSTAR * (first.t_star - t))
        .filter(|f| f.t_star > s[i_end].t)
        .map(|f| BlowUpFit {
            t_star_first: first.t_star,
            ..f
        })
}

/// Vertex of the parabola through three points.
fn parabola_vertex(t: [f64; 3], k: [f64; 3]) -> (f64, f64) {
    let (d1, d2) = (t[1] - t[0], t[2] - t[1]);
    let (s1, s2) = ((k[1] - k[0]) / d1, (k[2] - k[1]) / d2);
    let c = (s2 - s1) / (t[2] - t[0]);
    if c >= 0.0 {
        return (t[1], k[1]);
    }
    // k = k1 + s (t - t1) + c (t - t1)(t - t_other); with the slope at t1.
    let slope1 = s1 + c * d1;
    let dt = (-slope1 / (2.0 * c)).clamp(-d1, d2);
    (t[1] + dt, k[1] + slope1 * dt + c * dt * dt)
}

/// The time and `Kbar_6` of the parabola through samples `i - 1`, `i`, `i + 1` (a maximum at
/// sample `i`, refined between the samples).
fn peak_vertex(s: &[Sample], i: usize) -> (f64, f64) {
    parabola_vertex(
        [s[i - 1].t, s[i].t, s[i + 1].t],
        [s[i - 1].k6, s[i].k6, s[i + 1].k6],
    )
}

/// Local exponents at `t* - t = tau_0 2^-k` for the recorded history up to `i_end`.
fn local_exponents(s: &[Sample], i_end: usize, t_star: f64) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    if i_end < 2 || s[1].t >= t_star {
        return out;
    }
    let tau_min = t_star - s[i_end].t;
    let mut tau = t_star - s[1].t;
    // Start on a power of two for a grid shared between runs.
    tau = 2f64.powf(tau.log2().floor());
    while tau >= tau_min && tau > 0.0 {
        let t = t_star - tau;
        let i = s
            .partition_point(|x| x.t < t)
            .clamp(1, i_end.min(s.len() - 2));
        let hw = DERIVATIVE_SPAN_TO_TSTAR * tau;
        out.push([tau, dlnk_dt(s, i, hw, |x| x.k6) * (t_star - s[i].t)]);
        tau *= 0.5;
    }
    out
}

/// Exponent of `q ~ (t* - t)^beta` over samples `i_start..=i_end`.
fn fit_power(
    s: &[Sample],
    i_start: usize,
    i_end: usize,
    t_star: f64,
    q: impl Fn(&Sample) -> f64,
) -> Option<f64> {
    let pts: Vec<(f64, f64)> = (i_start..=i_end)
        .filter(|&i| s[i].t < t_star && q(&s[i]) > 0.0)
        .map(|i| ((t_star - s[i].t).ln(), q(&s[i]).ln()))
        .collect();
    line_fit(&pts).map(|(_, b)| b)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic history `Kbar_p = c_p (t* - t)^(-alpha)`, `l = (t* - t)^beta`, with the
    /// largest turning angle reaching THETA_RESOLVED at `t* - tau_end`.
    fn synthetic(t_star: f64, alpha: f64, beta: f64, tau_end: f64, dt: f64) -> SnapDetector {
        let mut d = SnapDetector::new(1e-3, 1000);
        let mut t = 0.0;
        let k_end = tau_end.powf(-alpha);
        while t < t_star - 0.5 * tau_end {
            let tau = t_star - t;
            let k = tau.powf(-alpha);
            d.samples.push(Sample {
                t,
                k6: 3.0 * k,
                k8: 5.0 * k,
                theta_max: THETA_RESOLVED * k / k_end,
                i_peak: 500,
                s_mean: 0.5,
                l_straight: tau.powf(beta),
                tip_turn: 0.0,
            });
            t += dt;
        }
        d
    }

    /// A rod's history: `Kbar_6 = 3 ((t* - t)^2 + eps^2)^(-alpha/2)`, a peak of `3 eps^-alpha`
    /// at `t*` that stays resolved (turning angles below THETA_RESOLVED), the peak's position
    /// `<sbar>` reaching the free end at `t*` and coming back after it (four times as fast as it
    /// came), the tip reversing
    /// `0.002` after `t*`; then, from `t* + 0.1`, a whip that curves the chain more and does turn
    /// by THETA_RESOLVED.
    fn rod_history(t_star: f64, alpha: f64, eps: f64, t_last: f64) -> SnapDetector {
        let mut d = SnapDetector::new(1e-3, 1000).regularised(true);
        let dt = 1e-4;
        let mut t = 0.5;
        while t < t_last {
            let tau = t_star - t;
            let whip = t > t_star + 0.1;
            let k = if whip {
                10.0 * eps.powf(-alpha)
            } else {
                (tau * tau + eps * eps).powf(-0.5 * alpha)
            };
            d.samples.push(Sample {
                t,
                k6: 3.0 * k,
                k8: 5.0 * k,
                theta_max: if whip { THETA_RESOLVED } else { 0.05 },
                i_peak: if tau.abs() < 0.01 { 5 } else { 500 },
                s_mean: if tau > 0.0 { 0.5 * tau } else { -2.0 * tau },
                l_straight: 0.1,
                tip_turn: if t < t_star + 0.002 { 1.0 } else { -1.0 },
            });
            t += dt;
        }
        d
    }

    #[test]
    fn a_rods_resolved_peak_is_its_snap() {
        let (t_star, alpha, eps) = (1.4, 0.7, 1e-3);
        let r = rod_history(t_star, alpha, eps, 1.7).finish();
        // The peak's arrival ends where <sbar> is back by PEAK_RETURN (at t* + 0.05, before the
        // whip, which curves the chain more but is not the snap).
        let (tk, kp) = (r.t_kpeak.unwrap(), r.kbar_peak.unwrap());
        assert!((tk - t_star).abs() < 1e-4, "t_kpeak {tk}");
        assert!(
            (kp / (3.0 * eps.powf(-alpha)) - 1.0).abs() < 1e-2,
            "kbar_peak {kp}"
        );
        assert!(r.window.is_none() && r.fit_p6.is_none() && r.beta.is_none());
        let tr = r.t_reversal.unwrap();
        assert!((tr - (t_star + 0.002)).abs() < 2e-4, "t_reversal {tr}");
        // Far from the peak the local exponent is alpha (at tau = 1/8, (tau/eps)^2 = 1.6e4).
        let a = r.alpha_local.iter().find(|p| p[0] == 0.125).unwrap()[1];
        assert!((a / alpha - 1.0).abs() < 2e-3, "alpha_local {a}");
        // The string's detector has no resolved peak: it looks only for a blow-up, ending at
        // the whip's turning, and finds none before it.
        let mut string = rod_history(t_star, alpha, eps, 1.7);
        string.regularised = false;
        assert!(string.finish().t_kpeak.is_none());
        // A history that ends before the peak has come back reports nothing.
        let short = rod_history(t_star, alpha, eps, t_star + 0.02).finish();
        assert_eq!(short, SnapReport::default());
    }

    /// The smoothed derivative's relative error for a power law is about
    /// `(DERIVATIVE_SPAN_TO_TSTAR)^4 / 10 = 1.6e-4`, the same at every sample: it scales the
    /// fitted line, which moves `alpha` by as much and leaves its zero `t*` where it is.
    const SMOOTHING_BIAS: f64 = 2e-4;

    #[test]
    fn the_fit_recovers_a_power_law() {
        for (t_star, alpha, beta) in [(1.4, 0.75, 0.5), (2.0, 1.2, 1.0)] {
            let d = synthetic(t_star, alpha, beta, 0.01, 1e-4);
            let r = d.finish();
            for fit in [r.fit_p6.unwrap(), r.fit_p8.unwrap()] {
                assert!((fit.t_star - t_star).abs() < 1e-6 * t_star, "{fit:?}");
                assert!((fit.alpha / alpha - 1.0).abs() < SMOOTHING_BIAS, "{fit:?}");
            }
            // The window ends at the first sample past t* - 0.01 and starts WINDOW_K_RATIO
            // lower in Kbar, to within the sampling step.
            let w = r.window.unwrap();
            let tau_end = t_star - w[1];
            assert!(tau_end <= 0.01 && tau_end > 0.01 - 2e-4, "{w:?}");
            let tau_start = tau_end * WINDOW_K_RATIO.powf(1.0 / alpha);
            assert!(
                (t_star - w[0] - tau_start).abs() < 2e-4,
                "{w:?} vs {tau_start}"
            );
            assert!((r.beta.unwrap() - beta).abs() < 1e-3, "{:?}", r.beta);
            for [tau, a] in &r.alpha_local {
                assert!((a / alpha - 1.0).abs() < SMOOTHING_BIAS, "tau {tau}: {a}");
            }
            assert!(!r.alpha_local.is_empty());
        }
    }

    /// The event ends past the fitted t* and past what both fits' second passes read
    /// (`0.8 t_to + 0.2 t_star_first`), and never without a fit, a peak or a reversal.
    #[test]
    fn the_snap_ends_once_the_fits_have_their_samples() {
        let fit = |t_star, t_star_first| BlowUpFit {
            t_star,
            alpha: 0.7,
            t_star_first,
        };
        let mut r = SnapReport {
            fit_p6: Some(fit(1.40, 1.41)),
            fit_p8: Some(fit(1.40, 1.50)),
            window: Some([1.2, 1.38]),
            t_kpeak: Some(1.401),
            t_reversal: Some(1.399),
            ..SnapReport::default()
        };
        // p = 8's second pass reads up to 1.38 + 0.2 (1.50 - 1.38) = 1.404.
        let until = 1.38 + DERIVATIVE_SPAN_TO_TSTAR * (1.50 - 1.38);
        assert_eq!(SnapWatch::judge(1.402, &r), SnapEnd::NotBefore(until));
        assert_eq!(SnapWatch::judge(1.405, &r), SnapEnd::Over);
        r.fit_p8 = None;
        assert_eq!(SnapWatch::judge(1.399, &r), SnapEnd::NotBefore(1.40));
        assert_eq!(SnapWatch::judge(1.4, &r), SnapEnd::Over);
        r.t_reversal = None;
        assert_eq!(SnapWatch::judge(1.5, &r), SnapEnd::Never);
    }

    #[test]
    fn no_resolved_blow_up_means_no_fit() {
        let mut d = synthetic(1.4, 0.75, 0.5, 0.01, 1e-4);
        for s in d.samples.iter_mut() {
            s.theta_max = 0.5 * THETA_RESOLVED;
        }
        assert_eq!(d.finish(), SnapReport::default());
    }

    #[test]
    fn the_chain_turning_angle_equals_atan2() {
        let ds = 1e-3;
        for k in 0..2000 {
            // Angles from 1e-9 to 3 rad, both signs.
            let th =
                (if k % 2 == 0 { 1.0 } else { -1.0 }) * 10f64.powf(-9.0 + 9.5 * k as f64 / 2000.0);
            let a = Vec2::new(ds * 0.6, ds * 0.8);
            let (sn, cs) = th.sin_cos();
            let b = Vec2::new(a.x * cs - a.y * sn, a.x * sn + a.y * cs);
            let exact = turning_angle(a, b);
            let fast = turning_angle_chain(a, b, ds * ds);
            assert!(
                (fast - exact).abs() <= 1e-13 * exact.abs() + 1e-300,
                "theta {th}: {fast} vs {exact}"
            );
        }
    }
}
