//! `atwood converge`: error against run time over a ladder of resolutions (work-precision).
//!
//! A converge file is a base scene, as in a scene file, and a `[converge]` table:
//!
//! ```toml
//! [converge]
//! segments_per_length = [100, 200, 400, 800]   # the ladder over the mesh
//! cfl = [0.5]                                  # and over the CFL number (default: the scene's)
//! reference_segments_per_length = 3200         # default: twice the finest
//! ```
//!
//! Every ladder point is run; `t_lo` is compared with the exact value
//! ([`crate::exact::Exact::t_lo`]), `t_star`, `t_kpeak` and `alpha` with a reference run at
//! `reference_segments_per_length` (the finest CFL number of the ladder), as the DiffEqDevTools
//! work-precision convention does with a reference solution. The observed order between two
//! mesh rungs of the same CFL number is `ln(e_k / e_k+1) / ln(n_k+1 / n_k)`.

use crate::run::RunSummary;
use crate::scene::{InputError, Origin, Override, Scene, line_of, read_input};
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
    reference_segments_per_length: Option<u32>,
}

/// One rung of the ladder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rung {
    /// Segments per L.
    pub segments_per_length: u32,
    /// CFL number.
    pub cfl: f64,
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
    /// Rungs, CFL numbers slowest, meshes coarse to fine.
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
        let at = |offset: usize| Origin::File {
            path: path.to_path_buf(),
            line: line_of(text, offset),
        };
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
        if meshes.len() < 2 {
            return Err(bad(
                "converge.segments_per_length needs at least two different meshes".into(),
            ));
        }
        let mut cfls = c.cfl.unwrap_or_else(|| vec![scene.cfl]);
        cfls.sort_by(f64::total_cmp);
        cfls.dedup();
        if cfls.is_empty() {
            return Err(bad("converge.cfl = []: give at least one".into()));
        }
        let finest = *meshes.last().expect("two meshes");
        let reference_spl = c.reference_segments_per_length.unwrap_or(2 * finest);
        if reference_spl <= finest {
            return Err(bad(format!(
                "converge.reference_segments_per_length = {reference_spl} must be finer than the ladder's finest mesh ({finest})"
            )));
        }
        let point = |spl: u32, cfl: f64| -> Result<Scene, ConvergeError> {
            let o = |t: String| Override {
                text: t,
                origin: origin.clone(),
            };
            Ok(Scene::from_text_with(
                path,
                &base,
                &[
                    o(format!("numerics.segments_per_length={spl}")),
                    o(format!("numerics.cfl={cfl:?}")),
                ],
            )?)
        };
        let mut rungs = Vec::new();
        for &cfl in &cfls {
            for &spl in &meshes {
                rungs.push(Rung {
                    segments_per_length: spl,
                    cfl,
                    scene: point(spl, cfl)?,
                });
            }
        }
        let cfl_ref = cfls.iter().copied().fold(f64::INFINITY, f64::min);
        Ok(Ladder {
            path: path.to_path_buf(),
            text: text.to_string(),
            rungs,
            reference: point(reference_spl, cfl_ref)?,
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
    /// CFL number.
    pub cfl: f64,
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
    /// Observed order against the previous mesh of the same CFL number and backend (`NaN` on
    /// the first).
    pub order: [f64; 4],
}

fn value(s: &RunSummary, q: &str) -> Option<f64> {
    match q {
        "t_lo" => s.t_lo,
        "t_star" => s.t_star,
        "t_kpeak" => s.t_kpeak,
        _ => s.alpha,
    }
}

/// The table from the runs of `ladder.rungs` (same order) on `backend`, and the reference run.
pub fn table(
    ladder: &Ladder,
    backend: &str,
    runs: &[RunSummary],
    reference: &RunSummary,
) -> Vec<Row> {
    let mut rows: Vec<Row> = Vec::new();
    for (rung, s) in ladder.rungs.iter().zip(runs) {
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
        let mut order = [f64::NAN; 4];
        if let Some(prev) = rows.last()
            && prev.cfl == rung.cfl
            && prev.backend == backend
            && prev.segments_per_length < rung.segments_per_length
        {
            let ratio = rung.segments_per_length as f64 / prev.segments_per_length as f64;
            for k in 0..4 {
                order[k] = (prev.error[k] / error[k]).ln() / ratio.ln();
            }
        }
        rows.push(Row {
            backend: backend.to_string(),
            segments_per_length: rung.segments_per_length,
            cfl: rung.cfl,
            dt_min: s.dt_min,
            dt_max: s.dt_max,
            steps: s.steps,
            wall_s: s.wall_s,
            status: s.status.as_str().to_string(),
            error,
            order,
        });
    }
    rows
}

/// The table as text: a header, then one line per row.
pub fn format_table(rows: &[Row]) -> String {
    let mut out = format!(
        "{:<7} {:>6} {:>5} {:>19} {:>7} {:>9} {:<15}",
        "backend", "n/L", "cfl", "dt range", "steps", "wall s", "status"
    );
    for q in QUANTITIES {
        out.push_str(&format!(" {:>9} {:>5}", format!("err {q}"), "order"));
    }
    out.push('\n');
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
        out.push_str(&format!(
            "{:<7} {:>6} {:>5.2} {:>9.2e}..{:<8.2e} {:>7} {:>9.2} {:<15}",
            r.backend,
            r.segments_per_length,
            r.cfl,
            r.dt_min,
            r.dt_max,
            r.steps,
            r.wall_s,
            r.status
        ));
        for k in 0..4 {
            out.push_str(&format!(
                " {} {}",
                num(r.error[k], 9, 2, true),
                num(r.order[k], 5, 2, false)
            ));
        }
        out.push('\n');
    }
    out
}
