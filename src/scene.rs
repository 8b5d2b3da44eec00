//! Scene files (TOML) and `--set key=value` overrides, validated into a [`Scene`].
//!
//! ```toml
//! [chain]
//! pi2 = 0.15915494309189535   # R / L, > 0
//! pi3 = 0.0                   # g / a, >= 0
//! pulled_length = 1.0         # pulled-side length / L (default 1)
//!
//! [numerics]
//! segments_per_length = 400   # segments per L
//! scheme = "shake"            # "shake" (second order, default) or "fast_projection"
//! cfl = 0.5                   # c dt / ds with c = sqrt(max T / rho) (default DEFAULT_CFL)
//! # dt = 2e-4                 # or a fixed step (units of sqrt(L/a)): exactly one of cfl, dt
//! t_end = 1.2                 # in units of sqrt(L/a)
//! t_lo_rtol = 1e-2            # requested relative accuracy of t_LO (default 1e-2)
//! stop = "events"             # end once every requested event is measured, or "t_end"
//!
//! [output]
//! events = ["lift_off", "snap"]   # the events measured (default both)
//! ```
//!
//! Every error names where the value came from (file and line, or the `--set` flag), the
//! key and the allowed range. Unknown keys are errors.

use serde::Deserialize;
use std::fmt;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// Default CFL number `c dt / ds`. In the stability study of the issue-2 note (reference
/// scene to `tbar = 1.75`, 200 to 1600 segments per L) 0.5 and 0.6 ran through, 0.7 stalled
/// after lift-off from 800 segments per L on; 0.5 leaves margin for the tension growth.
pub const DEFAULT_CFL: f64 = 0.5;
/// Default end time (units of `sqrt(L/a)`): past the snap of the reference scenes.
pub const DEFAULT_T_END: f64 = 2.0;
/// Default resolution (segments per `L`).
pub const DEFAULT_SEGMENTS_PER_LENGTH: u32 = 200;
/// Most nodes one run may have (memory and step cost bound: about 1 KB per node).
pub const MAX_NODES: u64 = 2_000_000;

/// A validated, dimensionless scene (`L = a = rho = 1`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Scene {
    /// Pulley radius over chain half-length, `R / L`.
    pub pi2: f64,
    /// Gravity over pull acceleration, `g / a`.
    pub pi3: f64,
    /// Pulled-side hanging length at rest (units of `L`).
    pub pulled_length: f64,
    /// Segments per `L`.
    pub segments_per_length: u32,
    /// CFL number `c dt / ds`, `c = sqrt(max T / rho)` (the step follows the tension; unused
    /// with a fixed `dt`).
    pub cfl: f64,
    /// A fixed step (units of `sqrt(L/a)`), instead of the CFL rule (`numerics.dt`).
    pub dt: Option<f64>,
    /// The time-stepping scheme (`numerics.scheme`).
    pub scheme: Scheme,
    /// End time (units of `sqrt(L/a)`).
    pub t_end: f64,
    /// Requested relative accuracy of the lift-off time; a run whose pulley has too few
    /// segments across its radius for it ends `under_resolved`
    /// ([`crate::run::min_segments_per_radius`]).
    pub t_lo_rtol: f64,
    /// What the run records beyond its summary (`[output]`).
    pub output: Output,
    /// The events the run measures (`output.events`).
    pub events: Events,
    /// When the run ends (`numerics.stop`).
    pub stop: Stop,
}

/// The events a scene asks to measure (`output.events`). Lift-off is watched in every run
/// (the snapping history starts there); the snap's curvature history is recorded only where
/// the snap is asked for or a series needs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Events {
    /// `"lift_off"`: `t_lo`, `s_c_lo` and their window.
    pub lift_off: bool,
    /// `"snap"`: `t_star`, `alpha`, `t_kpeak`, `t_reversal`, the local exponents, `beta`.
    /// Without it no snap history is recorded (a series may still measure the curvature).
    pub snap: bool,
}

impl Events {
    /// Both events (the default).
    pub const ALL: Events = Events {
        lift_off: true,
        snap: true,
    };

    /// The names of the requested events, as in scene files.
    pub fn names(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        if self.lift_off {
            v.push("lift_off");
        }
        if self.snap {
            v.push("snap");
        }
        v
    }
}

/// The time-stepping scheme (`numerics.scheme`). Both share the constraint solve, the contact
/// active set and every diagnostic; only the step differs (src/cpu/step.rs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// `"shake"` (the default): RATTLE, velocity Verlet with SHAKE positions, second order.
    Shake,
    /// `"fast_projection"`: a symplectic-Euler free step, then a Newton-like projection onto
    /// the length and active contact constraints with the gradients at the current iterate,
    /// velocity `(x_new - x_old) / dt`; first order (Goldenthal et al. 2007).
    FastProjection,
}

impl Scheme {
    /// Every scheme, the default first.
    pub const ALL: [Scheme; 2] = [Scheme::Shake, Scheme::FastProjection];

