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

use crate::engine::{Engine, EngineError};
use crate::events::series::Recorded;
use crate::scene::{InputError, Origin, Override, Scene, Scheme, Series, read_input};
use crate::store::{Attr, Group, Provenance, StoreError, encode, root};
use crate::summary::RunSummary;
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

/// Builds the error of a `[converge]` table from its message.
type Bad<'a> = dyn Fn(String) -> InputError + 'a;
/// A ladder's meshes, steps and schemes.
type Axes = (Vec<u32>, Vec<Step>, Vec<Scheme>);

impl RawConverge {
    /// The ladder's axes: meshes coarse to fine, steps (dt largest first, cfl smallest first;
    /// the scene's own without a list), schemes; each sorted, without repeats, not empty.
    fn axes(&self, scene: &Scene, bad: &Bad) -> Result<Axes, ConvergeError> {
        let mut meshes = self.segments_per_length.clone();
        meshes.sort_unstable();
        meshes.dedup();
        if meshes.is_empty() {
            return Err(bad(
                "converge.segments_per_length = []: give at least one mesh".into(),
            ));
        }
        let steps: Vec<Step> = match (&self.cfl, &self.dt) {
            (Some(_), Some(_)) => {
                return Err(bad(
                    "converge.cfl and converge.dt are both given: a ladder is over one of them"
                        .into(),
                ));
            }
            (None, Some(dts)) => {
                // Coarse to fine: largest step first.
                let mut dts = dts.clone();
                dts.sort_by(|a, b| b.total_cmp(a));
                dts.dedup();
                dts.into_iter().map(Step::Dt).collect()
            }
            (Some(cfls), None) => {
                // A CFL ladder runs its smallest number first (the table's order since the
                // first ladders).
                let mut cfls = cfls.clone();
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
        let mut schemes = match &self.scheme {
            Some(list) => list
                .iter()
                .map(|n| scheme_named(n, bad))
                .collect::<Result<Vec<_>, _>>()?,
            None => vec![scene.scheme],
        };
        schemes.sort();
        schemes.dedup();
        if schemes.is_empty() {
            return Err(bad("converge.scheme = []: give at least one".into()));
        }
        Ok((meshes, steps, schemes))
    }

    /// The reference run's mesh, step and scheme: by default twice the finest mesh (the finest
    /// itself with one mesh) at the smallest step, a quarter of it on the finest mesh (it must
    /// be finer than every rung in something), with SHAKE.
    fn reference(
        &self,
        meshes: &[u32],
        steps: &[Step],
        bad: &Bad,
    ) -> Result<(u32, Step, Scheme), ConvergeError> {
        let finest = *meshes.last().expect("a mesh");
        let reference_spl = self
            .reference_segments_per_length
            .unwrap_or(if meshes.len() > 1 { 2 * finest } else { finest });
        // Over several meshes the reference is finer than all; on one mesh it may be that
        // mesh at a finer step.
        if reference_spl < finest || (meshes.len() > 1 && reference_spl == finest) {
            return Err(bad(format!(
                "converge.reference_segments_per_length = {reference_spl} must be finer than the ladder's finest mesh ({finest})"
            )));
        }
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
        let reference_step = match (steps[0], self.reference_dt) {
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
        let reference_scheme = match &self.reference_scheme {
            Some(n) => scheme_named(n, bad)?,
            None => Scheme::Shake,
        };
        Ok((reference_spl, reference_step, reference_scheme))
    }
}

/// The scheme of a name in a `[converge]` table.
fn scheme_named(name: &str, bad: &Bad) -> Result<Scheme, ConvergeError> {
    Scheme::named(name).ok_or_else(|| {
        bad(format!(
            "converge: no scheme {name:?}: allowed \"shake\", \"fast_projection\""
        ))
    })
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
        let (meshes, steps, schemes) = c.axes(&scene, &bad)?;
        if meshes.len() * steps.len() * schemes.len() < 2 {
            return Err(bad(
                "converge needs at least two rungs: give at least two meshes, steps or schemes"
                    .into(),
            ));
        }
        let (reference_spl, reference_step, reference_scheme) =
            c.reference(&meshes, &steps, &bad)?;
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

/// How a scene steps, as the reports print it: `cfl 0.5, shake` or `dt 1e-4, shake`.
pub fn step_text(s: &Scene) -> String {
    match s.dt {
        Some(dt) => format!("dt {dt:e}, {}", s.scheme.name()),
        None => format!("cfl {}, {}", s.cfl, s.scheme.name()),
    }
}

/// A ladder run: the rows of every backend, the reference run and where the rows came from.
#[derive(Debug, Clone)]
pub struct Converged {
    /// The rows: the CPU path's first, then the GPU path's.
    pub rows: Vec<Row>,
    /// The reference run (on the CPU path).
    pub reference: RunSummary,
    /// How the reference stepped ([`step_text`]).
    pub reference_step: String,
    /// What the file's root attributes record.
    pub provenance: Provenance,
}

impl Converged {
    /// Why errors against the reference are not defined, where they are not: the reference run
    /// failed, or measured no `t*` where a rung did.
    pub fn reference_warning(&self) -> Option<String> {
        let r = &self.reference;
        (!r.status.is_good()
            || (r.t_star.is_none() && self.rows.iter().any(|x| x.values[0].is_finite())))
        .then(|| {
            format!(
                "warning: the reference run ended {} ({}): errors against it are not defined where it measured nothing",
                r.status.as_str(),
                r.status_reason
            )
        })
    }

    /// One line on the reference run and its values.
    pub fn reference_line(&self) -> String {
        let r = &self.reference;
        let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.9}"));
        format!(
            "reference ({} per L, {}): status {}, t_lo {}, t_star {}, t_kpeak {}, alpha {}; t_lo's error is against the exact {:.9}",
            r.segments_per_length,
            self.reference_step,
            r.status.as_str(),
            opt(r.t_lo),
            opt(r.t_star),
            opt(r.t_kpeak),
            opt(r.alpha),
            r.t_lo_theory
        )
    }
}

/// Runs `ladder`: its rungs on `cpu` (if given) together with the reference run on `cpu` or,
/// without it, on the CPU path with `threads` workers, then its rungs on `gpu` (if given) one at
/// a time, so that the wall time of a run is its own. The GPU engine is made by the caller
/// before this starts (without one the command fails before any run).
pub fn run(
    ladder: &Ladder,
    cpu: Option<&Engine>,
    gpu: Option<&Engine>,
    threads: Option<usize>,
) -> Result<Converged, EngineError> {
    let own;
    let reference_engine = match cpu {
        Some(e) => e,
        None => {
            own = Engine::cpu(threads)?;
            &own
        }
    };
    // The CPU rungs and the reference together; each run's wall time is its own: one run per
    // worker, no lane groups (rungs on one chain, a cfl ladder, would share one and its time).
    let mut scenes: Vec<Scene> = Vec::new();
    if cpu.is_some() {
        scenes.extend(ladder.rungs.iter().map(|r| r.scene));
    }
    scenes.push(ladder.reference);
    let mut done = reference_engine.clone().with_lanes(None).run_all(&scenes)?;
    let (reference, _) = done.pop().expect("the reference run");
    let mut rows = Vec::new();
    let mut provenance = Provenance::default();
    if cpu.is_some() {
        let (s, recs): (Vec<RunSummary>, Vec<Option<Recorded>>) = done.into_iter().unzip();
        rows.extend(table(ladder, "cpu", &s, &recs, &reference));
    }
    if let Some(engine) = gpu {
        let (mut s, mut recs) = (Vec::new(), Vec::new());
        for r in &ladder.rungs {
            let (x, rec) = engine.run_all(&[r.scene])?.pop().expect("one run");
            s.push(x);
            recs.push(rec);
        }
        rows.extend(table(ladder, engine.name(), &s, &recs, &reference));
        provenance = engine.provenance();
        if cpu.is_some() {
            provenance.backend = "cpu and gpu (see /converge/backend)".into();
        }
    }
    Ok(Converged {
        rows,
        reference,
        reference_step: step_text(&ladder.reference),
        provenance,
    })
}

/// The HDF5 file of a work-precision table (`atwood converge --out`): root attributes as for a
/// sweep (with the converge file's text as `converge`), `/converge/COLUMN` one dataset per
/// column over the rows (`error_Q` and `order_Q` for each measured quantity, `value_V` for each
/// of [`VALUES`]), and `/converge/reference` attributes naming the reference run (mesh, step,
/// status) and its values.
pub fn converge_file(text: &str, c: &Converged) -> Result<Vec<u8>, StoreError> {
    let rows = &c.rows;
    let mut file = root("converge", text, &c.provenance);
    let mut g = Group::new("converge");
    let col = |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let texts = |f: &dyn Fn(&Row) -> &str| rows.iter().map(|r| f(r).to_string()).collect();
    g.texts(
        "backend",
        texts(&|r| &r.backend),
        "",
        "path that computed the row: cpu or gpu",
    );
    g.texts("status", texts(&|r| &r.status), "", "status of the run");
    g.texts(
        "scheme",
        texts(&|r| &r.scheme),
        "",
        "time-stepping scheme: shake or fast_projection",
    );
    for (name, data, units, d) in [
        (
            "segments_per_length",
            col(&|r| r.segments_per_length as f64),
            "1/L",
            "segments per L",
        ),
        (
            "cfl",
            col(&|r| r.cfl),
            "1",
            "CFL number c dt / ds (NaN: a fixed step)",
        ),
        (
            "dt",
            col(&|r| r.dt),
            "sqrt(L/a)",
            "fixed step (NaN: the CFL rule)",
        ),
        ("dt_min", col(&|r| r.dt_min), "sqrt(L/a)", "smallest step"),
        ("dt_max", col(&|r| r.dt_max), "sqrt(L/a)", "largest step"),
        ("steps", col(&|r| r.steps as f64), "1", "time steps"),
        (
            "wall_s",
            col(&|r| r.wall_s),
            "s",
            "wall-clock time of the run",
        ),
    ] {
        g.column(name, data, units, d);
    }
    for (k, q) in QUANTITIES.iter().enumerate() {
        let what = if *q == "t_lo" {
            "the exact value"
        } else {
            "the reference run"
        };
        g.column(
            &format!("error_{q}"),
            col(&|r| r.error[k]),
            "1",
            &format!("|{q} - {q}_ref| / |{q}_ref| against {what} (NaN: not measured)"),
        );
        g.column(
            &format!("order_{q}"),
            col(&|r| r.order[k]),
            "1",
            &format!(
                "observed order of {q} against the previous rung of the same scheme: a coarser mesh at the same step, or a larger step on the same mesh (NaN: none)"
            ),
        );
    }
    for (k, (units, d)) in VALUE_META.into_iter().enumerate() {
        g.column(
            &format!("value_{}", VALUES[k]),
            col(&|r| r.values[k]),
            units,
            &format!("{d} (NaN: not measured)"),
        );
    }
    g.indices("row", rows.len() as u64, "row index: one run of the study");
    g.name_dims(|_| vec!["row".into()]);
    let reference = &c.reference;
    let mut rg = Group::new("reference");
    rg.attr(
        "segments_per_length",
        Attr::Text(reference.segments_per_length.to_string()),
    );
    rg.attr("status", Attr::Text(reference.status.as_str().into()));
    rg.attr("step", Attr::Text(c.reference_step.clone()));
    for q in QUANTITIES {
        let v = value(reference, q);
        rg.attr(q, Attr::Text(v.map_or("none".into(), |v| format!("{v:?}"))));
    }
    g.add(rg);
    file.add(g);
    encode(file)
}

/// Units and description of each of [`VALUES`], in order.
const VALUE_META: [(&str, &str); 9] = [
    ("sqrt(L/a)", "snapping time (p = 6 fit)"),
    ("sqrt(L/a)", "time of the first maximum of Kbar_6"),
    ("1", "exponent of Kbar_6 ~ (t* - t)^-alpha"),
    ("sqrt(L/a)", "start of the fit window"),
    ("sqrt(L/a)", "end of the fit window"),
    (
        "1",
        "local exponent -d ln Kbar_6 / d ln(t* - t) at t* - t = 0.01",
    ),
    (
        "1",
        "local exponent -d ln Kbar_6 / d ln(t* - t) at t* - t = 0.002",
    ),
    ("1", "Kbar_6 at t* - t = 0.01"),
    ("1", "Kbar_6 at t* - t = 0.001"),
];
