//! What a run reports: its [`RunSummary`] with a [`Status`], and the one table of summary
//! fields ([`FIELDS`]: name, units, description, how it is stored) from which the JSON
//! summary, the HDF5 writers and their `units`/`description` attributes, the engine's
//! promises and the tests take their lists. [`record`] is the bookkeeping that decides them,
//! step by step, for the CPU loop and the GPU host alike.
//!
//! Adding a diagnostic is one entry in the `summary_fields!` list below (and the code that
//! measures it).

pub mod error;
pub mod record;

use serde::{Deserialize, Serialize};

/// How the run ended.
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
    /// (see [`record::min_segments_per_radius`]); the run was made, its numbers are not
    /// trusted.
    UnderResolved,
}

impl Status {
    /// Every status, in the order of the docs.
    pub const ALL: [Status; 6] = [
        Status::Completed,
        Status::Snapped,
        Status::SolverStalledAtPeak,
        Status::Compressed,
        Status::Unstable,
        Status::UnderResolved,
    ];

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

    /// Whether the run kept to the end what it measured (`completed` or `snapped`).
    pub fn is_good(&self) -> bool {
        matches!(self, Status::Completed | Status::Snapped)
    }
}

impl crate::json::NanNull for Status {
    fn read<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Status::deserialize(d)
    }
}

/// The physical regime a run showed, decided from what it measured (docs/model.md,
/// "Regimes"), whatever check ended it. Kept apart from the run's [`Health`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Regime {
    /// No lift-off by the end of the run.
    #[default]
    NoLiftOff,
    /// The tension went negative before lift-off: the pulled side goes slack.
    CompressedBeforeLiftOff,
    /// The tension went negative after lift-off and before any curvature blow-up.
    CompressedAfterLiftOff,
    /// A curvature peak and the tip's reversal (or a fitted blow-up), with or without a
    /// fitted exponent. A compression in the blow-up does not change it.
    Snapped,
    /// Lift-off, and no snap by the end of the run.
    LiftedOff,
}

impl Regime {
    /// Every regime, in the order of the docs.
    pub const ALL: [Regime; 5] = [
        Regime::CompressedBeforeLiftOff,
        Regime::CompressedAfterLiftOff,
        Regime::Snapped,
        Regime::LiftedOff,
        Regime::NoLiftOff,
    ];

    /// The name used in JSON and summaries.
    pub fn as_str(&self) -> &'static str {
        match self {
            Regime::NoLiftOff => "no_lift_off",
            Regime::CompressedBeforeLiftOff => "compressed_before_lift_off",
            Regime::CompressedAfterLiftOff => "compressed_after_lift_off",
            Regime::Snapped => "snapped",
            Regime::LiftedOff => "lifted_off",
        }
    }
}

/// How far a run's numbers can be trusted (docs/model.md, "Regimes"), apart from its
/// [`Regime`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Health {
    /// Resolved as the requested accuracy asks, and stable.
    #[default]
    Resolved,
    /// Too few segments across the pulley for the requested accuracy.
    UnderResolved,
    /// With `numerics.error_estimate`: the run at half the resolution showed another regime.
    Unconverged,
    /// The integration failed (a blow-up of the residual or the energy, or a solver stall
    /// away from a snap).
    Unstable,
}

impl Health {
    /// Every health, in the order of the docs.
    pub const ALL: [Health; 4] = [
        Health::Resolved,
        Health::UnderResolved,
        Health::Unconverged,
        Health::Unstable,
    ];

    /// The name used in JSON and summaries.
    pub fn as_str(&self) -> &'static str {
        match self {
            Health::Resolved => "resolved",
            Health::UnderResolved => "under_resolved",
            Health::Unconverged => "unconverged",
            Health::Unstable => "unstable",
        }
    }
}

impl crate::json::NanNull for Regime {
    fn read<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Regime::deserialize(d)
    }
}

impl crate::json::NanNull for Health {
    fn read<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Health::deserialize(d)
    }
}