    /// The name in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Shake => "shake",
            Scheme::FastProjection => "fast_projection",
        }
    }

    /// The scheme of that name.
    pub fn named(name: &str) -> Option<Scheme> {
        Scheme::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// When a run ends (`numerics.stop`), unless it fails first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stop {
    /// `"events"` (the default): once every requested event is measured, or at `t_end`.
    Events,
    /// `"t_end"`: at `t_end` whatever was measured.
    TEnd,
}

/// A time series (or profile set) a scene may ask for in `[output] series = [...]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Series {
    /// `Kbar_6(t)`, the curvature norm.
    Kbar,
    /// `<sbar>(t)`, the curvature-weighted position of the peak.
    SMean,
    /// Speed of the straight free-side part (region I).
    VHang,
    /// Speed of the free end.
    VFreeEnd,
    /// Length of chain off the pulley between C and C*.
    DeltaS,
    /// Angle between C and C* at the centre.
    ThetaStar,
    /// Excess length `Delta s - R theta*`.
    DeltaL,
    /// Largest tension.
    TensionMax,
    /// Node positions at every `shape_interval`.
    Shape,
    /// `kappabar / Kbar` against `stilde = (sbar - <sbar>) Kbar` near `t*`.
    Collapse,
}

impl Series {
    /// Every series, in the order of the docs.
    pub const ALL: [Series; 10] = [
        Series::Kbar,
        Series::SMean,
        Series::VHang,
        Series::VFreeEnd,
        Series::DeltaS,
        Series::ThetaStar,
        Series::DeltaL,
        Series::TensionMax,
        Series::Shape,
        Series::Collapse,
    ];

    /// The name used in scene files and HDF5.
    pub fn name(self) -> &'static str {
        match self {
            Series::Kbar => "kbar",
            Series::SMean => "s_mean",
            Series::VHang => "v_hang",
            Series::VFreeEnd => "v_free_end",
            Series::DeltaS => "delta_s",
            Series::ThetaStar => "theta_star",
            Series::DeltaL => "delta_l",
            Series::TensionMax => "tension_max",
            Series::Shape => "shape",
            Series::Collapse => "collapse",
        }
    }
}

/// What a run records beyond its summary. A scene that asks for nothing pays nothing.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Output {
    /// Bit `k` set: `Series::ALL[k]` requested.
    series: u16,
    /// Time between two samples of the time series (units of `sqrt(L/a)`); 0: every step.
    pub interval: f64,
    /// Time between two shape snapshots (units of `sqrt(L/a)`).
    pub shape_interval: f64,
}

/// Default time between shape snapshots.
pub const DEFAULT_SHAPE_INTERVAL: f64 = 0.05;

impl Output {
    /// Whether `s` was requested.
    pub fn wants(&self, s: Series) -> bool {
        let k = Series::ALL.iter().position(|&x| x == s).expect("listed");
        self.series & (1 << k) != 0
    }

    /// The requested series as bits: bit `k` for `Series::ALL[k]`.
    pub fn mask(&self) -> u16 {
        self.series
    }

    /// Whether any series was requested.
    pub fn any(&self) -> bool {
        self.series != 0
    }

    /// Requests `s`.
    pub fn request(&mut self, s: Series) {
        let k = Series::ALL.iter().position(|&x| x == s).expect("listed");
        self.series |= 1 << k;
    }

    /// The requested series, in the order of [`Series::ALL`].
    pub fn requested(&self) -> Vec<Series> {
        Series::ALL.into_iter().filter(|&s| self.wants(s)).collect()
    }
}

/// Where a value came from.
#[derive(Debug, Clone, PartialEq)]
pub enum Origin {
    /// A scene file, at a 1-based line.
    File {
        /// The scene file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
    },
    /// A command-line override `--set key=value`.
    Flag(String),
    /// The built-in default.
    Default,
}

impl Origin {
    /// The line of byte `offset` of `text`, the contents of the file `path`.
    pub fn at(path: &Path, text: &str, offset: usize) -> Origin {
        Origin::File {
            path: path.to_path_buf(),
            line: line_of(text, offset),
        }
    }
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Origin::File { path, line } => write!(f, "{}:{line}", path.display()),
            Origin::Flag(text) => write!(f, "--set {text}"),
            Origin::Default => write!(f, "default"),
        }
    }
}

