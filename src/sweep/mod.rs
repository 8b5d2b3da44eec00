//! Sweeps: a base scene and axes over scene keys; the grid is the product of the axes.
//!
//! ```toml
//! [chain]                     # the base scene, as in a scene file
//! pi2 = 0.15915494309189535
//! [numerics]
//! segments_per_length = 200
//!
//! [[sweep.axis]]              # the first axis varies slowest
//! key = "chain.pi2"
//! log = [0.02, 2.0]           # or lin = [from, to]; with n points
//! n = 8
//!
//! [[sweep.axis]]
//! key = "chain.pi3"
//! values = [0, 1, 2, 3]       # an explicit list
//!
//! [sweep]
//! fields = ["t_lo", "t_star"] # summary fields to store (default: all)
//! ```
//!
//! Every grid point is validated as a scene before anything runs; an error names the sweep
//! file, the line of the axis, the key and the allowed range.

pub mod exec;
pub mod file;
pub mod journal;
pub mod results;
pub mod shard;
pub mod slurm;

use crate::scene::{Origin, Override, Scene, SceneError};
use crate::summary::field;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// Scene keys an axis may sweep (the numeric ones).
pub const SWEEPABLE_KEYS: [&str; 11] = [
    "chain.pi2",
    "chain.pi3",
    "chain.pulled_length",
    "chain.bending",
    "drive.mass_ratio",
    "contact.friction",
    "numerics.segments_per_length",
    "numerics.cfl",
    "numerics.t_end",
    "numerics.t_lo_rtol",
    "numerics.t_star_rtol",
];

/// Fewest and most points of one axis; most runs of one sweep.
pub const MAX_AXIS_POINTS: u32 = 100_000;
/// Most runs of one sweep.
pub const MAX_RUNS: usize = 10_000_000;

/// What is wrong with a sweep file.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The file could not be read.
    #[error("{path}: cannot read: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The base scene or a grid point is not a valid scene.
    #[error("{0}")]
    Scene(#[from] SceneError),
    /// Something in `[sweep]` is wrong.
    #[error("{origin}: {message}")]
    Definition {
        /// File and line.
        origin: Origin,
        /// What and what is allowed.
        message: String,
    },
}

#[derive(Debug, Deserialize)]
struct RawFile {
    sweep: Option<RawSweep>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSweep {
    #[serde(default)]
    axis: Vec<Spanned<RawAxis>>,
    fields: Option<Vec<Spanned<String>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAxis {
    key: Spanned<String>,
    lin: Option<[f64; 2]>,
    log: Option<[f64; 2]>,
    n: Option<u32>,
    values: Option<Vec<f64>>,
}

/// One axis of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The scene key, `section.key`.
    pub key: String,
    /// Its values, in order.
    pub values: Vec<f64>,
    /// Line of the axis in the sweep file.
    pub line: usize,
}

/// A validated sweep: the scenes of all grid points.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The sweep file.
    pub path: PathBuf,
    /// Its full text (stored in the output).
    pub text: String,
    /// The axes, first varying slowest.
    pub axes: Vec<Axis>,
    /// Summary fields to store.
    pub fields: Vec<String>,
    /// The scene of every run, in grid order (row-major over the axes).
    pub runs: Vec<Scene>,
}

/// Writes an axis value as TOML: integers without a fraction (so that integer keys accept
/// them), others in full precision.
fn toml_number(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v:?}")
    }
}

