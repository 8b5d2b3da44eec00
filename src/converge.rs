//! `atwood converge`: error against run time over a ladder of resolutions (work-precision).
//!
//! A converge file is a base scene, as in a scene file, and a `[converge]` table:
//!
//! ```toml
//! [converge]
//! segments_per_length = [100, 200, 400, 800]   # the ladder over the mesh
//! cfl = [0.5]                                  # and over the CFL number (default: the scene's)
//! # dt = [1e-4, 5e-5]                          # or over a fixed step (exclusive with cfl)
//! # scheme = ["shake", "fast_projection"]      # and over schemes (default: the scene's)
//! reference_segments_per_length = 3200         # default: twice the finest (the finest with one mesh)
//! # reference_dt = 1.25e-5                     # with a dt ladder (default: the smallest, a quarter of it on one mesh)
//! # reference_scheme = "shake"                 # (default)
//! ```
//!
//! Rungs run scheme by scheme, step by step (dt largest first, cfl smallest first), mesh by
//! mesh, coarse to fine. Orders are against the next coarser mesh at the same step, else the
//! next larger step on the same mesh. Besides the errors
//! the table of values gives, per rung, `t_star`, `t_kpeak`, `alpha` with its window, the local
//! exponent `-d ln Kbar / d ln(t* - t)` at `t* - t` = 0.01 and 0.002 and `Kbar` at `t* - t` =
//! 0.01 and 0.001 (from the run's `Kbar(t)`, every step, [`study_values`]).
//!
//! Every ladder point is run; `t_lo` is compared with the exact value
//! ([`crate::exact::Exact::t_lo`]), `t_star`, `t_kpeak` and `alpha` with a reference run at
//! `reference_segments_per_length` (the finest CFL number of the ladder), as the DiffEqDevTools
//! work-precision convention does with a reference solution. The observed order between two
//! mesh rungs of the same CFL number is `ln(e_k / e_k+1) / ln(n_k+1 / n_k)`.

use crate::events::series::Recorded;
use crate::run::RunSummary;
use crate::scene::{InputError, Origin, Override, Scene, Scheme, Series, read_input};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What is wrong with a converge file.
pub type ConvergeError = InputError;

#[derive(Deserialize)]
struct RawFile {
    converge: Option<toml::Spanned<RawConverge>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConverge {
    segments_per_length: Vec<u32>,
    cfl: Option<Vec<f64>>,
    dt: Option<Vec<f64>>,
    scheme: Option<Vec<String>>,
    reference_segments_per_length: Option<u32>,
    reference_dt: Option<f64>,
    reference_scheme: Option<String>,
}

/// How a rung chooses its step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// The CFL rule with this number.
    Cfl(f64),
    /// A fixed step (units of `sqrt(L/a)`).
    Dt(f64),
}

impl Step {
    /// The value, and whether it is a fixed step.
    pub fn value(self) -> (f64, bool) {
        match self {
            Step::Cfl(c) => (c, false),
            Step::Dt(d) => (d, true),
        }
    }

    fn override_text(self) -> String {
        match self {
            Step::Cfl(c) => format!("numerics.cfl={c:?}"),
            Step::Dt(d) => format!("numerics.dt={d:?}"),
        }
    }
}

/// One rung of the ladder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rung {
    /// Segments per L.
    pub segments_per_length: u32,
    /// CFL number (`NaN` on a fixed step).
    pub cfl: f64,
    /// How the step is chosen.
    pub step: Step,
    /// The scheme.
    pub scheme: Scheme,
    /// Its scene.
    pub scene: Scene,
}

/// A validated ladder.
#[derive(Debug, Clone)]
pub struct Ladder {
    /// The file.
    pub path: PathBuf,
    /// Its text (stored in the output).
    pub text: String,
    /// Rungs: schemes slowest, then steps (dt largest first, cfl smallest first), meshes
    /// coarse to fine.
    pub rungs: Vec<Rung>,
    /// The reference run's scene.
    pub reference: Scene,
}

impl Ladder {
    /// Reads a converge file.
    pub fn load(path: &Path) -> Result<Ladder, ConvergeError> {
        Self::from_text(path, &read_input(path)?)
    }