/// What is wrong with a scene.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("{path}: cannot read: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        message: String,
    },
    /// Not TOML, an unknown key, or a value of the wrong type.
    #[error("{origin}: {message}")]
    Syntax {
        /// File and line, or flag.
        origin: Origin,
        /// The parser's message.
        message: String,
    },
    /// A `--set` argument without `=` or with a key not of the form `section.key`.
    #[error("--set {text}: expected section.key=value, e.g. --set chain.pi2=0.5")]
    BadOverride {
        /// The argument.
        text: String,
    },
    /// A series name that does not exist.
    #[error("{origin}: output.series has no series {name:?}: allowed {allowed}")]
    UnknownSeries {
        /// File and line, or flag.
        origin: Origin,
        /// The name given.
        name: String,
        /// The names allowed.
        allowed: String,
    },
    /// A name a key does not allow (`output.events`, `numerics.stop`).
    #[error("{origin}: {key} has no value {name:?}: allowed {allowed}")]
    UnknownName {
        /// File and line, or flag.
        origin: Origin,
        /// `section.key`.
        key: &'static str,
        /// The name given.
        name: String,
        /// The names allowed.
        allowed: String,
    },
    /// Keys that exclude each other.
    #[error("{origin}: {message}")]
    Conflict {
        /// File and line, or flag, of the later key.
        origin: Origin,
        /// What conflicts, and what to do.
        message: String,
    },
    /// A value outside its allowed range.
    #[error("{origin}: {key} = {value} is out of range: allowed {allowed}")]
    OutOfRange {
        /// File and line, or flag.
        origin: Origin,
        /// `section.key`.
        key: &'static str,
        /// The value given.
        value: String,
        /// The allowed range, e.g. `(0, 10]`.
        allowed: String,
    },
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    chain: Option<RawChain>,
    numerics: Option<RawNumerics>,
    output: Option<RawOutput>,
    /// A sweep file is a scene file with a `[sweep]` section (read by [`crate::sweep`]).
    #[allow(dead_code)]
    sweep: Option<toml::Value>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOutput {
    series: Option<Vec<Spanned<String>>>,
    events: Option<Spanned<Vec<Spanned<String>>>>,
    interval: Option<Spanned<f64>>,
    shape_interval: Option<Spanned<f64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawChain {
    pi2: Option<Spanned<f64>>,
    pi3: Option<Spanned<f64>>,
    pulled_length: Option<Spanned<f64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNumerics {
    segments_per_length: Option<Spanned<i64>>,
    cfl: Option<Spanned<f64>>,
    t_end: Option<Spanned<f64>>,
    t_lo_rtol: Option<Spanned<f64>>,
    stop: Option<Spanned<String>>,
    dt: Option<Spanned<f64>>,
    scheme: Option<Spanned<String>>,
}

/// A value with its origin.
#[derive(Debug, Clone, PartialEq)]
struct Sourced<T> {
    value: T,
    origin: Origin,
}

/// Where spans point: a file's text, or an override whose origin is given.
enum Source<'a> {
    File { path: &'a Path, text: &'a str },
    Given(&'a Origin),
}

/// A `section.key=value` override of a scene key, and where it came from (a `--set` flag, or
/// the axis of a sweep file).
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// `section.key=value`, the value in TOML syntax.
    pub text: String,
    /// Named in errors.
    pub origin: Origin,
}

impl Override {
    /// A `--set` flag.
    pub fn flag(text: &str) -> Override {
        Override {
            text: text.to_string(),
            origin: Origin::Flag(text.to_string()),
        }
    }
}

impl Source<'_> {
    fn origin(&self, offset: usize) -> Origin {
        match self {
            Source::File { path, text } => Origin::at(path, text, offset),
            Source::Given(origin) => (*origin).clone(),
        }
    }

    fn parse(&self, text: &str) -> Result<RawScene, SceneError> {
        toml::from_str(text).map_err(|e| SceneError::Syntax {
            origin: self.origin(e.span().map_or(0, |s| s.start)),
            message: e.message().to_string(),
        })
    }
}

/// What is wrong with an input file built on a base scene (a suite of `atwood check`, a
/// ladder of `atwood converge`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    /// The file could not be read.
    #[error("{path}: cannot read: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        message: String,
    },
    /// Not TOML, a key of the wrong type, or a table that is wrong.
    #[error("{origin}: {message}")]
    Definition {
        /// File and line.
        origin: Origin,
        /// What is wrong.
        message: String,
    },
    /// The base scene, or a scene made from it, is invalid.
    #[error(transparent)]
    Scene(#[from] SceneError),
}