/// How a summary field is stored in HDF5 (and checked).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Store {
    /// One number per run: a 1-D dataset over the runs of a sweep, `[1]` in a run file (NaN
    /// where missing).
    Column,
    /// A [`Store::Column`] also reshaped to the sweep's grid (`/grid/KEY`).
    Grid,
    /// A text per run: variable-length strings.
    Text,
    /// A pair per run (a window): `[n, 2]`.
    Pair,
    /// A variable number of pairs per run (`alpha_local`): `[k, 2]` in a run file, not in a
    /// sweep's `/runs`.
    Rows,
}

/// The value of one summary field of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value<'a> {
    /// A number, `None` where not measured.
    Num(Option<f64>),
    /// A text.
    Text(&'a str),
    /// A pair, `None` where not measured.
    Pair(Option<[f64; 2]>),
    /// Rows of pairs.
    Rows(&'a [[f64; 2]]),
}

impl Value<'_> {
    /// The number, NaN where missing (`None` for a field that is not a number).
    pub fn number(&self) -> Option<f64> {
        match self {
            Value::Num(v) => Some(v.unwrap_or(f64::NAN)),
            _ => None,
        }
    }
}

/// A type a summary field may have.
pub trait FieldValue {
    /// Its [`Value`].
    fn value(&self) -> Value<'_>;
}

impl FieldValue for f64 {
    fn value(&self) -> Value<'_> {
        Value::Num(Some(*self))
    }
}
impl FieldValue for Option<f64> {
    fn value(&self) -> Value<'_> {
        Value::Num(*self)
    }
}
impl FieldValue for u32 {
    fn value(&self) -> Value<'_> {
        Value::Num(Some(*self as f64))
    }
}
impl FieldValue for u64 {
    fn value(&self) -> Value<'_> {
        Value::Num(Some(*self as f64))
    }
}
impl FieldValue for usize {
    fn value(&self) -> Value<'_> {
        Value::Num(Some(*self as f64))
    }
}
impl FieldValue for String {
    fn value(&self) -> Value<'_> {
        Value::Text(self)
    }
}
impl FieldValue for Status {
    fn value(&self) -> Value<'_> {
        Value::Text(self.as_str())
    }
}
impl FieldValue for Regime {
    fn value(&self) -> Value<'_> {
        Value::Text(self.as_str())
    }
}
impl FieldValue for Health {
    fn value(&self) -> Value<'_> {
        Value::Text(self.as_str())
    }
}
impl FieldValue for Option<[f64; 2]> {
    fn value(&self) -> Value<'_> {
        Value::Pair(*self)
    }
}
impl FieldValue for Vec<[f64; 2]> {
    fn value(&self) -> Value<'_> {
        Value::Rows(self)
    }
}

/// One summary field: its name (in JSON, HDF5 and scene files), units, description and how it
/// is stored, and how to read it from a summary.
#[derive(Clone, Copy)]
pub struct Field {
    /// The name.
    pub name: &'static str,
    /// Units (`""` for texts; `1` for dimensionless numbers).
    pub units: &'static str,
    /// What it is.
    pub description: &'static str,
    /// How it is stored.
    pub store: Store,
    /// Its value in a summary.
    pub get: for<'a> fn(&'a RunSummary) -> Value<'a>,
}

impl std::fmt::Debug for Field {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Field")
            .field("name", &self.name)
            .field("units", &self.units)
            .field("store", &self.store)
            .finish_non_exhaustive()
    }
}

/// Time unit of the summary's times.
const TIME: &str = "sqrt(L/a)";

/// Defines [`RunSummary`] and [`FIELDS`] from one list: `name: type = (units, description,
/// store)`, in the order of the struct, the JSON object and the HDF5 datasets.
macro_rules! summary_fields {
    ($($name:ident: $ty:ty = ($units:expr, $desc:literal, $store:ident),)+) => {
        /// The measured results of one run. Times in units of `sqrt(L/a)`, lengths of `L`,
        /// forces of `rho a L`. `None` (JSON `null`, HDF5 NaN) where a value was not measured.
        /// The fields, their units and how they are stored: [`FIELDS`].
        #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
        pub struct RunSummary {
            $(
                #[doc = concat!($desc, ".")]
                #[serde(deserialize_with = "crate::json::nan_null")]
                pub $name: $ty,
            )+
        }

        /// Every summary field, in the order of [`RunSummary`].
        pub const FIELDS: &[Field] = &[$(Field {
            name: stringify!($name),
            units: $units,
            description: $desc,
            store: Store::$store,
            get: |s: &RunSummary| s.$name.value(),
        },)+];
    };
}