impl Sweep {
    /// Reads and validates a sweep file.
    pub fn load(path: &Path) -> Result<Sweep, SweepError> {
        let text = std::fs::read_to_string(path).map_err(|e| SweepError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_text(path, &text)
    }

    /// Parses and validates sweep text (named `path` in errors).
    pub fn from_text(path: &Path, text: &str) -> Result<Sweep, SweepError> {
        // The base scene first: its errors name its keys.
        Scene::from_text(path, text, &[])?;
        let at = |offset: usize| Origin::at(path, text, offset);
        let raw: RawFile = toml::from_str(text).map_err(|e| SweepError::Definition {
            origin: at(e.span().map_or(0, |s| s.start)),
            message: e.message().to_string(),
        })?;
        let raw = raw.sweep.unwrap_or(RawSweep {
            axis: Vec::new(),
            fields: None,
        });
        let mut axes = Vec::new();
        for a in raw.axis {
            let origin = at(a.span().start);
            let a = a.into_inner();
            let bad = |message: String| SweepError::Definition {
                origin: origin.clone(),
                message,
            };
            let key = a.key.into_inner();
            if !SWEEPABLE_KEYS.contains(&key.as_str()) {
                return Err(bad(format!(
                    "sweep.axis key {key:?} cannot be swept: allowed {}",
                    SWEEPABLE_KEYS.join(", ")
                )));
            }
            if axes.iter().any(|x: &Axis| x.key == key) {
                return Err(bad(format!("sweep.axis key {key:?} appears twice")));
            }
            let values = match (a.lin, a.log, a.values, a.n) {
                (Some([lo, hi]), None, None, Some(n)) | (None, Some([lo, hi]), None, Some(n)) => {
                    if !(1..=MAX_AXIS_POINTS).contains(&n) {
                        return Err(bad(format!(
                            "sweep.axis n = {n} is out of range: allowed [1, {MAX_AXIS_POINTS}]"
                        )));
                    }
                    let log = a.log.is_some();
                    let which = if log { "log" } else { "lin" };
                    if !(lo.is_finite() && hi.is_finite()) {
                        return Err(bad(format!(
                            "sweep.axis {which} = [{lo}, {hi}] for {key}: both ends must be finite numbers"
                        )));
                    }
                    if log && !(lo > 0.0 && hi > 0.0) {
                        return Err(bad(format!(
                            "sweep.axis log = [{lo}, {hi}]: both ends must be > 0"
                        )));
                    }
                    (0..n)
                        .map(|k| {
                            let f = if n == 1 {
                                0.0
                            } else {
                                k as f64 / (n - 1) as f64
                            };
                            if k + 1 == n && n > 1 {
                                hi // exactly the end given, not exp(ln hi)
                            } else if log {
                                (lo.ln() + f * (hi.ln() - lo.ln())).exp()
                            } else {
                                lo + f * (hi - lo)
                            }
                        })
                        .collect()
                }
                (None, None, Some(v), None) if !v.is_empty() => {
                    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                        return Err(bad(format!(
                            "sweep.axis values for {key} holds {x}: every value must be a finite number"
                        )));
                    }
                    v
                }
                _ => {
                    return Err(bad(
                        "sweep.axis needs exactly one of lin = [from, to] with n, \
                         log = [from, to] with n, or a non-empty values = [...]"
                            .into(),
                    ));
                }
            };
            let line = match &origin {
                Origin::File { line, .. } => *line,
                _ => 0,
            };
            axes.push(Axis { key, values, line });
        }
        let fields = match raw.fields {
            None => Vec::new(),
            Some(list) => {
                let mut out = Vec::new();
                for f in list {
                    let origin = at(f.span().start);
                    let name = f.into_inner();
                    if field(&name).is_none() {
                        return Err(SweepError::Definition {
                            origin,
                            message: format!("sweep.fields has no summary field {name:?}"),
                        });
                    }
                    out.push(name);
                }
                out
            }
        };
        let n_runs: usize = axes.iter().map(|a| a.values.len()).product();
        if n_runs > MAX_RUNS {
            return Err(SweepError::Definition {
                origin: at(0),
                message: format!("{n_runs} runs: at most {MAX_RUNS} allowed"),
            });
        }
        let mut runs = Vec::with_capacity(n_runs);
        for index in 0..n_runs {
            let overrides: Vec<Override> = grid_point(&axes, index)
                .iter()
                .zip(&axes)
                .map(|(&v, a)| Override {
                    text: format!("{}={}", a.key, toml_number(v)),
                    origin: Origin::File {
                        path: path.to_path_buf(),
                        line: a.line,
                    },
                })
                .collect();
            runs.push(Scene::from_text_with(path, text, &overrides)?);
        }
        Ok(Sweep {
            path: path.to_path_buf(),
            text: text.to_string(),
            axes,
            fields,
            runs,
        })
    }

    /// The axes as `key (points)`, comma-separated.
    pub fn describe_axes(&self) -> String {
        let axes: Vec<String> = self
            .axes
            .iter()
            .map(|a| format!("{} ({})", a.key, a.values.len()))
            .collect();
        axes.join(", ")
    }

    /// Shape of the grid (the axes' lengths; `[1]` without axes).
    pub fn shape(&self) -> Vec<usize> {
        if self.axes.is_empty() {
            vec![1]
        } else {
            self.axes.iter().map(|a| a.values.len()).collect()
        }
    }

