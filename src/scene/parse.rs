//! Scene files (TOML) and `--set key=value` overrides, read with the spans of every key and
//! validated into a [`Scene`]: every error names where the value came from (file and line, or
//! the `--set` flag), the key and the allowed range.

use super::*;
use serde::Deserialize;
use std::fmt;
use std::path::{Path, PathBuf};
use toml::Spanned;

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
    /// A `--set` argument with nothing after `=`.
    #[error("--set {text}: no value for {key} after '=' (e.g. --set chain.pi2=0.5)")]
    NoValue {
        /// The argument.
        text: String,
        /// The key.
        key: String,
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
    drive: Option<RawDrive>,
    contact: Option<RawContact>,
    numerics: Option<RawNumerics>,
    output: Option<RawOutput>,
    /// A sweep file is a scene file with a `[sweep]` section (read by [`crate::sweep`]).
    #[expect(
        dead_code,
        reason = "accepted here so that a sweep file parses as a scene; crate::sweep reads it"
    )]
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
    bending: Option<Spanned<f64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDrive {
    mass_ratio: Option<Spanned<f64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawContact {
    friction: Option<Spanned<f64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNumerics {
    segments_per_length: Option<Spanned<i64>>,
    cfl: Option<Spanned<f64>>,
    t_end: Option<Spanned<f64>>,
    t_lo_rtol: Option<Spanned<f64>>,
    t_star_rtol: Option<Spanned<f64>>,
    stop: Option<Spanned<String>>,
    dt: Option<Spanned<f64>>,
    scheme: Option<Spanned<String>>,
    resolution: Option<Spanned<String>>,
    error_estimate: Option<Spanned<bool>>,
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
    bending: Option<Sourced<f64>>,
    mass_ratio: Option<Sourced<f64>>,
    friction: Option<Sourced<f64>>,
    segments_per_length: Option<Sourced<i64>>,
    cfl: Option<Sourced<f64>>,
    t_end: Option<Sourced<f64>>,
    t_lo_rtol: Option<Sourced<f64>>,
    t_star_rtol: Option<Sourced<f64>>,
    series: Option<Vec<Sourced<String>>>,
    events: Option<Sourced<Vec<Sourced<String>>>>,
    stop: Option<Sourced<String>>,
    dt: Option<Sourced<f64>>,
    scheme: Option<Sourced<String>>,
    resolution: Option<Sourced<String>>,
    error_estimate: Option<Sourced<bool>>,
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
        put(&mut self.bending, chain.bending, src);
        let drive = raw.drive.unwrap_or_default();
        put(&mut self.mass_ratio, drive.mass_ratio, src);
        let contact = raw.contact.unwrap_or_default();
        put(&mut self.friction, contact.friction, src);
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
        put(&mut self.t_star_rtol, num.t_star_rtol, src);
        put(&mut self.stop, num.stop, src);
        put(&mut self.dt, num.dt, src);
        put(&mut self.scheme, num.scheme, src);
        put(&mut self.resolution, num.resolution, src);
        put(&mut self.error_estimate, num.error_estimate, src);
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
/// Allowed range of `chain.bending` (`B / (rho a L^3)`): up to a bending length
/// `sqrt(B / T)` of the order of the chain (at `T ~ rho a L`). The step follows the bending
/// wave (`dt ~ ds^2 / sqrt(B)`), so the upper end costs `sqrt(B) / ds` times the steps of
/// the string: a stiff scene is slow, never unstable.
const BENDING_RANGE: Range = Range::within(0.0, 1.0);
/// Allowed range of `drive.mass_ratio` (`pi1 = rho L / M`): a pulled mass of at least the
/// mass of a length `L` of chain. The studies reach 0.3; above 1 the chain is no longer
/// the light part of the system the model and its tests were built for.
const MASS_RATIO_RANGE: Range = Range::within(0.0, 1.0);
/// Allowed range of `contact.friction` (the pulley's Coulomb coefficient `mu`): the issue's
/// study reaches 0.3, and 1 holds a mass of several chain lengths (the capstan factor
/// `exp(mu pi)` is 23 there). Beyond, the friction column `n - mu s t` of a contact outweighs
/// its normal and the banded solve, which does not pivot, loses its diagonal dominance.
const FRICTION_RANGE: Range = Range::within(0.0, 1.0);
/// Allowed range of `numerics.segments_per_length`.
const SEGMENTS_RANGE: Range = Range::within(4.0, 100_000.0);
/// Allowed range of `numerics.cfl`: up to [`CFL_STABLE_MAX`], the largest CFL number the engine
/// knows to be stable.
const CFL_RANGE: Range = Range::above(0.0, CFL_STABLE_MAX);
/// Allowed range of `numerics.dt` (units of `sqrt(L/a)`); [`dt_stable_max`] bounds it further.
const DT_RANGE: Range = Range::above(0.0, 1.0);
/// Allowed range of `numerics.t_lo_rtol`.
const T_LO_RTOL_RANGE: Range = Range::within(1e-6, 0.5);
/// Allowed range of `numerics.t_star_rtol`: from 1e-2, the finest accuracy the snap envelope
/// was measured to hold for at every `pi2` up to 2 (it needs 1150 per L at `pi2 = 2`; the
/// study went to 1600 against 3200, and at `pi2 >= 0.6` the observed order of `t_star` is
/// below 1, so the envelope is not extrapolated to finer meshes).
const T_STAR_RTOL_RANGE: Range = Range::within(1e-2, 0.5);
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

/// Whether `text` is one bare word (letters, digits, `_`, `-`), which TOML does not take as a
/// value unquoted.
fn is_bare_word(text: &str) -> bool {
    text.chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

/// A number as errors print it: short (`1e308`, not its 309 digits), exact to the last digit.
pub fn number(v: f64) -> String {
    if v == 0.0 || (v.is_finite() && (1e-4..1e15).contains(&v.abs())) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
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
            value: number(v.value),
            allowed: range.describe(),
        })
    }
}

impl Scene {
    /// Reads a scene file and applies `--set section.key=value` overrides in order.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_text(path, &text, overrides)
    }

    /// The scene as run, for an output file: the scene file's text, then each override as a
    /// comment line `# --set key=value`.
    pub fn source_text(path: &Path, overrides: &[String]) -> Result<String, SceneError> {
        let mut text = std::fs::read_to_string(path).map_err(|e| SceneError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        for o in overrides {
            text.push_str(&format!("\n# --set {o}"));
        }
        Ok(text)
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
            let value = value.trim();
            if value.is_empty() {
                return Err(SceneError::NoValue {
                    text: o.text.clone(),
                    key: key.trim().to_string(),
                });
            }
            let src = Source::Given(&o.origin);
            let parsed = src.parse(&format!("[{section}]\n{name} = {value}\n"));
            // A bare word is a string (`--set numerics.scheme=fast_projection`): the shell
            // has taken the quotes TOML would need. The key's own type then decides.
            let parsed = match parsed {
                Err(_) if is_bare_word(value) => {
                    src.parse(&format!("[{section}]\n{name} = {value:?}\n"))
                }
                other => other,
            };
            keys.overlay(parsed?, &src);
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
        let (bending, _) = checked(keys.bending, "chain.bending", BENDING_RANGE, Some(0.0))?;
        let (mass_ratio, _) = checked(
            keys.mass_ratio.clone(),
            "drive.mass_ratio",
            MASS_RATIO_RANGE,
            Some(0.0),
        )?;
        let (friction, _) = checked(
            keys.friction.clone(),
            "contact.friction",
            FRICTION_RANGE,
            Some(0.0),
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
        let (t_lo_rtol, _) = checked(
            keys.t_lo_rtol,
            "numerics.t_lo_rtol",
            T_LO_RTOL_RANGE,
            Some(DEFAULT_T_LO_RTOL),
        )?;
        let resolution = one_of(
            keys.resolution,
            "numerics.resolution",
            Resolution::Fixed,
            |name| match name {
                "fixed" => Some(Resolution::Fixed),
                "auto" => Some(Resolution::Auto),
                _ => None,
            },
            "\"fixed\" (numerics.segments_per_length as given, the default), \"auto\" (what the pulley needs for t_lo_rtol and t_star_rtol, at least segments_per_length)",
        )?;
        let t_star_rtol = match keys.t_star_rtol {
            Some(v) => Some(checked(Some(v), "numerics.t_star_rtol", T_STAR_RTOL_RANGE, None)?.0),
            None => None,
        };
        let error_estimate = keys.error_estimate.is_some_and(|v| v.value);
        let segments_per_length = match resolution {
            Resolution::Fixed => segments as u32,
            Resolution::Auto => auto_segments_per_length(
                pi2,
                t_lo_rtol,
                t_star_rtol,
                error_estimate,
                segments as u32,
            ),
        };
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
        let cfl = cfl_of(keys.cfl)?;
        let scheme = one_of(
            keys.scheme,
            "numerics.scheme",
            Scheme::Shake,
            Scheme::named,
            "\"shake\" (second order, the default), \"fast_projection\" (first order)",
        )?;
        // Friction's sliding and sticking are decided on SHAKE's position stage
        // (`Stepper::position_stage_friction`); the projection has no such stage.
        if friction > 0.0
            && scheme == Scheme::FastProjection
            && let Some(f) = &keys.friction
        {
            return Err(SceneError::Conflict {
                origin: f.origin.clone(),
                message: format!(
                    "contact.friction = {} needs numerics.scheme = \"shake\": the fast projection has no friction (set contact.friction = 0 or drop numerics.scheme)",
                    number(friction)
                ),
            });
        }
        let (t_end, _) = checked(
            keys.t_end,
            "numerics.t_end",
            T_END_RANGE,
            Some(DEFAULT_T_END),
        )?;
        let output = output_of(keys.interval, keys.shape_interval, keys.series)?;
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
        let events = events_of(keys.events, stop)?;
        // With error bars the run at half the resolution must be a valid chain too.
        let coarsest = if error_estimate {
            segments_per_length / 2
        } else {
            segments_per_length
        };
        check_resolution(pi2, pulled_length, coarsest, pulled_origin, seg_origin)?;
        // A mass must pull the chain as discretised (the pulled side is whole segments), at
        // every resolution the scene runs. The chains are built only where a mass is given:
        // a scene without one pays nothing here.
        if mass_ratio > 0.0 {
            let as_built = |n: u32| {
                super::chain::initial_chain(pi2, pulled_length, n)
                    .map_or(pulled_length, |c| c.pulled_length)
            };
            let shortest = as_built(segments_per_length).min(as_built(coarsest));
            drive_pulls(mass_ratio, pi3, shortest, keys.mass_ratio.as_ref())?;
        }
        let mut scene = Scene {
            pi2,
            pi3,
            pulled_length,
            mass_ratio,
            bending,
            friction,
            segments_per_length,
            cfl,
            t_end,
            t_lo_rtol,
            t_star_rtol,
            output,
            events,
            stop,
            dt: None,
            scheme,
            resolution,
            error_estimate,
        };
        // The fixed step's bound reads the scene it belongs to.
        scene.dt = dt_of(dt_given, &scene)?;
        Ok(scene)
    }
}

/// Refuses a falling mass that does not pull the chain at rest (`pulled_length` as discretised,
/// whole segments): with `pi1 = mass_ratio` the
/// chain starts to slide towards the mass at `x''(0) = (1 + pi1 g (l_p - 1)) / (1 + pi1
/// L_end)` (docs/model.md, "With a falling mass"), which is not positive where a long free
/// side outweighs a light mass (`pi1 g (1 - l_p) >= 1`): the chain would slide back and the
/// mass rise, a motion the lift-off and snap measurements do not describe.
fn drive_pulls(
    mass_ratio: f64,
    pi3: f64,
    pulled_length: f64,
    given: Option<&Sourced<f64>>,
) -> Result<(), SceneError> {
    debug_assert!(mass_ratio > 0.0, "asked only where a mass is given");
    let deficit = mass_ratio * pi3 * (1.0 - pulled_length);
    if deficit < 1.0 {
        return Ok(());
    }
    let given = given.expect("a nonzero mass ratio was given");
    Err(SceneError::OutOfRange {
        origin: given.origin.clone(),
        key: "drive.mass_ratio",
        value: number(mass_ratio),
        allowed: format!(
            "[0, {}) with chain.pi3 = {} and chain.pulled_length = {} (as discretised): the free side outweighs the mass's pull (mass_ratio pi3 (1 - pulled_length) must be below 1)",
            number(1.0 / (pi3 * (1.0 - pulled_length))),
            number(pi3),
            number(pulled_length)
        ),
    })
}

/// `numerics.cfl`: in `(0, CFL_STABLE_MAX]`, the error above the limit saying why.
fn cfl_of(cfl: Option<Sourced<f64>>) -> Result<f64, SceneError> {
    let (cfl, _) = checked(cfl, "numerics.cfl", CFL_RANGE, Some(DEFAULT_CFL)).map_err(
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
    Ok(cfl)
}

/// `[output]`: the sample intervals and the series asked for.
fn output_of(
    interval: Option<Sourced<f64>>,
    shape_interval: Option<Sourced<f64>>,
    series: Option<Vec<Sourced<String>>>,
) -> Result<Output, SceneError> {
    let mut output = Output {
        series: 0,
        interval: checked(interval, "output.interval", INTERVAL_RANGE, Some(0.0))?.0,
        shape_interval: checked(
            shape_interval,
            "output.shape_interval",
            INTERVAL_RANGE,
            Some(DEFAULT_SHAPE_INTERVAL),
        )?
        .0,
    };
    for name in series.unwrap_or_default() {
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
    Ok(output)
}

/// `output.events` (both by default); an empty list needs `numerics.stop = "t_end"`.
fn events_of(
    events: Option<Sourced<Vec<Sourced<String>>>>,
    stop: Stop,
) -> Result<Events, SceneError> {
    Ok(match events {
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
    })
}

/// The resolution must put at least two segments on the pulled side and a chord on the
/// pulley, and keep the run within memory ([`MAX_NODES`]).
fn check_resolution(
    pi2: f64,
    pulled_length: f64,
    segments_per_length: u32,
    pulled_origin: Origin,
    seg_origin: Origin,
) -> Result<(), SceneError> {
    let n = segments_per_length as f64;
    if pulled_length * n < 2.0 {
        return Err(SceneError::OutOfRange {
            origin: pulled_origin,
            key: "chain.pulled_length",
            value: number(pulled_length),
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
    Ok(())
}

/// `numerics.dt`, where given: in `(0, 1]`, and for `shake` within the bound known before
/// lift-off ([`dt_stable_max`]), as for either scheme with bending (whose wave's limit
/// holds for both).
fn dt_of(dt: Option<Sourced<f64>>, scene: &Scene) -> Result<Option<f64>, SceneError> {
    let (scheme, bending, segments_per_length) =
        (scene.scheme, scene.bending, scene.segments_per_length);
    Ok(match dt {
        None => None,
        Some(d) => {
            let (v, origin) = checked(Some(d), "numerics.dt", DT_RANGE, None)?;
            let (bound, c) = dt_bound(scene);
            if (scheme == Scheme::Shake || bending > 0.0) && v > bound {
                return Err(SceneError::OutOfRange {
                    origin,
                    key: "numerics.dt",
                    value: number(v),
                    allowed: if bending > 0.0 {
                        format!(
                            "(0, {bound:.4e}] at {segments_per_length} segments per L: c dt/ds <= {CFL_STABLE_MAX} (the stability limit measured for scheme \"shake\", and with bending for both schemes) with c = sqrt(max T + 4 bending S/ds^2) = {c:.4} before lift-off (exact solution; chain.bending = {}, S the stiffening of the arc's angles)",
                            number(bending)
                        )
                    } else {
                        format!(
                            "(0, {bound:.4e}] at {segments_per_length} segments per L: c dt/ds <= {CFL_STABLE_MAX} (the stability limit of scheme \"shake\") with c = sqrt(max T) = {c:.4} before lift-off (exact solution)"
                        )
                    },
                });
            }
            Some(v)
        }
    })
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
