//! `atwood check`: a suite of stiff and extreme cases, each with the behaviour it must show.
//!
//! A suite file (`sweeps/extreme.toml`) is a base scene, as in a scene file, and one
//! `[[case]]` table per case:
//!
//! ```toml
//! [[case]]
//! name = "strong gravity, pi3 = 10"
//! set = ["chain.pi3 = 10"]          # applied to the base scene, as `atwood run --set`
//! expect = ["compressed"]           # the statuses the run may end with
//! reason = "slack"                  # optional: part of its status_reason
//! why = "the pulled side goes into compression before lift-off"
//! ```
//!
//! or, for a scene that must be refused before anything runs, `refused = "text"` (part of the
//! error) instead of `expect`. Besides its own expectation every run must keep the engine's
//! general promises ([`promises`]): no NaN or infinite number in its summary, and a lift-off
//! time within the measured error envelope wherever the run claims to be valid.

use crate::engine::{Engine, EngineError};
use crate::scene::{InputError, Origin, Override, Scene, SceneError, line_of, read_input};
use crate::summary::record::{LIFT_OFF_ERROR_COEFF, MIN_SEGMENTS_PER_RADIUS};
use crate::summary::{FIELDS, RunSummary, Status, Value};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// What is wrong with a suite file.
pub type SuiteError = InputError;

/// What a case must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Expect {
    /// End with one of these statuses, with `reason` in its status reason if given.
    Status {
        /// Allowed statuses.
        any_of: Vec<Status>,
        /// A part of the status reason.
        reason: Option<String>,
    },
    /// Be refused before running, with this text in the error.
    Refused(String),
}

/// One case of a suite.
#[derive(Debug, Clone)]
pub struct Case {
    /// Its name.
    pub name: String,
    /// Why it behaves as expected (printed).
    pub why: String,
    /// Line of its `[[case]]` table.
    pub line: usize,
    /// The scene, or why it was refused.
    pub scene: Result<Scene, SceneError>,
    /// What it must do.
    pub expect: Expect,
}

/// A suite: its cases in file order.
#[derive(Debug, Clone)]
pub struct Suite {
    /// The suite file.
    pub path: PathBuf,
    /// The cases.
    pub cases: Vec<Case>,
}

#[derive(Deserialize)]
struct RawSuite {
    #[serde(default)]
    case: Vec<toml::Spanned<RawCase>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCase {
    name: String,
    #[serde(default)]
    set: Vec<String>,
    expect: Option<Vec<Status>>,
    reason: Option<String>,
    refused: Option<String>,
    #[serde(default)]
    why: String,
}

/// The base scene's sections and `[[case]]`: everything else in a suite file is an error.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSections {
    chain: Option<toml::Spanned<toml::Value>>,
    numerics: Option<toml::Spanned<toml::Value>>,
    output: Option<toml::Spanned<toml::Value>>,
    #[expect(
        dead_code,
        reason = "accepted here so that deny_unknown_fields allows it; RawSuite reads the cases"
    )]
    case: Option<toml::Value>,
}

impl Suite {
    /// Reads a suite file.
    pub fn load(path: &Path) -> Result<Suite, SuiteError> {
        Self::from_text(path, &read_input(path)?)
    }

