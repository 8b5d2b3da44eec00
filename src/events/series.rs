//! Time series, shape snapshots and collapse profiles, recorded only when a scene asks for
//! them (`[output] series = [...]`). The run builds a [`SeriesRecorder`] only then: a scene
//! that asks for none pays nothing.

use crate::cpu::step::Stepper;
use crate::events::arch::arch;
use crate::events::snap::{Sample, SnapDetector, THETA_RESOLVED};
use crate::json::nan_null;
use crate::scene::{Output, Series};

/// The scalar time series (every series but the shape snapshots and collapse profiles), in
/// the order of [`Series::ALL`].
pub fn scalar_series() -> impl Iterator<Item = Series> {
    Series::ALL
        .into_iter()
        .filter(|s| !matches!(s, Series::Shape | Series::Collapse))
}

/// Fractions of [`THETA_RESOLVED`] at which a collapse profile is taken: the last resolved
/// approach to `t*`, where `kappabar / Kbar` against `stilde` should fall on one curve.
pub const COLLAPSE_AT: [f64; 3] = [0.25, 0.5, 1.0];

/// One collapse profile over the free side's nodes `1..=n`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CollapseProfile {
    /// Time of the profile.
    pub t: f64,
    /// `Kbar_6` then.
    #[serde(deserialize_with = "nan_null")]
    pub kbar: f64,
    /// `<sbar>` then.
    #[serde(deserialize_with = "nan_null")]
    pub s_mean: f64,
    /// `stilde = (sbar - <sbar>) Kbar` per node.
    #[serde(deserialize_with = "nan_null")]
    pub stilde: Vec<f64>,
    /// `kappabar / Kbar` per node.
    #[serde(deserialize_with = "nan_null")]
    pub kappa_over_kbar: Vec<f64>,
}

/// What was recorded.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Recorded {
    /// Sample times of the scalar series.
    pub t: Vec<f64>,
    /// `(series, values)` for each requested scalar series (NaN where a value does not exist:
    /// the arch's before it forms).
    #[serde(deserialize_with = "nan_null")]
    pub scalars: Vec<(Series, Vec<f64>)>,
    /// Snapshot times.
    pub shape_t: Vec<f64>,
    /// Node positions per snapshot, `[x0, y0, x1, y1, ...]`.
    #[serde(deserialize_with = "nan_null")]
    pub shape_x: Vec<Vec<f64>>,
    /// Collapse profiles near `t*`.
    pub collapse: Vec<CollapseProfile>,
}

impl Recorded {
    /// Nothing recorded yet of what `output` asks for.
    pub fn empty(output: &Output) -> Self {
        Recorded {
            scalars: scalar_series()
                .filter(|&s| output.wants(s))
                .map(|s| (s, Vec::new()))
                .collect(),
            ..Recorded::default()
        }
    }
}

impl CollapseProfile {
    /// The profile at `t` of a configuration with curvature measures `c` and turning angles
    /// `|theta_i|` (radians) of the free side's nodes `1..=theta.len()`, segments of `ds`.
    pub fn new(t: f64, c: &Sample, theta: &[f64], ds: f64) -> Self {
        CollapseProfile {
            t,
            kbar: c.k6,
            s_mean: c.s_mean,
            stilde: (1..=theta.len())
                .map(|i| (i as f64 * ds - c.s_mean) * c.k6)
                .collect(),
            kappa_over_kbar: theta.iter().map(|th| th / ds / c.k6).collect(),
        }
    }
}

/// Records what a scene asked for; see the module docs.
#[derive(Debug, Clone)]
pub struct SeriesRecorder {
    output: Output,
    next_sample: f64,
    next_shape: f64,
    next_collapse: usize,
    /// The previous scalar sample's time and the pulled end's downward speed then.
    drive_last: Option<(f64, f64)>,
    data: Recorded,
}