    /// Estimated cost of the sweep with `threads` runs in flight ([`Estimate`]). Steps are
    /// estimated as `t_end sqrt(T) / (cfl ds)` with the tension `T = 1.6 (1 + pi3) L_end` (the
    /// reference scene's mean over a run to past the snap), or `t_end / dt` for a fixed step.
    pub fn estimate(&self, threads: usize) -> Estimate {
        let mut e = Estimate::default();
        let mut largest = 0.0f64;
        let mut series = 0.0;
        let fields = crate::summary::FIELDS.len() as f64;
        for s in &self.runs {
            let (nodes, steps) = nodes_and_steps(s);
            let n = s.segments_per_length as f64;
            e.node_steps += run_cost(s);
            largest = largest.max(nodes);
            // The summary (a column and a grid copy of each field), then the series asked for.
            e.output_bytes += 16.0 * fields + 64.0;
            let out = &s.output;
            let scalars = crate::events::series::scalar_series()
                .filter(|&x| out.wants(x))
                .count() as f64;
            if scalars > 0.0 {
                let samples = if out.interval > 0.0 {
                    s.t_end / out.interval
                } else {
                    steps
                };
                series += 8.0 * (scalars + 1.0) * samples;
            }
            if out.wants(crate::scene::Series::Shape) && out.shape_interval > 0.0 {
                series += 16.0 * nodes * (s.t_end / out.shape_interval + 1.0);
            }
            if out.wants(crate::scene::Series::Collapse) {
                series += 16.0 * 3.0 * n;
            }
        }
        e.output_bytes += series;
        // About 450 bytes per node of step buffers; per run its scene, its digest and the
        // columns of the stored fields (results::Results); the series, held until written.
        let per_run = std::mem::size_of::<Scene>()
            + 16
            + results::Results::new(0, results::stored_fields(self), false).bytes_per_run();
        e.memory =
            threads as f64 * largest * 450.0 + self.runs.len() as f64 * per_run as f64 + series;
        e
    }
}

/// A run's estimated node-steps ([`Sweep::estimate`], the shares of `--shard`): nodes times
/// steps ([`nodes_and_steps`]), and a quarter more with `error_estimate` (the run at half the
/// resolution for error bars: half the nodes, half the steps).
pub fn run_cost(s: &Scene) -> f64 {
    let (nodes, steps) = nodes_and_steps(s);
    let levels = if s.error_estimate { 1.25 } else { 1.0 };
    levels * nodes * steps
}

/// A run's estimated nodes and steps ([`Sweep::estimate`]): steps `t_end sqrt(T) / (cfl ds)`
/// with the tension `T = 1.6 (1 + pi3) L_end`, or `t_end / dt` for a fixed step. The engine
/// also orders the CPU path's work by it, largest first.
pub fn nodes_and_steps(s: &Scene) -> (f64, f64) {
    let n = s.segments_per_length as f64;
    let l_end = 1.0 + std::f64::consts::PI * s.pi2 + s.pulled_length;
    let nodes = n * l_end + 2.0;
    let tension = 1.6 * (1.0 + s.pi3) * l_end;
    // With bending the step follows the bending wave too (`cpu::bending::wave_speed_squared`).
    let c2 = crate::cpu::bending::wave_speed_squared(tension, s.bending, 1.0 / n, 1.0);
    let steps = match s.dt {
        Some(dt) => s.t_end / dt,
        None => s.t_end * c2.sqrt() / (s.cfl / n),
    };
    (nodes, steps)
}

/// What a sweep will cost, before it runs ([`Sweep::estimate`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Estimate {
    /// Node-steps (nodes times steps, summed over the runs).
    pub node_steps: f64,
    /// Peak memory (bytes).
    pub memory: f64,
    /// Size of the output file (bytes).
    pub output_bytes: f64,
}

/// Beyond these a sweep starts only when confirmed (`--yes`): about an hour and more at the
/// CPU path's 1e7 node-steps per second and thread on a few cores.
pub const CONFIRM_NODE_STEPS: f64 = 1e11;
/// Memory (bytes) beyond which a sweep needs confirming.
pub const CONFIRM_MEMORY: f64 = 4.0 * 1024.0 * 1024.0 * 1024.0;
/// Output size (bytes) beyond which a sweep needs confirming (a snapshot rewrites the whole
/// file; the snapshots are spaced to take at most a twentieth of the sweep's time).
pub const CONFIRM_OUTPUT: f64 = 1024.0 * 1024.0 * 1024.0;

impl Estimate {
    /// What makes the sweep big enough to need confirming, in words (`None`: nothing).
    pub fn needs_confirming(&self) -> Option<String> {
        let mut why = Vec::new();
        if self.node_steps > CONFIRM_NODE_STEPS {
            why.push(format!(
                "{:.1e} node-steps (above {CONFIRM_NODE_STEPS:.0e})",
                self.node_steps
            ));
        }
        if self.memory > CONFIRM_MEMORY {
            why.push(format!(
                "{:.0} MiB of memory (above {:.0})",
                self.memory / MIB,
                CONFIRM_MEMORY / MIB
            ));
        }
        if self.output_bytes > CONFIRM_OUTPUT {
            why.push(format!(
                "an output of {:.0} MiB (above {:.0})",
                self.output_bytes / MIB,
                CONFIRM_OUTPUT / MIB
            ));
        }
        (!why.is_empty()).then(|| why.join(", "))
    }
}