    /// Parses converge text (named `path` in errors).
    pub fn from_text(path: &Path, text: &str) -> Result<Ladder, ConvergeError> {
        let at = |offset: usize| Origin::at(path, text, offset);
        let raw: RawFile = toml::from_str(text).map_err(|e| InputError::Definition {
            origin: at(e.span().map_or(0, |s| s.start)),
            message: e.message().to_string(),
        })?;
        // The base scene: the file without its [converge] table.
        let (base, found) = strip_table(text, "converge");
        if let (Some(c), false) = (&raw.converge, found) {
            return Err(InputError::Definition {
                origin: at(c.span().start),
                message: "write the ladder as a [converge] table (header on its own line)".into(),
            });
        }
        let scene = Scene::from_text(path, &base, &[])?;
        let Some(c) = raw.converge else {
            return Err(InputError::Definition {
                origin: at(0),
                message: "no [converge] table: give segments_per_length = [..] (and cfl = [..])"
                    .into(),
            });
        };
        let origin = at(c.span().start);
        let c = c.into_inner();
        let bad = |message: String| InputError::Definition {
            origin: origin.clone(),
            message,
        };
        let mut meshes = c.segments_per_length.clone();
        meshes.sort_unstable();
        meshes.dedup();
        if meshes.is_empty() {
            return Err(bad(
                "converge.segments_per_length = []: give at least one mesh".into(),
            ));
        }
        let mut steps: Vec<Step> = match (c.cfl, c.dt) {
            (Some(_), Some(_)) => {
                return Err(bad(
                    "converge.cfl and converge.dt are both given: a ladder is over one of them"
                        .into(),
                ));
            }
            (None, Some(mut dts)) => {
                // Coarse to fine: largest step first.
                dts.sort_by(|a, b| b.total_cmp(a));
                dts.dedup();
                dts.into_iter().map(Step::Dt).collect()
            }
            (Some(mut cfls), None) => {
                cfls.sort_by(f64::total_cmp);
                cfls.dedup();
                cfls.into_iter().map(Step::Cfl).collect()
            }
            (None, None) => vec![match scene.dt {
                Some(d) => Step::Dt(d),
                None => Step::Cfl(scene.cfl),
            }],
        };
        if steps.is_empty() {
            return Err(bad("converge.cfl (or dt) = []: give at least one".into()));
        }
        // A CFL ladder runs its smallest number first (the table's order since the first
        // ladders); a dt ladder its largest first.
        if matches!(steps[0], Step::Cfl(_)) {
            steps.sort_by(|a, b| a.value().0.total_cmp(&b.value().0));
        }
        let named = |name: &str| {
            Scheme::named(name).ok_or_else(|| {
                bad(format!(
                    "converge: no scheme {name:?}: allowed \"shake\", \"fast_projection\""
                ))
            })
        };
        let mut schemes = match &c.scheme {
            Some(list) => list
                .iter()
                .map(|n| named(n))
                .collect::<Result<Vec<_>, _>>()?,
            None => vec![scene.scheme],
        };
        schemes.sort();
        schemes.dedup();
        if schemes.is_empty() {
            return Err(bad("converge.scheme = []: give at least one".into()));
        }
        if meshes.len() * steps.len() * schemes.len() < 2 {
            return Err(bad(
                "converge needs at least two rungs: give at least two meshes, steps or schemes"
                    .into(),
            ));
        }
        let finest = *meshes.last().expect("a mesh");
        let reference_spl = c
            .reference_segments_per_length
            .unwrap_or(if meshes.len() > 1 { 2 * finest } else { finest });
        // Over several meshes the reference is finer than all; on one mesh it may be that
        // mesh at a finer step.
        if reference_spl < finest || (meshes.len() > 1 && reference_spl == finest) {
            return Err(bad(format!(
                "converge.reference_segments_per_length = {reference_spl} must be finer than the ladder's finest mesh ({finest})"
            )));
        }
        // The reference's step: the finest of the ladder, a quarter of it where the mesh is
        // the same (it must be finer than every rung in something).
        let smallest = steps
            .iter()
            .map(|s| s.value().0)
            .fold(f64::INFINITY, f64::min);
        // A quarter of the smallest step on the finest mesh: the error of an order-2 rung
        // against it is then 15/16 of its own, not 3/4 (as at half).
        let finer = if reference_spl == finest {
            0.25 * smallest
        } else {
            smallest
        };
        let reference_step = match (steps[0], c.reference_dt) {
            (Step::Dt(_), Some(d)) => Step::Dt(d),
            (Step::Dt(_), None) => Step::Dt(finer),
            (Step::Cfl(_), Some(_)) => {
                return Err(bad("converge.reference_dt goes with a dt ladder".into()));
            }
            (Step::Cfl(_), None) => Step::Cfl(finer),
        };
        if reference_spl == finest
            && steps
                .iter()
                .any(|s| s.value().0 <= reference_step.value().0)
        {
            return Err(bad(format!(
                "converge.reference_segments_per_length = {reference_spl} is the finest mesh ({finest}): the reference step must be smaller than every rung's"
            )));
        }
        let reference_scheme = match &c.reference_scheme {
            Some(n) => named(n)?,
            None => Scheme::Shake,
        };
        let point = |spl: u32, step: Step, scheme: Scheme| -> Result<Scene, ConvergeError> {
            let o = |t: String| Override {
                text: t,
                origin: origin.clone(),
            };
            Ok(Scene::from_text_with(
                path,
                &base,
                &[
                    o(format!("numerics.segments_per_length={spl}")),
                    o(step.override_text()),
                    o(format!("numerics.scheme={:?}", scheme.name())),
                ],
            )?)
        };
        let mut rungs = Vec::new();
        for &scheme in &schemes {
            for &step in &steps {
                for &spl in &meshes {
                    // Kbar(t) at every step, for the table of values (not the reference's).
                    let mut scene = point(spl, step, scheme)?;
                    scene.output.request(Series::Kbar);
                    scene.output.interval = 0.0;
                    rungs.push(Rung {
                        segments_per_length: spl,
                        cfl: match step {
                            Step::Cfl(c) => c,
                            Step::Dt(_) => f64::NAN,
                        },
                        step,
                        scheme,
                        scene,
                    });
                }
            }
        }
        Ok(Ladder {
            path: path.to_path_buf(),
            text: text.to_string(),
            rungs,
            reference: point(reference_spl, reference_step, reference_scheme)?,
        })
    }
}