    /// Parses suite text (named `path` in errors).
    pub fn from_text(path: &Path, text: &str) -> Result<Suite, SuiteError> {
        let at = |offset: usize| Origin::at(path, text, offset);
        let definition = |e: toml::de::Error| InputError::Definition {
            origin: at(e.span().map_or(0, |s| s.start)),
            message: e.message().to_string(),
        };
        let sections = toml::from_str::<RawSections>(text).map_err(definition)?;
        let raw: RawSuite = toml::from_str(text).map_err(definition)?;
        // The base scene alone: the text before the first [[case]] header (found from the
        // parsed case, not by matching lines: a string may hold any text), so that its errors
        // name its keys and lines.
        let first_case = raw.case.first().map_or(text.len(), |c| {
            // The span of an array-of-tables entry starts at its header (toml 0.9); allow one
            // that starts after it.
            let at = c.span().start;
            if text[at..].trim_start().starts_with("[[") {
                at
            } else {
                text[..at].rfind("[[").unwrap_or(at)
            }
        });
        for table in [&sections.chain, &sections.numerics, &sections.output]
            .into_iter()
            .flatten()
        {
            if table.span().start > first_case {
                return Err(InputError::Definition {
                    origin: at(table.span().start),
                    message: "the base scene's tables must come before the first [[case]]".into(),
                });
            }
        }
        let base = &text[..first_case];
        Scene::from_text(path, base, &[])?;
        let mut cases = Vec::new();
        for c in raw.case {
            let origin = at(c.span().start);
            let line = line_of(text, c.span().start);
            let c = c.into_inner();
            let bad = |message: String| InputError::Definition {
                origin: origin.clone(),
                message,
            };
            let expect = match (c.expect, c.refused) {
                (Some(any_of), None) if !any_of.is_empty() => Expect::Status {
                    any_of,
                    reason: c.reason,
                },
                (None, Some(text)) if c.reason.is_none() => Expect::Refused(text),
                _ => {
                    return Err(bad(format!(
                        "case {:?} needs exactly one of expect = [statuses] (with an optional \
                         reason) or refused = \"part of the error\"",
                        c.name
                    )));
                }
            };
            let overrides: Vec<Override> = c
                .set
                .iter()
                .map(|s| Override {
                    text: s.clone(),
                    origin: origin.clone(),
                })
                .collect();
            cases.push(Case {
                scene: Scene::from_text_with(path, base, &overrides),
                name: c.name,
                why: c.why,
                line,
                expect,
            });
        }
        if cases.is_empty() {
            return Err(InputError::Definition {
                origin: at(0),
                message: "no [[case]] in the suite".into(),
            });
        }
        Ok(Suite {
            path: path.to_path_buf(),
            cases,
        })
    }
}

/// The engine's promises for every run, whatever its case: the problems found (empty: kept).
///
/// - No number of the summary is NaN or infinite (a value not measured is missing instead).
/// - Where the run keeps a `t_lo` (it holds it valid), is not `under_resolved` and has at least
///   [`MIN_SEGMENTS_PER_RADIUS`] segments across the radius (where the envelope was measured),
///   the lift-off time lies within the envelope `LIFT_OFF_ERROR_COEFF / (R / ds)`, for a string
///   (with bending the lift-off moves with the stiffness, and `t_lo_theory` is the string's).
pub fn promises(s: &RunSummary) -> Vec<String> {
    let mut out = Vec::new();
    let mut finite = |name: &str, v: f64| {
        if !v.is_finite() {
            out.push(format!("{name} = {v}"));
        }
    };
    // A chain the friction holds at rest has no lift-off to predict (`exact::Friction::holds`).
    let held = s.friction > 0.0 && s.t_lo_theory.is_nan();
    for f in FIELDS {
        match (f.get)(s) {
            Value::Num(Some(_)) if held && f.name.ends_with("_lo_theory") => {}
            Value::Num(Some(v)) => finite(f.name, v),
            Value::Pair(Some(p)) => p.into_iter().for_each(|v| finite(f.name, v)),
            // Local exponents: a pair whose exponent could not be measured is kept as NaN by
            // the fit (`alpha_local`); its time must be finite, its exponent not infinite.
            Value::Rows(rows) => {
                for [tau, a] in rows {
                    finite(f.name, *tau);
                    if a.is_infinite() {
                        finite(f.name, *a);
                    }
                }
            }
            Value::Num(None) | Value::Pair(None) | Value::Text(_) => {}
        }
    }
    // A run keeps a t_lo only where it holds it valid (before any slack or blow-up), and the
    // envelope was measured from MIN_SEGMENTS_PER_RADIUS segments across the radius on.
    if s.status != Status::UnderResolved
        && s.bending == 0.0
        && s.segments_per_radius >= MIN_SEGMENTS_PER_RADIUS
        && let Some(e) = s.t_lo_rel_err
    {
        let bound = LIFT_OFF_ERROR_COEFF / s.segments_per_radius;
        if e.abs() > bound {
            out.push(format!(
                "|t_lo / t_lo_theory - 1| = {:.2e} above the envelope {bound:.2e} at R/ds = {:.1}",
                e.abs(),
                s.segments_per_radius
            ));
        }
    }
    out
}