/// The text of an input file.
pub fn read_input(path: &Path) -> Result<String, InputError> {
    std::fs::read_to_string(path).map_err(|e| InputError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// The 1-based line of byte `offset` in `text` (for errors that name file and line).
pub fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// All keys of one scene with their origins; later sources override earlier ones.
#[derive(Debug, Default)]
struct SceneKeys {
    pi2: Option<Sourced<f64>>,
    pi3: Option<Sourced<f64>>,
    pulled_length: Option<Sourced<f64>>,
    segments_per_length: Option<Sourced<i64>>,
    cfl: Option<Sourced<f64>>,
    t_end: Option<Sourced<f64>>,
    t_lo_rtol: Option<Sourced<f64>>,
    series: Option<Vec<Sourced<String>>>,
    events: Option<Sourced<Vec<Sourced<String>>>>,
    stop: Option<Sourced<String>>,
    dt: Option<Sourced<f64>>,
    scheme: Option<Sourced<String>>,
    interval: Option<Sourced<f64>>,
    shape_interval: Option<Sourced<f64>>,
}

impl SceneKeys {
    fn overlay(&mut self, raw: RawScene, src: &Source) {
        fn put<T>(slot: &mut Option<Sourced<T>>, v: Option<Spanned<T>>, src: &Source) {
            if let Some(v) = v {
                let origin = src.origin(v.span().start);
                *slot = Some(Sourced {
                    value: v.into_inner(),
                    origin,
                });
            }
        }
        let chain = raw.chain.unwrap_or_default();
        put(&mut self.pi2, chain.pi2, src);
        put(&mut self.pi3, chain.pi3, src);
        put(&mut self.pulled_length, chain.pulled_length, src);
        let num = raw.numerics.unwrap_or_default();
        put(&mut self.segments_per_length, num.segments_per_length, src);
        // The CFL rule and a fixed step are one choice: a later source giving one of them
        // replaces the other of an earlier source (the same source giving both is refused).
        if num.dt.is_some() && num.cfl.is_none() {
            self.cfl = None;
        }
        if num.cfl.is_some() && num.dt.is_none() {
            self.dt = None;
        }
        put(&mut self.cfl, num.cfl, src);
        put(&mut self.t_end, num.t_end, src);
        put(&mut self.t_lo_rtol, num.t_lo_rtol, src);
        put(&mut self.stop, num.stop, src);
        put(&mut self.dt, num.dt, src);
        put(&mut self.scheme, num.scheme, src);
        let out = raw.output.unwrap_or_default();
        if let Some(list) = out.series {
            self.series = Some(
                list.into_iter()
                    .map(|v| Sourced {
                        origin: src.origin(v.span().start),
                        value: v.into_inner(),
                    })
                    .collect(),
            );
        }
        if let Some(list) = out.events {
            let origin = src.origin(list.span().start);
            let value = list
                .into_inner()
                .into_iter()
                .map(|v| Sourced {
                    origin: src.origin(v.span().start),
                    value: v.into_inner(),
                })
                .collect();
            self.events = Some(Sourced { value, origin });
        }
        put(&mut self.interval, out.interval, src);
        put(&mut self.shape_interval, out.shape_interval, src);
    }
}

/// An allowed interval, printed in interval notation.
#[derive(Debug, Clone, Copy)]
struct Range {
    lo: f64,
    lo_open: bool,
    hi: f64,
}

impl Range {
    fn contains(&self, v: f64) -> bool {
        v.is_finite()
            && (if self.lo_open {
                v > self.lo
            } else {
                v >= self.lo
            })
            && v <= self.hi
    }
    fn describe(&self) -> String {
        format!(
            "{}{}, {}]",
            if self.lo_open { "(" } else { "[" },
            self.lo,
            self.hi
        )
    }
}

impl Range {
    /// `(lo, hi]`.
    const fn above(lo: f64, hi: f64) -> Range {
        Range {
            lo,
            lo_open: true,
            hi,
        }
    }
    /// `[lo, hi]`.
    const fn within(lo: f64, hi: f64) -> Range {
        Range {
            lo,
            lo_open: false,
            hi,
        }
    }
}

/// Allowed range of `chain.pi2`.
const PI2_RANGE: Range = Range::above(0.0, 10.0);
/// Allowed range of `chain.pi3`.
const PI3_RANGE: Range = Range::within(0.0, 100.0);
/// Allowed range of `chain.pulled_length`.
const PULLED_RANGE: Range = Range::above(0.0, 100.0);
/// Allowed range of `numerics.segments_per_length`.
const SEGMENTS_RANGE: Range = Range::within(4.0, 100_000.0);
/// Allowed range of `numerics.cfl`: up to [`CFL_STABLE_MAX`], the largest CFL number the engine
/// knows to be stable.
const CFL_RANGE: Range = Range::above(0.0, CFL_STABLE_MAX);
/// Largest CFL number a scene may ask for. Measured on the reference scene (pi2 = 1/(2 pi),
/// pi3 = 0, to t = 1.5; the issue-6 note): 0.6 snaps at every mesh from 100 to 8000 per L with
/// t* within the mesh's error of its value at cfl 0.5; 0.7 diverges before the snap at 4000 per L
/// and at 100 per L gives a snap 5 % early (t_kpeak 1.31 against 1.42), numbers that look valid
/// but are not; 0.8 diverges at 400 per L and 1000 per L. Above the bound the run is refused
/// rather than trusted to end `unstable`: on coarse meshes the instability may not grow before
/// `t_end`.
pub const CFL_STABLE_MAX: f64 = 0.6;
/// Allowed range of `numerics.dt` (units of `sqrt(L/a)`); [`dt_stable_max`] bounds it further.
const DT_RANGE: Range = Range::above(0.0, 1.0);
/// Allowed range of `numerics.t_lo_rtol`.
const T_LO_RTOL_RANGE: Range = Range::within(1e-6, 0.5);
/// Default requested accuracy of `t_lo`.
pub const DEFAULT_T_LO_RTOL: f64 = 1e-2;
/// Allowed range of `output.interval` and `output.shape_interval`.
const INTERVAL_RANGE: Range = Range::within(0.0, 100.0);
/// Allowed range of `numerics.t_end`.
const T_END_RANGE: Range = Range::above(0.0, 100.0);

/// The value a name key gives (`default` where it is not set), or the error naming what is
/// allowed.
fn one_of<T>(
    v: Option<Sourced<String>>,
    key: &'static str,
    default: T,
    named: impl Fn(&str) -> Option<T>,
    allowed: &str,
) -> Result<T, SceneError> {
    let Some(v) = v else {
        return Ok(default);
    };
    named(&v.value).ok_or_else(|| SceneError::UnknownName {
        origin: v.origin,
        key,
        name: v.value,
        allowed: allowed.into(),
    })
}

fn checked(
    v: Option<Sourced<f64>>,
    key: &'static str,
    range: Range,
    default: Option<f64>,
) -> Result<(f64, Origin), SceneError> {
    let Some(v) = v.or(default.map(|value| Sourced {
        value,
        origin: Origin::Default,
    })) else {
        return Err(SceneError::OutOfRange {
            origin: Origin::Default,
            key,
            value: "(missing)".into(),
            allowed: format!("a value in {} (the key is required)", range.describe()),
        });
    };
    if range.contains(v.value) {
        Ok((v.value, v.origin))
    } else {
        Err(SceneError::OutOfRange {
            origin: v.origin,
            key,
            value: v.value.to_string(),
            allowed: range.describe(),
        })
    }
}

impl Scene {
    /// A scene with every numerics key at its default and a pulled side of `L`.
    pub fn with_defaults(pi2: f64, pi3: f64, segments_per_length: u32) -> Scene {
        Scene {
            pi2,
            pi3,
            pulled_length: 1.0,
            segments_per_length,
            cfl: DEFAULT_CFL,
            t_end: DEFAULT_T_END,
            t_lo_rtol: DEFAULT_T_LO_RTOL,
            output: Output {
                series: 0,
                interval: 0.0,
                shape_interval: DEFAULT_SHAPE_INTERVAL,
            },
            events: Events::ALL,
            stop: Stop::Events,
            dt: None,
            scheme: Scheme::Shake,
        }
    }

    /// Reads a scene file and applies `--set section.key=value` overrides in order.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_text(path, &text, overrides)
    }

    /// Parses scene text (named `path` in errors) and applies overrides.
    pub fn from_text(path: &Path, text: &str, overrides: &[String]) -> Result<Scene, SceneError> {
        let overrides: Vec<Override> = overrides.iter().map(|o| Override::flag(o)).collect();
        Self::from_text_with(path, text, &overrides)
    }

    /// Parses scene text (named `path` in errors) and applies overrides with their origins.
    pub fn from_text_with(
        path: &Path,
        text: &str,
        overrides: &[Override],
    ) -> Result<Scene, SceneError> {
        let src = Source::File { path, text };
        let mut keys = SceneKeys::default();
        keys.overlay(src.parse(text)?, &src);
        for o in overrides {
            let bad = || SceneError::BadOverride {
                text: o.text.clone(),
            };
            let (key, value) = o.text.split_once('=').ok_or_else(bad)?;
            let (section, name) = key.trim().split_once('.').ok_or_else(bad)?;
            let snippet = format!("[{section}]\n{name} = {value}\n");
            let src = Source::Given(&o.origin);
            keys.overlay(src.parse(&snippet)?, &src);
        }
        Self::validate(keys)
    }

    fn validate(keys: SceneKeys) -> Result<Scene, SceneError> {
        let (pi2, _) = checked(keys.pi2, "chain.pi2", PI2_RANGE, None)?;
        let (pi3, _) = checked(keys.pi3, "chain.pi3", PI3_RANGE, Some(0.0))?;
        let (pulled_length, pulled_origin) = checked(
            keys.pulled_length,
            "chain.pulled_length",
            PULLED_RANGE,
            Some(1.0),
        )?;
        let segs = keys.segments_per_length.map(|s| Sourced {
            value: s.value as f64,
            origin: s.origin,
        });
        let (segments, seg_origin) = checked(
            segs,
            "numerics.segments_per_length",
            SEGMENTS_RANGE,
            Some(DEFAULT_SEGMENTS_PER_LENGTH as f64),
        )?;
        let segments_per_length = segments as u32;
        let dt_given = keys.dt.clone();
        if let (Some(c), Some(d)) = (&keys.cfl, &keys.dt) {
            return Err(SceneError::Conflict {
                origin: d.origin.clone(),
                message: format!(
                    "numerics.dt = {} and numerics.cfl = {} (at {}) are both given: give exactly one (a fixed step, or a step that follows the tension)",
                    d.value, c.value, c.origin
                ),
            });
        }
        let (cfl, _) = checked(keys.cfl, "numerics.cfl", CFL_RANGE, Some(DEFAULT_CFL)).map_err(
            |e| match e {
                SceneError::OutOfRange {
                    origin,
                    key,
                    value,
                    allowed,
                } if value.parse::<f64>().is_ok_and(|v| v > CFL_STABLE_MAX) => {
                    SceneError::OutOfRange {
                    origin,
                    key,
                    value,
                    allowed: format!(
                        "{allowed}: {CFL_STABLE_MAX} is the stability limit measured on the reference scene (0.7 diverges at 4000 per L and gives a false early snap at 100 per L)"
                    ),
                }}
                e => e,
            },
        )?;
        let scheme = one_of(
            keys.scheme,
            "numerics.scheme",
            Scheme::Shake,
            Scheme::named,
            "\"shake\" (second order, the default), \"fast_projection\" (first order)",
        )?;
        let (t_end, _) = checked(
            keys.t_end,
            "numerics.t_end",
            T_END_RANGE,
            Some(DEFAULT_T_END),
        )?;
        let (t_lo_rtol, _) = checked(
            keys.t_lo_rtol,
            "numerics.t_lo_rtol",
            T_LO_RTOL_RANGE,
            Some(DEFAULT_T_LO_RTOL),
        )?;
        let mut output = Output {
            series: 0,
            interval: checked(keys.interval, "output.interval", INTERVAL_RANGE, Some(0.0))?.0,
            shape_interval: checked(
                keys.shape_interval,
                "output.shape_interval",
                INTERVAL_RANGE,
                Some(DEFAULT_SHAPE_INTERVAL),
            )?
            .0,
        };
        for name in keys.series.unwrap_or_default() {
            let series = Series::ALL
                .into_iter()
                .find(|s| s.name() == name.value)
                .ok_or_else(|| SceneError::UnknownSeries {
                    origin: name.origin.clone(),
                    name: name.value.clone(),
                    allowed: Series::ALL.map(|s| s.name()).join(", "),
                })?;
            output.request(series);
        }
        let stop = one_of(
            keys.stop,
            "numerics.stop",
            Stop::Events,
            |name| match name {
                "events" => Some(Stop::Events),
                "t_end" => Some(Stop::TEnd),
                _ => None,
            },
            "\"events\" (end once every requested event is measured), \"t_end\"",
        )?;
        let events = match keys.events {
            None => Events::ALL,
            Some(list) => {
                let mut ev = Events {
                    lift_off: false,
                    snap: false,
                };
                for name in &list.value {
                    match name.value.as_str() {
                        "lift_off" => ev.lift_off = true,
                        "snap" => ev.snap = true,
                        _ => {
                            return Err(SceneError::UnknownName {
                                origin: name.origin.clone(),
                                key: "output.events",
                                name: name.value.clone(),
                                allowed: "lift_off, snap".into(),
                            });
                        }
                    }
                }
                if ev.names().is_empty() && stop == Stop::Events {
                    return Err(SceneError::OutOfRange {
                        origin: list.origin,
                        key: "output.events",
                        value: "[]".into(),
                        allowed: "at least one of lift_off, snap (a run that measures no event ends only at t_end: set numerics.stop = \"t_end\")".into(),
                    });
                }
                ev
            }
        };
        // Resolution must put at least two segments on the pulled side and a chord on the
        // pulley, and keep the run within memory.
        let n = segments_per_length as f64;
        if pulled_length * n < 2.0 {
            return Err(SceneError::OutOfRange {
                origin: pulled_origin,
                key: "chain.pulled_length",
                value: pulled_length.to_string(),
                allowed: format!(
                    "at least 2 segments: >= {} at {segments_per_length} segments per L",
                    2.0 / n
                ),
            });
        }
        if 2.0 * pi2 * n <= 1.0 {
            return Err(SceneError::OutOfRange {
                origin: seg_origin,
                key: "numerics.segments_per_length",
                value: segments_per_length.to_string(),
                allowed: format!(
                    "> {} for pi2 = {pi2} (a segment must be shorter than the pulley diameter)",
                    (1.0 / (2.0 * pi2)).floor()
                ),
            });
        }
        let nodes = n * (1.0 + std::f64::consts::PI * pi2 + pulled_length) + 2.0;
        if nodes > MAX_NODES as f64 {
            return Err(SceneError::OutOfRange {
                origin: seg_origin,
                key: "numerics.segments_per_length",
                value: segments_per_length.to_string(),
                allowed: format!(
                    "at most {MAX_NODES} nodes in all: <= {} for this chain",
                    (MAX_NODES as f64 / (1.0 + std::f64::consts::PI * pi2 + pulled_length)).floor()
                ),
            });
        }
        let dt = match dt_given {
            None => None,
            Some(d) => {
                let (v, origin) = checked(Some(d), "numerics.dt", DT_RANGE, None)?;
                let (bound, c) = dt_bound(pi2, pi3, pulled_length, segments_per_length);
                if scheme == Scheme::Shake && v > bound {
                    return Err(SceneError::OutOfRange {
                        origin,
                        key: "numerics.dt",
                        value: v.to_string(),
                        allowed: format!(
                            "(0, {bound:.4e}] at {segments_per_length} segments per L: c dt/ds <= {CFL_STABLE_MAX} (the stability limit of scheme \"shake\") with c = sqrt(max T) = {c:.4} before lift-off (exact solution)"
                        ),
                    });
                }
                Some(v)
            }
        };
        Ok(Scene {
            pi2,
            pi3,
            pulled_length,
            segments_per_length,
            cfl,
            t_end,
            t_lo_rtol,
            output,
            events,
            stop,
            dt,
            scheme,
        })
    }
}

/// Largest tension (units of `rho a L`) before lift-off, from the exact solution
/// ([`crate::exact::Exact::tension`]) over the chain of length `1 + pi pi2 + pulled_length`:
/// at `t = 0` (the tension does not grow before lift-off: `s_C` shrinks), the largest of the
/// arc's ends, the pulled end, and, with `pi3 > 1`, the arc's interior maximum at
/// `cos phi = -1 / pi3`.
pub fn tension_max_before_lift_off(pi2: f64, pi3: f64, pulled_length: f64) -> f64 {
    let exact = crate::exact::Exact { pi2, pi3 };
    let pi = std::f64::consts::PI;
    let s_c = exact.s_c(0.0);
    let mut at = vec![s_c, s_c + pi * pi2, s_c + pi * pi2 + pulled_length];
    if pi3 > 1.0 {
        at.push(s_c + pi2 * (-1.0 / pi3).acos());
    }
    at.into_iter()
        .map(|s| exact.tension(s, 0.0))
        .fold(0.0, f64::max)
}

/// The largest fixed step the engine knows to be stable for a scene: `CFL_STABLE_MAX ds /
/// sqrt(T)` with `T` the largest tension before lift-off ([`tension_max_before_lift_off`]).
/// After lift-off the tension grows (about 10 times by the snap on the reference scene), so a
/// step within this bound may still be too large there: that part of the bound is only
/// empirical ([`Scene::warnings`]).
pub fn dt_stable_max(scene: &Scene) -> f64 {
    dt_bound(
        scene.pi2,
        scene.pi3,
        scene.pulled_length,
        scene.segments_per_length,
    )
    .0
}

/// [`dt_stable_max`] of a chain, and the wave speed `c = sqrt(max T)` it comes from.
fn dt_bound(pi2: f64, pi3: f64, pulled_length: f64, segments_per_length: u32) -> (f64, f64) {
    let c = tension_max_before_lift_off(pi2, pi3, pulled_length).sqrt();
    (CFL_STABLE_MAX / segments_per_length as f64 / c, c)
}

impl Scene {
    /// What a user should know about an accepted scene before it runs (printed by the CLI).
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if let (Some(dt), Scheme::FastProjection) = (self.dt, self.scheme) {
            w.push(format!(
                "numerics.dt = {dt:e} with scheme \"fast_projection\": no stability bound is known for this scheme (the cfl limit {CFL_STABLE_MAX} was measured for \"shake\"); it dissipates about 2 % of the pull's work, which can hide a gain of that size from the energy check"
            ));
        } else if let Some(dt) = self.dt {
            w.push(format!(
                "numerics.dt = {dt:e} is a fixed step: within the bound known before lift-off (dt <= {:.3e}: c dt/ds <= {CFL_STABLE_MAX}), but past lift-off the tension grows (about 10 times by the snap, so c dt/ds about 3 times): a step above about a third of the bound may pass the limit before t*, and a fixed step takes no rotation limit; the status reason says when c dt/ds passed the limit, if it did",
                dt_stable_max(self)
            ));
        }
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str, overrides: &[&str]) -> Result<Scene, SceneError> {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        Scene::from_text(Path::new("s.toml"), text, &o)
    }

    #[test]
    fn reads_keys_defaults_and_overrides() {
        let s = parse(
            "[chain]\npi2 = 0.5\npi3 = 1\n[numerics]\nsegments_per_length = 100\n",
            &["chain.pi2=0.25", "numerics.t_end = 0.9"],
        )
        .unwrap();
        assert_eq!(s.pi2, 0.25);
        assert_eq!(s.pi3, 1.0);
        assert_eq!(s.pulled_length, 1.0);
        assert_eq!(s.segments_per_length, 100);
        assert_eq!(s.cfl, DEFAULT_CFL);
        assert_eq!(s.t_end, 0.9);
    }

    #[test]
    fn out_of_range_names_file_line_key_and_range() {
        let e = parse("[chain]\n\npi2 = -1.0\n", &[])
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "s.toml:3: chain.pi2 = -1 is out of range: allowed (0, 10]"
        );
        let e = parse("[chain]\npi2 = 0.5\n", &["numerics.cfl=0"])
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "--set numerics.cfl=0: numerics.cfl = 0 is out of range: allowed (0, 0.6]"
        );
        // Above the stability limit: refused with the bound and why.
        let e = parse("[chain]\npi2 = 0.5\n[numerics]\ncfl = 0.7\n", &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("s.toml:4: numerics.cfl = 0.7 is out of range: allowed (0, 0.6]")
                && e.contains("diverges at 4000 per L"),
            "{e}"
        );
        assert_eq!(
            parse("[chain]\npi2 = 0.5\n[numerics]\ncfl = 0.6\n", &[])
                .unwrap()
                .cfl,
            0.6
        );
    }

    #[test]
    fn events_and_stop_are_read_and_checked() {
        let s = parse("[chain]\npi2 = 0.5\n", &[]).unwrap();
        assert_eq!((s.events, s.stop), (Events::ALL, Stop::Events));
        let s = parse(
            "[chain]\npi2 = 0.5\n[numerics]\nstop = \"t_end\"\n[output]\nevents = [\"lift_off\"]\n",
            &[],
        )
        .unwrap();
        assert_eq!(s.stop, Stop::TEnd);
        assert_eq!(
            s.events,
            Events {
                lift_off: true,
                snap: false
            }
        );
        let s = parse("[chain]\npi2 = 0.5\n", &["output.events = [\"snap\"]"]).unwrap();
        assert_eq!(s.events.names(), ["snap"]);
        // No event to stop at: only with stop = "t_end".
        let e = parse("[chain]\npi2 = 0.5\n[output]\nevents = []\n", &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("s.toml:4: output.events = [] is out of range: allowed at least one of lift_off, snap")
                && e.contains("numerics.stop = \"t_end\""),
            "{e}"
        );
        let s = parse(
            "[chain]\npi2 = 0.5\n[output]\nevents = []\n",
            &["numerics.stop = \"t_end\""],
        )
        .unwrap();
        assert!(s.events.names().is_empty());
        let e = parse(
            "[chain]\npi2 = 0.5\n\n[output]\nevents = [\"lift_off\", \"snapp\"]\n",
            &[],
        )
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            "s.toml:5: output.events has no value \"snapp\": allowed lift_off, snap"
        );
        let e = parse("[chain]\npi2 = 0.5\n", &["numerics.stop = \"snap\""])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("--set numerics.stop = \"snap\": numerics.stop has no value \"snap\": allowed \"events\""),
            "{e}"
        );
    }

    #[test]
    fn unknown_keys_and_bad_types_are_errors_with_lines() {
        let e = parse("[chain]\npi2 = 0.5\n[numerics]\ncfll = 0.3\n", &[])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("s.toml:4: unknown field `cfll`"), "{e}");
        let e = parse("[chain]\npi2 = \"big\"\n", &[])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("s.toml:2: "), "{e}");
        let e = parse("[chain]\npi2 = 0.5\n", &["chain.radius=2"])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("--set chain.radius=2: unknown field"), "{e}");
        let e = parse("[chain]\npi2 = 0.5\n", &["pi2=2"]).unwrap_err();
        assert!(matches!(e, SceneError::BadOverride { .. }));
    }

    #[test]
    fn output_series_are_named_and_checked() {
        let s = parse(
            "[chain]\npi2 = 0.5\n[output]\nseries = [\"kbar\", \"delta_l\"]\ninterval = 0.01\n",
            &[],
        )
        .unwrap();
        assert!(s.output.wants(Series::Kbar) && s.output.wants(Series::DeltaL));
        assert!(!s.output.wants(Series::Shape));
        assert_eq!(s.output.requested(), vec![Series::Kbar, Series::DeltaL]);
        assert_eq!(s.output.interval, 0.01);
        assert!(!parse("[chain]\npi2 = 0.5\n", &[]).unwrap().output.any());
        let e = parse(
            "[chain]\npi2 = 0.5\n[output]\nseries = [\n  \"kbar\",\n  \"kbr\"]\n",
            &[],
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.starts_with("s.toml:6: output.series has no series \"kbr\": allowed kbar, s_mean"),
            "{e}"
        );
        let e = parse("[chain]\npi2 = 0.5\n", &["output.series=[\"shape\", 3]"]).unwrap_err();
        assert!(e.to_string().starts_with("--set output.series="), "{e}");
    }

    #[test]
    fn resolution_must_fit_the_pulley_and_the_pulled_side() {
        let e = parse(
            "[chain]\npi2 = 0.02\n[numerics]\nsegments_per_length = 20\n",
            &[],
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.starts_with("s.toml:4: numerics.segments_per_length = 20 is out of range"),
            "{e}"
        );
        assert!(parse("[chain]\npi2 = 0.5\npulled_length = 0.001\n", &[]).is_err());
        assert!(parse("[chain]\npi3 = 1\n", &[]).is_err(), "pi2 is required");
    }
}