const MIB: f64 = 1024.0 * 1024.0;

/// The CPU path's node-steps per second on one thread, measured now on a short run of the
/// reference scene (about a tenth of a second), for the time a sweep will take.
pub fn measured_rate() -> f64 {
    let scene = Scene {
        t_end: 0.3,
        ..Scene::with_defaults(0.5 / std::f64::consts::PI, 0.0, 200)
    };
    let s = crate::cpu::run::run_scene(&scene);
    s.node_steps() / s.wall_s.max(1e-9)
}

/// The short name of an axis key, as in HDF5: `chain.pi2` -> `pi2`.
pub fn axis_name(key: &str) -> &str {
    key.rsplit('.').next().unwrap_or(key)
}

/// Values of the axes at run `index` (row-major, first axis slowest).
pub fn grid_point(axes: &[Axis], mut index: usize) -> Vec<f64> {
    let mut out = vec![0.0; axes.len()];
    for (k, a) in axes.iter().enumerate().rev() {
        let n = a.values.len();
        out[k] = a.values[index % n];
        index /= n;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep(text: &str) -> Result<Sweep, SweepError> {
        Sweep::from_text(Path::new("w.toml"), text)
    }

    const BASE: &str = "[chain]\npi2 = 0.5\n[numerics]\nsegments_per_length = 40\n";

    #[test]
    fn axes_make_a_row_major_grid() {
        let s = sweep(&format!(
            "{BASE}[[sweep.axis]]\nkey = \"chain.pi2\"\nlog = [0.1, 10.0]\nn = 3\n\
             [[sweep.axis]]\nkey = \"chain.pi3\"\nvalues = [0, 2]\n\
             [[sweep.axis]]\nkey = \"numerics.segments_per_length\"\nlin = [40, 80]\nn = 2\n"
        ))
        .unwrap();
        assert_eq!(s.shape(), vec![3, 2, 2]);
        assert_eq!(s.runs.len(), 12);
        assert!((s.axes[0].values[1] - 1.0).abs() < 1e-12);
        // Run 7 = (1, 1, 1): pi2 = 1, pi3 = 2, 80 segments per L.
        let r = &s.runs[7];
        assert!((r.pi2 - 1.0).abs() < 1e-12);
        assert_eq!((r.pi3, r.segments_per_length), (2.0, 80));
        assert_eq!(grid_point(&s.axes, 7)[1], 2.0);
    }

    #[test]
    fn bad_axes_name_the_line() {
        let e = sweep(&format!(
            "{BASE}[[sweep.axis]]\nkey = \"chain.pi3\"\nvalues = [0, 200]\n"
        ))
        .unwrap_err()
        .to_string();
        assert_eq!(
            e, "w.toml:5: chain.pi3 = 200 is out of range: allowed [0, 100]",
            "{e}"
        );
        let e = sweep(&format!(
            "{BASE}[[sweep.axis]]\nkey = \"chain.radius\"\nvalues = [1]\n"
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.starts_with("w.toml:5: sweep.axis key \"chain.radius\" cannot be swept"),
            "{e}"
        );
        let e = sweep(&format!(
            "{BASE}[[sweep.axis]]\nkey = \"chain.pi2\"\nlin = [0.1, 1]\n"
        ))
        .unwrap_err()
        .to_string();
        assert!(e.contains("needs exactly one of"), "{e}");
        let e = sweep(&format!("{BASE}[sweep]\nfields = [\"t_lo\", \"t_l0\"]\n"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("w.toml:6: sweep.fields has no summary field"),
            "{e}"
        );
        let e = sweep(&format!("{BASE}[sweep]\naxes = 3\n"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("w.toml:6: unknown field `axes`"), "{e}");
    }

    #[test]
    fn the_estimate_grows_with_the_resolution() {
        let a = sweep(BASE).unwrap();
        let b = sweep(&BASE.replace("40", "80")).unwrap();
        let (ea, eb) = (a.estimate(2), b.estimate(2));
        let (ca, ma, cb, mb) = (ea.node_steps, ea.memory, eb.node_steps, eb.memory);
        assert!(cb > 3.9 * ca && cb < 4.1 * ca, "{ca} {cb}");
        assert!(mb > ma);
    }
}