summary_fields! {
    pi2: f64 = ("1", "pulley radius over free-side length, R/L", Column),
    pi3: f64 = ("1", "gravity over pull acceleration, g/a", Column),
    mass_ratio: f64 = (
        "1", "chain mass per L over the falling mass, pi1 = rho L/M (0: the end moved at a)", Column),
    bending: f64 = (
        "1", "bending stiffness over rho a L^3, B/(rho a L^3) (0: the ideal string)", Column),
    friction: f64 = ("1", "Coulomb friction coefficient of the pulley, mu (0: frictionless)", Column),
    pulled_length: f64 = ("L", "pulled-side length at rest, as discretised", Column),
    segments_per_length: u32 = ("1/L", "segments per L (resolution)", Column),
    segments: usize = ("1", "segments of the whole chain", Column),
    segments_per_radius: f64 = ("1", "segments across the pulley radius, R/ds", Column),
    status: Status = ("", "how the run ended", Text),
    status_reason: String = ("", "why the run ended so", Text),
    status_time: Option<f64> = (
        TIME, "time of the event that set the status (NaN: completed)", Column),
    regime: Regime = ("", "the physical regime the run showed (docs/model.md, Regimes)", Text),
    health: Health = ("", "how far the run's numbers can be trusted", Text),
    t_compress: Option<f64> = (
        TIME, "first time the tension went negative (NaN: never)", Grid),
    t_end: f64 = (TIME, "requested end time", Column),
    t_final: f64 = (TIME, "time reached", Column),
    steps: u64 = ("1", "time steps taken", Column),
    wall_s: f64 = (
        "s",
        "wall-clock time of the integration (in a lane group, with its other runs)",
        Column
    ),
    dt_min: f64 = (TIME, "smallest time step", Column),
    dt_max: f64 = (TIME, "largest time step", Column),
    newton_iters_max: usize = ("1", "largest Newton iteration count of one step", Column),
    newton_iters_mean: f64 = ("1", "mean Newton iterations per step", Column),
    t_lo: Option<f64> = (TIME, "measured lift-off time", Grid),
    t_lo_theory: f64 = (
        TIME,
        "exact lift-off time sqrt(2 (1 + pi3) / (3 + pi3)); with a falling mass, of chain and mass; with friction, its own (NaN: the friction holds the chain)",
        Column
    ),
    t_lo_rel_err: Option<f64> = ("1", "t_lo / t_lo_theory - 1", Grid),
    t_lo_err: Option<f64> = (
        TIME, "error bar of t_lo from the run at half the resolution (error_estimate)", Grid),
    s_c_lo: Option<f64> = ("L", "hanging length at lift-off", Grid),
    s_c_lo_err: Option<f64> = ("L", "error bar of s_c_lo (error_estimate)", Column),
    s_c_lo_theory: f64 = (
        "L", "exact hanging length at lift-off 2 / (3 + pi3); with a falling mass or friction, its own", Column),
    s_c_lo_rel_err: Option<f64> = ("1", "s_c_lo / s_c_lo_theory - 1", Column),
    t_lo_window: Option<[f64; 2]> = (TIME, "time window of the P_C(t) fit giving t_lo", Pair),
    max_length_residual: f64 = ("1", "largest | |dx|^2 - ds^2 | / (2 ds^2) of the run (| |dx| - ds | / ds to round-off)", Column),
    min_tension: f64 = (
        "rho a L", "smallest tension of the run, a compression's included", Grid),
    max_tension: f64 = ("rho a L", "largest tension over the valid part of the run", Grid),
    energy_balance: Option<f64> = (
        "1", "(E - E0 - W_in - W_fric) / W_in at the end (W_fric: the friction's work, <= 0)", Column),
    friction_loss: Option<f64> = (
        "1", "-W_fric / W_in: the share of the pull's work the pulley's friction took (NaN: frictionless)", Column),
    t_star: Option<f64> = (TIME, "snapping time from the fit of (d ln Kbar_6/dt)^-1", Grid),
    alpha: Option<f64> = (
        "1", "exponent of Kbar_6 ~ (t* - t)^-alpha from the same fit", Grid),
    t_star_err: Option<f64> = (TIME, "error bar of t_star (error_estimate)", Grid),
    alpha_err: Option<f64> = ("1", "error bar of alpha (error_estimate)", Grid),
    alpha_window: Option<[f64; 2]> = (TIME, "fit window [t_from, t_to]", Pair),
    alpha_window_kbar: Option<[f64; 2]> = ("1", "Kbar_6 at both ends of the fit window", Pair),
    t_star_p8: Option<f64> = (TIME, "snapping time from Kbar_8", Column),
    alpha_p8: Option<f64> = ("1", "exponent from Kbar_8", Column),
    t_kpeak: Option<f64> = (TIME, "time of the first maximum of Kbar_6 in the blow-up", Grid),
    kbar_peak: Option<f64> = ("1", "Kbar_6 at that maximum", Column),
    t_kpeak_err: Option<f64> = (TIME, "error bar of t_kpeak (error_estimate)", Column),
    t_reversal: Option<f64> = (
        TIME, "time the curvature near the free end changed sign", Grid),
    alpha_tau: Option<f64> = (
        "1", "local exponent at t* - t = 1/8 (from alpha_local; t* = t_kpeak for a rod's resolved peak)", Column),
    alpha_local: Vec<[f64; 2]> = (
        "sqrt(L/a), 1", "rows [t* - t, -d ln Kbar_6 / d ln(t* - t)]", Rows),
    alpha_local_err: Vec<[f64; 2]> = (
        "sqrt(L/a), 1", "rows [t* - t, error bar of the local exponent] (error_estimate)", Rows),
    beta: Option<f64> = (
        "1", "exponent of l ~ (t* - t)^beta, l the straight free-end length", Grid),
    beta_err: Option<f64> = ("1", "error bar of beta (error_estimate)", Column),
}