/// `text` without the table `[name]` (its header line, `[ name ]` spacing and a trailing
/// comment allowed, and its lines up to the next table header), and whether it was found.
fn strip_table(text: &str, name: &str) -> (String, bool) {
    let mut out = String::new();
    let (mut skipping, mut found) = (false, false);
    for l in text.lines() {
        let t = l.trim_start();
        if let Some(rest) = t.strip_prefix('[') {
            let head = rest.split(']').next().unwrap_or("");
            skipping = !rest.starts_with('[') && head.trim() == name;
            found |= skipping;
        }
        // Keep the line count: errors in the base scene name the file's lines.
        out.push_str(if skipping { "" } else { l });
        out.push('\n');
    }
    (out, found)
}

/// The measured quantities of the table.
pub const QUANTITIES: [&str; 4] = ["t_lo", "t_star", "t_kpeak", "alpha"];

/// One row of the work-precision table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// `cpu` or `gpu`.
    pub backend: String,
    /// Segments per L.
    pub segments_per_length: u32,
    /// CFL number (`NaN` on a fixed step).
    pub cfl: f64,
    /// The fixed step (`NaN` with the CFL rule).
    pub dt: f64,
    /// The scheme's name.
    pub scheme: String,
    /// Smallest step.
    pub dt_min: f64,
    /// Largest step.
    pub dt_max: f64,
    /// Steps.
    pub steps: u64,
    /// Wall time of the run (s).
    pub wall_s: f64,
    /// Status of the run.
    pub status: String,
    /// `|q - q_ref| / |q_ref|` for each of [`QUANTITIES`] (`NaN` where not measured).
    pub error: [f64; 4],
    /// Observed order against the next coarser mesh at the same step (order in `ds`), else the
    /// next larger step on the same mesh (order in the step), of the same scheme and backend;
    /// `NaN` where there is none.
    pub order: [f64; 4],
    /// The values of [`VALUES`] (`NaN` where not measured; [`study_values`]).
    pub values: [f64; 9],
}

impl Row {
    /// The step as printed: the fixed step, or the CFL number.
    pub fn step_text(&self) -> String {
        if self.dt.is_finite() {
            format!("{:.2e}", self.dt)
        } else {
            format!("{:.2}", self.cfl)
        }
    }
}

/// The columns of the table of values: `t_star`, `t_kpeak`, `alpha` and its window, the local
/// exponent at `t* - t` = 0.01 and 0.002, and `Kbar_6` at `t* - t` = 0.01 and 0.001.
pub const VALUES: [&str; 9] = [
    "t_star",
    "t_kpeak",
    "alpha",
    "alpha_from",
    "alpha_to",
    "alpha_local_0.01",
    "alpha_local_0.002",
    "kbar_0.01",
    "kbar_0.001",
];