/// How one case went.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The run's summary (`None`: refused).
    pub summary: Option<RunSummary>,
    /// The refusal's text.
    pub refusal: Option<String>,
    /// What did not go as expected (empty: as expected).
    pub problems: Vec<String>,
}

impl Case {
    /// Judges the case's result: its summary, or `None` where it did not run (refused).
    pub fn judge(&self, summary: Option<RunSummary>) -> Outcome {
        let mut problems = Vec::new();
        let refusal = self.scene.as_ref().err().map(|e| e.to_string());
        match (&self.expect, &summary, &refusal) {
            (Expect::Refused(text), None, Some(err)) => {
                if !err.contains(text.as_str()) {
                    problems.push(format!("refused, but the error does not say {text:?}"));
                }
            }
            (Expect::Refused(_), Some(s), _) => {
                problems.push(format!(
                    "ran (status {}) where it must be refused",
                    s.status.as_str()
                ));
            }
            (Expect::Status { .. }, None, Some(err)) => {
                problems.push(format!("refused where it must run: {err}"));
            }
            (Expect::Status { any_of, reason }, Some(s), _) => {
                if !any_of.contains(&s.status) {
                    let allowed: Vec<&str> = any_of.iter().map(|x| x.as_str()).collect();
                    problems.push(format!(
                        "status {} where {} is expected",
                        s.status.as_str(),
                        allowed.join(" or ")
                    ));
                }
                if let Some(r) = reason
                    && !s.status_reason.contains(r.as_str())
                {
                    problems.push(format!("the status reason does not say {r:?}"));
                }
            }
            (_, None, None) => problems.push("not run".into()),
        }
        if let Some(s) = &summary {
            problems.extend(promises(s));
        }
        Outcome {
            summary,
            refusal,
            problems,
        }
    }
}

/// Runs the cases of `suite` that are not refused on `engine` (all at once) and judges every
/// case, in the suite's order.
pub fn run(suite: &Suite, engine: &Engine) -> Result<Vec<Outcome>, EngineError> {
    let runnable: Vec<usize> = (0..suite.cases.len())
        .filter(|&i| suite.cases[i].scene.is_ok())
        .collect();
    let scenes: Vec<Scene> = runnable
        .iter()
        .map(|&i| *suite.cases[i].scene.as_ref().expect("runnable"))
        .collect();
    let mut summaries: Vec<Option<RunSummary>> = vec![None; suite.cases.len()];
    for (&i, (s, _)) in runnable.iter().zip(engine.run_all(&scenes)?) {
        summaries[i] = Some(s);
    }
    Ok(suite
        .cases
        .iter()
        .zip(summaries)
        .map(|(case, s)| case.judge(s))
        .collect())
}

impl Suite {
    /// Cases that run (not refused before running).
    pub fn runnable(&self) -> usize {
        self.cases.iter().filter(|c| c.scene.is_ok()).count()
    }
}

/// One line of the report: case, status, why, what was measured, wall time, verdict.
pub fn report_line(case: &Case, o: &Outcome) -> String {
    let verdict = if o.problems.is_empty() {
        "as expected".to_string()
    } else {
        format!("UNEXPECTED: {}", o.problems.join("; "))
    };
    match &o.summary {
        Some(s) => {
            let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
            format!(
                "{:<34} {:<22} {} | R/ds {:.1}, t_lo err {}, t* {}, alpha {}, {} steps | {:.2} s | {verdict}",
                case.name,
                s.status.as_str(),
                s.status_reason,
                s.segments_per_radius,
                s.t_lo_rel_err
                    .map_or("-".to_string(), |e| format!("{e:+.1e}")),
                opt(s.t_star),
                opt(s.alpha),
                s.steps,
                s.wall_s
            )
        }
        None => format!(
            "{:<34} {:<22} {} | - | - | {verdict}",
            case.name,
            "refused",
            o.refusal.as_deref().unwrap_or("")
        ),
    }
}