impl SeriesRecorder {
    /// A recorder for `output`, or `None` when it asks for nothing.
    pub fn new(output: Output) -> Option<Self> {
        output.any().then(|| Self {
            output,
            next_sample: 0.0,
            next_shape: 0.0,
            next_collapse: 0,
            drive_last: None,
            data: Recorded::empty(&output),
        })
    }

    /// Whether the recorder needs the curvature measures of this observation.
    pub fn needs_curvature(&self) -> bool {
        self.output.wants(Series::Kbar)
            || self.output.wants(Series::SMean)
            || self.output.wants(Series::VHang)
            || self.output.wants(Series::Collapse)
    }

    /// Whether the recorder reads the constraint forces of the observation
    /// ([`Stepper::forces_wanted`]).
    pub fn needs_forces(&self) -> bool {
        self.output.wants(Series::TensionMax)
    }

    /// Records the observation of `st` (at `st.t_obs`); `curv` are its curvature measures
    /// (from `detector`, whose last turning angles belong to it) when
    /// [`SeriesRecorder::needs_curvature`] or the run measured them anyway.
    pub fn observe(
        &mut self,
        st: &Stepper,
        curv: Option<&Sample>,
        detector: &SnapDetector,
        lifted: bool,
    ) {
        let t = st.t_obs;
        if self.output.wants(Series::Shape) && t >= self.next_shape {
            self.data.shape_t.push(t);
            self.data
                .shape_x
                .push(st.x_obs.iter().flat_map(|p| [p.x, p.y]).collect());
            self.next_shape = t + self.output.shape_interval;
        }
        if let (true, true, Some(c)) = (self.output.wants(Series::Collapse), lifted, curv)
            && self.next_collapse < COLLAPSE_AT.len()
            && c.theta_max >= COLLAPSE_AT[self.next_collapse] * THETA_RESOLVED
        {
            let theta = detector.last_turning_angles();
            self.data
                .collapse
                .push(CollapseProfile::new(t, c, theta, st.ds));
            self.next_collapse += 1;
        }
        if self.data.scalars.is_empty() || t < self.next_sample {
            return;
        }
        self.next_sample = t + self.output.interval;
        self.data.t.push(t);
        // The pulled end's mean downward acceleration since the previous sample, from its
        // velocities (NaN at the first): what the drive did, the impacts of the arrivals
        // included, which the constraint forces of one state miss (docs/output.md).
        let v_down = -st.v_obs[st.n_segments()].y;
        let drive = self.drive_last.replace((t, v_down));
        let nan = f64::NAN;
        let a = if self.output.wants(Series::DeltaS)
            || self.output.wants(Series::ThetaStar)
            || self.output.wants(Series::DeltaL)
        {
            arch(&st.x_obs, &st.contact_obs, st.ds, st.radius)
        } else {
            None
        };
        for (series, values) in self.data.scalars.iter_mut() {
            let v = match series {
                Series::Kbar => curv.map_or(nan, |c| c.k6),
                Series::SMean => curv.map_or(nan, |c| c.s_mean),
                Series::VHang => curv.map_or(nan, |c| {
                    // Mean speed of the nodes of the straight free-end part.
                    let j = ((c.l_straight / st.ds).round() as usize).clamp(1, st.n_segments());
                    st.v_obs[..j].iter().map(|v| v.norm()).sum::<f64>() / j as f64
                }),
                Series::VFreeEnd => st.v_obs[0].norm(),
                Series::DeltaS => a.map_or(nan, |a| a.delta_s),
                Series::ThetaStar => a.map_or(nan, |a| a.theta_star),
                Series::DeltaL => a.map_or(nan, |a| a.delta_l),
                Series::TensionMax => st.tension_range_obs.1,
                Series::DriveAccel => drive.map_or(nan, |(t0, v0)| (v_down - v0) / (t - t0)),
                Series::Shape | Series::Collapse => unreachable!("not scalar series"),
            };
            values.push(v);
        }
    }

    /// What was recorded.
    pub fn finish(self) -> Recorded {
        self.data
    }
}