/// The distances `t* - t` of the local exponents in [`VALUES`].
pub const LOCAL_AT: [f64; 2] = [0.01, 0.002];
/// The distances `t* - t` of `Kbar` in [`VALUES`].
pub const KBAR_AT: [f64; 2] = [0.01, 0.001];

/// The values of a run for the table ([`VALUES`]), from its summary and its `Kbar(t)`: the
/// local exponent at `t* - t = tau` is `tau d ln Kbar / dt` there, the slope of the
/// least-squares cubic through `ln Kbar` over the samples within
/// [`crate::events::snap::DERIVATIVE_SPAN_TO_TSTAR`]` tau` (the smoothing of the engine's own
/// local exponents); `Kbar` at `t* - t` is interpolated linearly in `ln Kbar`. `NaN` where the
/// run has no `t*`, or its samples do not reach around `t* - tau`.
pub fn study_values(s: &RunSummary, rec: Option<&Recorded>) -> [f64; 9] {
    let o = |v: Option<f64>| v.unwrap_or(f64::NAN);
    let w = s.alpha_window;
    let mut out = [
        o(s.t_star),
        o(s.t_kpeak),
        o(s.alpha),
        o(w.map(|w| w[0])),
        o(w.map(|w| w[1])),
        f64::NAN,
        f64::NAN,
        f64::NAN,
        f64::NAN,
    ];
    let (Some(t_star), Some(rec)) = (s.t_star, rec) else {
        return out;
    };
    let Some((_, k)) = rec.scalars.iter().find(|(x, _)| *x == Series::Kbar) else {
        return out;
    };
    let t = &rec.t;
    for (j, tau) in LOCAL_AT.into_iter().enumerate() {
        let t0 = t_star - tau;
        let hw = crate::events::snap::DERIVATIVE_SPAN_TO_TSTAR * tau;
        let pts: Vec<(f64, f64)> = t
            .iter()
            .zip(k)
            .filter(|(ti, ki)| (**ti - t0).abs() <= hw && **ki > 0.0)
            .map(|(ti, ki)| (ti - t0, ki.ln()))
            .collect();
        let (before, after) = (
            pts.iter().filter(|p| p.0 < 0.0).count(),
            pts.iter().filter(|p| p.0 > 0.0).count(),
        );
        if before >= 2 && after >= 2 {
            out[5 + j] = tau * crate::events::snap::cubic_slope_at_zero(&pts);
        }
    }
    for (j, tau) in KBAR_AT.into_iter().enumerate() {
        let t0 = t_star - tau;
        let i = t.partition_point(|&x| x < t0);
        if i > 0 && i < t.len() && k[i - 1] > 0.0 && k[i] > 0.0 {
            let f = (t0 - t[i - 1]) / (t[i] - t[i - 1]);
            out[7 + j] = (k[i - 1].ln() + f * (k[i].ln() - k[i - 1].ln())).exp();
        }
    }
    out
}

fn value(s: &RunSummary, q: &str) -> Option<f64> {
    match q {
        "t_lo" => s.t_lo,
        "t_star" => s.t_star,
        "t_kpeak" => s.t_kpeak,
        _ => s.alpha,
    }
}