/// The field named `name`.
pub fn field(name: &str) -> Option<&'static Field> {
    FIELDS.iter().find(|f| f.name == name)
}

impl RunSummary {
    /// Nodes times steps: the run's work, as the benchmarks count it.
    pub fn node_steps(&self) -> f64 {
        (self.segments + 1) as f64 * self.steps as f64
    }

    /// The summary as one JSON object, the fields in the order of [`FIELDS`] (`null` where not
    /// measured).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a summary serialises")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_keys_are_the_field_table() {
        let text = RunSummary::default().to_json();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
        let mut names: Vec<&str> = FIELDS.iter().map(|f| f.name).collect();
        // The same keys in the same order (the map sorts them: the order from the text).
        let at = |k: &str| text.find(&format!("\"{k}\":")).unwrap();
        assert!(names.windows(2).all(|w| at(w[0]) < at(w[1])), "{text}");
        keys.sort_unstable();
        names.sort_unstable();
        assert_eq!(keys, names);
    }

    #[test]
    fn every_field_has_units_and_a_description() {
        for f in FIELDS {
            assert!(!f.description.is_empty(), "{}", f.name);
            assert_eq!(f.units.is_empty(), f.store == Store::Text, "{}", f.name);
        }
    }

    #[test]
    fn values_follow_the_store() {
        let s = RunSummary {
            t_lo: Some(0.8),
            alpha_local: vec![[0.1, 0.8]],
            ..RunSummary::default()
        };
        for f in FIELDS {
            let v = (f.get)(&s);
            let ok = matches!(
                (f.store, v),
                (Store::Column | Store::Grid, Value::Num(_))
                    | (Store::Text, Value::Text(_))
                    | (Store::Pair, Value::Pair(_))
                    | (Store::Rows, Value::Rows(_))
            );
            assert!(ok, "{}: {v:?} stored as {:?}", f.name, f.store);
        }
        assert_eq!(
            field("t_lo").map(|f| (f.get)(&s)),
            Some(Value::Num(Some(0.8)))
        );
        assert_eq!(
            field("status").map(|f| (f.get)(&s)),
            Some(Value::Text("completed"))
        );
    }
}