/// The table from the runs of `ladder.rungs` (same order) on `backend`, with their recorded
/// `Kbar(t)` where given (`recs`, same order; without it the table of values has only the
/// summary's), and the reference run.
pub fn table(
    ladder: &Ladder,
    backend: &str,
    runs: &[RunSummary],
    recs: &[Option<Recorded>],
    reference: &RunSummary,
) -> Vec<Row> {
    let mut rows: Vec<Row> = Vec::new();
    for (i, (rung, s)) in ladder.rungs.iter().zip(runs).enumerate() {
        let mut error = [f64::NAN; 4];
        for (k, q) in QUANTITIES.iter().enumerate() {
            let exact = if *q == "t_lo" {
                Some(s.t_lo_theory)
            } else {
                value(reference, q)
            };
            if let (Some(v), Some(r)) = (value(s, q), exact) {
                error[k] = ((v - r) / r).abs();
            }
        }
        let (step, fixed) = rung.step.value();
        rows.push(Row {
            backend: backend.to_string(),
            segments_per_length: rung.segments_per_length,
            cfl: rung.cfl,
            dt: if fixed { step } else { f64::NAN },
            scheme: rung.scheme.name().to_string(),
            dt_min: s.dt_min,
            dt_max: s.dt_max,
            steps: s.steps,
            wall_s: s.wall_s,
            status: s.status.as_str().to_string(),
            error,
            order: [f64::NAN; 4],
            values: study_values(s, recs.get(i).and_then(Option::as_ref)),
        });
    }
    // Orders: against the next coarser mesh at the same step, else the next larger step on
    // the same mesh (same scheme and backend).
    let step = |r: &Row| if r.dt.is_finite() { r.dt } else { r.cfl };
    for j in 0..rows.len() {
        let same = |r: &Row| r.backend == rows[j].backend && r.scheme == rows[j].scheme;
        let coarser_mesh = rows
            .iter()
            .filter(|r| {
                same(r)
                    && step(r) == step(&rows[j])
                    && r.segments_per_length < rows[j].segments_per_length
            })
            .max_by_key(|r| r.segments_per_length);
        let larger_step = rows
            .iter()
            .filter(|r| {
                same(r)
                    && r.segments_per_length == rows[j].segments_per_length
                    && step(r) > step(&rows[j])
            })
            .min_by(|a, b| step(a).total_cmp(&step(b)));
        let (prev, ratio) = match (coarser_mesh, larger_step) {
            (Some(p), _) => (
                p.error,
                rows[j].segments_per_length as f64 / p.segments_per_length as f64,
            ),
            (None, Some(p)) => (p.error, step(p) / step(&rows[j])),
            (None, None) => continue,
        };
        for k in 0..4 {
            rows[j].order[k] = (prev[k] / rows[j].error[k]).ln() / ratio.ln();
        }
    }
    rows
}

/// The table as text: a header, then one line per row.
pub fn format_table(rows: &[Row]) -> String {
    let fixed = rows.iter().any(|r| r.dt.is_finite());
    let mut out = format!(
        "{:<7} {:>6} {:>8} {:>19} {:>7} {:>9} {:<15}",
        "backend",
        "n/L",
        if fixed { "dt" } else { "cfl" },
        "dt range",
        "steps",
        "wall s",
        "status"
    );
    for q in QUANTITIES {
        out.push_str(&format!(" {:>9} {:>5}", format!("err {q}"), "order"));
    }
    out.push_str(" scheme\n");
    let num = |v: f64, w: usize, p: usize, exp: bool| {
        if v.is_finite() {
            if exp {
                format!("{v:>w$.p$e}")
            } else {
                format!("{v:>w$.p$}")
            }
        } else {
            format!("{:>w$}", "-")
        }
    };
    for r in rows {
        let step = format!("{:>8}", r.step_text());
        out.push_str(&format!(
            "{:<7} {:>6} {step} {:>9.2e}..{:<8.2e} {:>7} {:>9.2} {:<15}",
            r.backend, r.segments_per_length, r.dt_min, r.dt_max, r.steps, r.wall_s, r.status
        ));
        for k in 0..4 {
            out.push_str(&format!(
                " {} {}",
                num(r.error[k], 9, 2, true),
                num(r.order[k], 5, 2, false)
            ));
        }
        out.push_str(&format!(" {}\n", r.scheme));
    }
    out
}

/// The table of values as text ([`VALUES`]; `-` where not measured).
pub fn format_values(rows: &[Row]) -> String {
    let mut out = format!(
        "{:<7} {:<15} {:>6} {:>8} {:<15} {:>9} {:>9} {:>6} {:>17} {:>8} {:>8} {:>9} {:>9}\n",
        "backend",
        "scheme",
        "n/L",
        "dt|cfl",
        "status",
        "t_star",
        "t_kpeak",
        "alpha",
        "window",
        "a(0.01)",
        "a(0.002)",
        "K(0.01)",
        "K(0.001)"
    );
    let f = |v: f64, p: usize| {
        if v.is_finite() {
            format!("{v:.p$}")
        } else {
            "-".into()
        }
    };
    for r in rows {
        let v = &r.values;
        let step = r.step_text();
        out.push_str(&format!(
            "{:<7} {:<15} {:>6} {:>8} {:<15} {:>9} {:>9} {:>6} {:>17} {:>8} {:>8} {:>9} {:>9}\n",
            r.backend,
            r.scheme,
            r.segments_per_length,
            step,
            r.status,
            f(v[0], 5),
            f(v[1], 5),
            f(v[2], 3),
            format!("{}..{}", f(v[3], 4), f(v[4], 4)),
            f(v[5], 3),
            f(v[6], 3),
            f(v[7], 1),
            f(v[8], 1)
        ));
    }
    out
}
