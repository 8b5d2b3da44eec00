//! HDF5 output of a run (through `hdf5-pure`): summary, time series, shape snapshots and
//! collapse profiles, every dataset with `units` and `description` attributes, written to a
//! temporary file and renamed over the target so that a reader never sees half a file.
//!
//! Layout of `atwood run --out run.h5`:
//!
//! ```text
//! /                      attrs: engine, engine_version, backend, adapter, precision, created_unix_s, scene
//! /run0000               attrs: status, status_reason
//! /run0000/summary/KEY   one dataset per summary key (1 value, or [2], or [k, 2]); NaN if missing
//! /run0000/series/t      sample times; /run0000/series/NAME for each requested scalar series
//! /run0000/shape/t       snapshot times [m]; /run0000/shape/x node positions [m, n_nodes, 2]
//! /run0000/collapse/...  t, kbar, s_mean [k]; stilde, kappa_over_kbar [k, n]
//! ```

use crate::events::series::Recorded;
use crate::run::RunSummary;
use hdf5_pure::{AttrValue, FileBuilder, GroupBuilder};
use std::io::Write;
use std::path::Path;

/// Why a file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The HDF5 encoder refused the content.
    #[error("HDF5 encoding: {0}")]
    Encode(String),
    /// The file system refused.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The reason.
        source: std::io::Error,
    },
    /// A summary key has no entry in the metadata table (a programming error).
    #[error("summary key {0} has no units and description")]
    NoMetadata(String),
}

/// `(units, description)` of every summary key.
pub fn summary_meta(key: &str) -> Option<(&'static str, &'static str)> {
    const TIME: &str = "sqrt(L/a)";
    Some(match key {
        "pi2" => ("1", "pulley radius over free-side length, R/L"),
        "pi3" => ("1", "gravity over pull acceleration, g/a"),
        "pulled_length" => ("L", "pulled-side length at rest, as discretised"),
        "segments_per_length" => ("1/L", "segments per L (resolution)"),
        "segments" => ("1", "segments of the whole chain"),
        "segments_per_radius" => ("1", "segments across the pulley radius, R/ds"),
        "status" => ("", "how the run ended"),
        "status_reason" => ("", "why the run ended so"),
        "status_time" => (
            TIME,
            "time of the event that set the status (NaN: completed)",
        ),
        "t_end" => (TIME, "requested end time"),
        "t_final" => (TIME, "time reached"),
        "steps" => ("1", "time steps taken"),
        "wall_s" => ("s", "wall-clock time of the integration"),
        "dt_min" => (TIME, "smallest time step"),
        "dt_max" => (TIME, "largest time step"),
        "newton_iters_max" => ("1", "largest Newton iteration count of one step"),
        "newton_iters_mean" => ("1", "mean Newton iterations per step"),
        "t_lo" => (TIME, "measured lift-off time"),
        "t_lo_theory" => (TIME, "exact lift-off time sqrt(2 (1 + pi3) / (3 + pi3))"),
        "t_lo_rel_err" => ("1", "t_lo / t_lo_theory - 1"),
        "s_c_lo" => ("L", "hanging length at lift-off"),
        "s_c_lo_theory" => ("L", "exact hanging length at lift-off 2 / (3 + pi3)"),
        "s_c_lo_rel_err" => ("1", "s_c_lo / s_c_lo_theory - 1"),
        "t_lo_window" => (TIME, "time window of the P_C(t) fit giving t_lo"),
        "max_length_residual" => ("1", "largest | |dx| - ds | / ds of the run"),
        "min_tension" => ("rho a L", "smallest tension over the valid part of the run"),
        "max_tension" => ("rho a L", "largest tension over the valid part of the run"),
        "energy_balance" => ("1", "(E - E0 - W_in) / W_in at the end"),
        "t_star" => (TIME, "snapping time from the fit of (d ln Kbar_6/dt)^-1"),
        "alpha" => (
            "1",
            "exponent of Kbar_6 ~ (t* - t)^-alpha from the same fit",
        ),
        "alpha_window" => (TIME, "fit window [t_from, t_to]"),
        "alpha_window_kbar" => ("1", "Kbar_6 at both ends of the fit window"),
        "t_star_p8" => (TIME, "snapping time from Kbar_8"),
        "alpha_p8" => ("1", "exponent from Kbar_8"),
        "t_kpeak" => (TIME, "time of the first maximum of Kbar_6 in the blow-up"),
        "kbar_peak" => ("1", "Kbar_6 at that maximum"),
        "t_reversal" => (TIME, "time the curvature near the free end changed sign"),
        "alpha_local" => ("sqrt(L/a), 1", "rows [t* - t, -d ln Kbar_6 / d ln(t* - t)]"),
        "beta" => (
            "1",
            "exponent of l ~ (t* - t)^beta, l the straight free-end length",
        ),
        _ => return None,
    })
}

/// `(units, description)` of every scalar series.
fn series_meta(name: &str) -> (&'static str, &'static str) {
    match name {
        "kbar" => (
            "1",
            "curvature norm (int_0^1 kappabar^6 dsbar)^(1/5) over the free side",
        ),
        "s_mean" => (
            "L",
            "curvature-weighted position int s kappa^6 / int kappa^6",
        ),
        "v_hang" => ("sqrt(a L)", "mean speed of the straight free-end part"),
        "v_free_end" => ("sqrt(a L)", "speed of the free end"),
        "delta_s" => ("L", "chain length between C and C*, s_C* - s_C"),
        "theta_star" => ("rad", "angle between C and C* at the pulley centre"),
        "delta_l" => ("L", "excess length delta_s - R theta_star"),
        "tension_max" => ("rho a L", "largest tension"),
        _ => ("", ""),
    }
}

fn meta(units: &str, description: &str) -> [(&'static str, AttrValue); 2] {
    [
        ("units", AttrValue::VarLenString(units.to_string())),
        (
            "description",
            AttrValue::VarLenString(description.to_string()),
        ),
    ]
}

fn strings_dataset(g: &mut GroupBuilder, name: &str, values: &[&str], units: &str, d: &str) {
    let ds = g.create_dataset(name);
    ds.with_vlen_strings(values);
    for (k, v) in meta(units, d) {
        ds.set_attr(k, v);
    }
}

fn dataset(g: &mut GroupBuilder, name: &str, data: &[f64], shape: &[u64], units: &str, d: &str) {
    let ds = g.create_dataset(name);
    ds.with_f64_data(data).with_shape(shape);
    for (k, v) in meta(units, d) {
        ds.set_attr(k, v);
    }
}

/// Which path computed a file's runs: `backend` is `cpu` or `gpu`, `adapter` names the
/// GPU adapter (`none` on the CPU path).
#[derive(Debug, Clone, PartialEq)]
pub struct Provenance {
    /// `cpu` or `gpu`.
    pub backend: String,
    /// The adapter: name, device type and graphics backend.
    pub adapter: String,
}

impl Default for Provenance {
    fn default() -> Self {
        Provenance {
            backend: "cpu".into(),
            adapter: "none".into(),
        }
    }
}

/// Engine, version, commit, backend, adapter, precision, creation time and the input text.
fn root_attrs(fb: &mut FileBuilder, input_name: &str, input_text: &str, prov: &Provenance) {
    for (k, v) in [
        ("engine", "atwood"),
        ("engine_version", env!("CARGO_PKG_VERSION")),
        (
            "git_commit",
            option_env!("ATWOOD_GIT_COMMIT").unwrap_or("unknown"),
        ),
        ("backend", prov.backend.as_str()),
        ("adapter", prov.adapter.as_str()),
        ("precision", "f64"),
        (input_name, input_text),
    ] {
        fb.set_attr(k, AttrValue::VarLenString(v.to_string()));
    }
    let created = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    fb.set_attr("created_unix_s", AttrValue::U64(created));
}

/// Builds the file of one run.
pub fn run_file(
    summary: &RunSummary,
    recorded: Option<&Recorded>,
    scene_text: &str,
) -> Result<Vec<u8>, StoreError> {
    let mut fb = FileBuilder::new();
    root_attrs(&mut fb, "scene", scene_text, &Provenance::default());

    let mut run = fb.create_group("run0000");
    run.set_attr(
        "status",
        AttrValue::VarLenString(summary.status.as_str().to_string()),
    );
    run.set_attr(
        "status_reason",
        AttrValue::VarLenString(summary.status_reason.clone()),
    );

    let mut sg = run.create_group("summary");
    let value = serde_json::to_value(summary).map_err(|e| StoreError::Encode(e.to_string()))?;
    for (key, v) in value.as_object().expect("a struct serialises to an object") {
        let (units, description) =
            summary_meta(key).ok_or_else(|| StoreError::NoMetadata(key.clone()))?;
        match v {
            serde_json::Value::String(text) => {
                strings_dataset(&mut sg, key, &[text.as_str()], units, description)
            }
            serde_json::Value::Array(items) => {
                let rows: Vec<Vec<f64>> = items
                    .iter()
                    .map(|x| match x {
                        serde_json::Value::Array(r) => r.iter().map(number).collect(),
                        other => vec![number(other)],
                    })
                    .collect();
                let flat: Vec<f64> = rows.iter().flatten().copied().collect();
                let width = rows.first().map_or(1, |r| r.len());
                let shape: Vec<u64> = if items.first().is_some_and(|x| x.is_array()) {
                    vec![rows.len() as u64, width as u64]
                } else {
                    vec![flat.len() as u64]
                };
                dataset(&mut sg, key, &flat, &shape, units, description);
            }
            other => dataset(&mut sg, key, &[number(other)], &[1], units, description),
        }
    }
    run.add_group(sg.finish());

    if let Some(rec) = recorded {
        write_recorded(&mut run, rec);
    }
    fb.add_group(run.finish());
    fb.finish().map_err(|e| StoreError::Encode(e.to_string()))
}

/// Writes the series, snapshots and collapse profiles of one run into its group.
fn write_recorded(run: &mut GroupBuilder, rec: &Recorded) {
    if !rec.scalars.is_empty() {
        let mut g = run.create_group("series");
        let n = rec.t.len() as u64;
        dataset(&mut g, "t", &rec.t, &[n], "sqrt(L/a)", "sample time");
        for (series, values) in &rec.scalars {
            let (u, d) = series_meta(series.name());
            dataset(&mut g, series.name(), values, &[n], u, d);
        }
        run.add_group(g.finish());
    }
    if !rec.shape_t.is_empty() {
        let mut g = run.create_group("shape");
        let m = rec.shape_t.len() as u64;
        dataset(
            &mut g,
            "t",
            &rec.shape_t,
            &[m],
            "sqrt(L/a)",
            "snapshot time",
        );
        let nodes = (rec.shape_x[0].len() / 2) as u64;
        let flat: Vec<f64> = rec.shape_x.iter().flatten().copied().collect();
        dataset(
            &mut g,
            "x",
            &flat,
            &[m, nodes, 2],
            "L",
            "node positions [snapshot, node, (x, y)], node 0 the free end, pulley centre at 0",
        );
        run.add_group(g.finish());
    }
    if !rec.collapse.is_empty() {
        let mut g = run.create_group("collapse");
        let k = rec.collapse.len() as u64;
        let col = |f: fn(&crate::events::series::CollapseProfile) -> f64| -> Vec<f64> {
            rec.collapse.iter().map(f).collect()
        };
        dataset(
            &mut g,
            "t",
            &col(|c| c.t),
            &[k],
            "sqrt(L/a)",
            "profile time",
        );
        dataset(
            &mut g,
            "kbar",
            &col(|c| c.kbar),
            &[k],
            "1",
            "Kbar_6 at the profile",
        );
        dataset(
            &mut g,
            "s_mean",
            &col(|c| c.s_mean),
            &[k],
            "L",
            "<sbar> at the profile",
        );
        let n = rec.collapse[0].stilde.len() as u64;
        let st: Vec<f64> = rec.collapse.iter().flat_map(|c| c.stilde.clone()).collect();
        let ko: Vec<f64> = rec
            .collapse
            .iter()
            .flat_map(|c| c.kappa_over_kbar.clone())
            .collect();
        dataset(
            &mut g,
            "stilde",
            &st,
            &[k, n],
            "1",
            "(sbar - <sbar>) Kbar per node",
        );
        dataset(
            &mut g,
            "kappa_over_kbar",
            &ko,
            &[k, n],
            "1",
            "|kappabar| / Kbar per node of the free side",
        );
        run.add_group(g.finish());
    }
}

fn number(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// Writes `bytes` to `path` atomically: a temporary file beside it, flushed to disk, then
/// renamed over the target.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    let io = |source| StoreError::Io {
        path: path.display().to_string(),
        source,
    };
    let file_name = path
        .file_name()
        .map_or("out.h5".into(), |f| f.to_string_lossy().to_string());
    let tmp = path.with_file_name(format!(".{file_name}.tmp-{}", std::process::id()));
    let mut f = std::fs::File::create(&tmp).map_err(io)?;
    f.write_all(bytes).map_err(io)?;
    f.sync_all().map_err(io)?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(io)
}

/// Summary fields that get a grid-shaped copy (`/grid/KEY`, shape = the axes' lengths).
pub const GRID_FIELDS: [&str; 10] = [
    "t_lo",
    "t_lo_rel_err",
    "s_c_lo",
    "t_star",
    "alpha",
    "t_kpeak",
    "t_reversal",
    "beta",
    "min_tension",
    "max_tension",
];

/// Builds the file of a sweep from the results known so far (`None`: not run yet).
///
/// ```text
/// /                 attrs: engine, engine_version, git_commit, backend, adapter, precision,
///                   created_unix_s, sweep (the file's text), axes (keys), shape
/// /axes/NAME        coordinate values of each axis (NAME = the key without its section)
/// /runs/KEY         one 1-D dataset per summary field over all runs (NaN where missing or
///                   not run); /runs/done (1 where the run finished); KEY = status: strings
/// /runs/AXIS        the axis value of each run (chain.pi2 -> pi2, ...)
/// /grid/KEY         GRID_FIELDS reshaped to the grid, for pcolormesh
/// /runNNNNNN/...    series of run NNNNNN, only when the scene asks for series
/// ```
pub fn sweep_file(
    sweep: &crate::sweep::Sweep,
    results: &[Option<(RunSummary, Option<Recorded>)>],
    prov: &Provenance,
) -> Result<Vec<u8>, StoreError> {
    let mut fb = FileBuilder::new();
    root_attrs(&mut fb, "sweep", &sweep.text, prov);
    let keys: Vec<String> = sweep.axes.iter().map(|a| a.key.clone()).collect();
    fb.set_attr("axes", AttrValue::VarLenStringArray(keys));
    let shape: Vec<u64> = sweep.shape().iter().map(|&n| n as u64).collect();
    fb.set_attr("shape", AttrValue::U64Array(shape.clone()));
    let n = results.len() as u64;

    let mut ag = fb.create_group("axes");
    for a in &sweep.axes {
        let name = axis_name(&a.key);
        let (units, _) = summary_meta(name).unwrap_or(("1", ""));
        dataset(
            &mut ag,
            name,
            &a.values,
            &[a.values.len() as u64],
            units,
            &format!("values of the axis {}", a.key),
        );
    }
    fb.add_group(ag.finish());

    let values: Vec<Option<serde_json::Map<String, serde_json::Value>>> = results
        .iter()
        .map(|r| {
            r.as_ref().map(|(s, _)| {
                serde_json::to_value(s)
                    .ok()
                    .and_then(|v| v.as_object().cloned())
                    .unwrap_or_default()
            })
        })
        .collect();
    let template = serde_json::to_value(
        results
            .iter()
            .flatten()
            .map(|(s, _)| s.clone())
            .next()
            .unwrap_or_default(),
    )
    .map_err(|e| StoreError::Encode(e.to_string()))?;
    let fields: Vec<String> = if sweep.fields.is_empty() {
        template
            .as_object()
            .map_or(Vec::new(), |o| o.keys().cloned().collect())
    } else {
        sweep.fields.clone()
    };

    let mut rg = fb.create_group("runs");
    let done: Vec<f64> = results.iter().map(|r| r.is_some() as u8 as f64).collect();
    dataset(
        &mut rg,
        "done",
        &done,
        &[n],
        "1",
        "1 where the run finished, 0 where it did not run",
    );
    for (k, a) in sweep.axes.iter().enumerate() {
        let col: Vec<f64> = (0..results.len())
            .map(|i| crate::sweep::grid_point(&sweep.axes, i)[k])
            .collect();
        let name = axis_name(&a.key);
        let (units, _) = summary_meta(name).unwrap_or(("1", ""));
        if !fields.iter().any(|f| f == name) {
            dataset(
                &mut rg,
                name,
                &col,
                &[n],
                units,
                &format!("{} of each run", a.key),
            );
        }
    }
    let mut grid_columns = Vec::new();
    for key in &fields {
        let (units, description) =
            summary_meta(key).ok_or_else(|| StoreError::NoMetadata(key.clone()))?;
        let sample = template.get(key);
        match sample {
            Some(serde_json::Value::String(_)) => {
                let texts: Vec<String> = values
                    .iter()
                    .map(|v| {
                        v.as_ref()
                            .and_then(|m| m.get(key))
                            .and_then(|x| x.as_str())
                            .unwrap_or("not_run")
                            .to_string()
                    })
                    .collect();
                let refs: Vec<&str> = texts.iter().map(|s| s.as_str()).collect();
                strings_dataset(&mut rg, key, &refs, units, description);
            }
            Some(serde_json::Value::Array(_)) | Some(serde_json::Value::Null)
                if is_pair_field(key) =>
            {
                let mut flat = Vec::with_capacity(2 * results.len());
                for v in &values {
                    let pair = v
                        .as_ref()
                        .and_then(|m| m.get(key))
                        .and_then(|x| x.as_array())
                        .map(|a| a.iter().map(number).collect::<Vec<_>>())
                        .unwrap_or_else(|| vec![f64::NAN, f64::NAN]);
                    flat.extend(pair);
                }
                dataset(&mut rg, key, &flat, &[n, 2], units, description);
            }
            Some(serde_json::Value::Array(_)) => {} // variable length (alpha_local): per run
            _ => {
                let col: Vec<f64> = values
                    .iter()
                    .map(|v| v.as_ref().and_then(|m| m.get(key)).map_or(f64::NAN, number))
                    .collect();
                if GRID_FIELDS.contains(&key.as_str()) {
                    grid_columns.push((key.clone(), col.clone(), units, description));
                }
                dataset(&mut rg, key, &col, &[n], units, description);
            }
        }
    }
    fb.add_group(rg.finish());

    let mut gg = fb.create_group("grid");
    for (key, col, units, description) in grid_columns {
        dataset(
            &mut gg,
            &key,
            &col,
            &shape,
            units,
            &format!("{description} (on the grid)"),
        );
    }
    fb.add_group(gg.finish());

    for (i, r) in results.iter().enumerate() {
        if let Some((_, Some(rec))) = r {
            let mut g = fb.create_group(&format!("run{i:06}"));
            write_recorded(&mut g, rec);
            fb.add_group(g.finish());
        }
    }
    fb.finish().map_err(|e| StoreError::Encode(e.to_string()))
}

/// Summary fields that hold a pair (a window).
fn is_pair_field(key: &str) -> bool {
    matches!(key, "t_lo_window" | "alpha_window" | "alpha_window_kbar")
}

/// `chain.pi2` -> `pi2`.
pub fn axis_name(key: &str) -> &str {
    key.rsplit('.').next().unwrap_or(key)
}

/// The HDF5 file of a work-precision table (`atwood converge --out`): root attributes as for a
/// sweep (with the converge file's text), `/converge/COLUMN` one dataset per column over the
/// rows (`error_Q` and `order_Q` for each measured quantity), and `/converge/reference`
/// attributes naming the reference run (mesh, cfl, status) and its values.
pub fn converge_file(
    text: &str,
    rows: &[crate::converge::Row],
    reference: &RunSummary,
    reference_step: &str,
    prov: &Provenance,
) -> Result<Vec<u8>, StoreError> {
    use crate::converge::QUANTITIES;
    let mut fb = FileBuilder::new();
    root_attrs(&mut fb, "converge", text, prov);
    let mut g = fb.create_group("converge");
    let col = |f: &dyn Fn(&crate::converge::Row) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let n = [rows.len() as u64];
    let backends: Vec<&str> = rows.iter().map(|r| r.backend.as_str()).collect();
    strings_dataset(
        &mut g,
        "backend",
        &backends,
        "",
        "path that computed the row: cpu or gpu",
    );
    let statuses: Vec<&str> = rows.iter().map(|r| r.status.as_str()).collect();
    strings_dataset(&mut g, "status", &statuses, "", "status of the run");
    let schemes: Vec<&str> = rows.iter().map(|r| r.scheme.as_str()).collect();
    strings_dataset(
        &mut g,
        "scheme",
        &schemes,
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
        dataset(&mut g, name, &data, &n, units, d);
    }
    for (k, q) in QUANTITIES.iter().enumerate() {
        let what = if *q == "t_lo" {
            "the exact value"
        } else {
            "the reference run"
        };
        dataset(
            &mut g,
            &format!("error_{q}"),
            &col(&|r| r.error[k]),
            &n,
            "1",
            &format!("|{q} - {q}_ref| / |{q}_ref| against {what} (NaN: not measured)"),
        );
        dataset(
            &mut g,
            &format!("order_{q}"),
            &col(&|r| r.order[k]),
            &n,
            "1",
            &format!(
                "observed order of {q} against the previous rung of the same scheme: a coarser mesh at the same step, or a larger step on the same mesh (NaN: none)"
            ),
        );
    }
    for (k, (name, units, d)) in [
        ("t_star", "sqrt(L/a)", "snapping time (p = 6 fit)"),
        (
            "t_kpeak",
            "sqrt(L/a)",
            "time of the first maximum of Kbar_6",
        ),
        ("alpha", "1", "exponent of Kbar_6 ~ (t* - t)^-alpha"),
        ("alpha_from", "sqrt(L/a)", "start of the fit window"),
        ("alpha_to", "sqrt(L/a)", "end of the fit window"),
        (
            "alpha_local_0.01",
            "1",
            "local exponent -d ln Kbar_6 / d ln(t* - t) at t* - t = 0.01",
        ),
        (
            "alpha_local_0.002",
            "1",
            "local exponent -d ln Kbar_6 / d ln(t* - t) at t* - t = 0.002",
        ),
        ("kbar_0.01", "1", "Kbar_6 at t* - t = 0.01"),
        ("kbar_0.001", "1", "Kbar_6 at t* - t = 0.001"),
    ]
    .into_iter()
    .enumerate()
    {
        debug_assert_eq!(name, crate::converge::VALUES[k]);
        dataset(
            &mut g,
            &format!("value_{name}"),
            &col(&|r| r.values[k]),
            &n,
            units,
            &format!("{d} (NaN: not measured)"),
        );
    }
    let mut rg = g.create_group("reference");
    rg.set_attr(
        "segments_per_length",
        AttrValue::VarLenString(reference.segments_per_length.to_string()),
    );
    rg.set_attr(
        "status",
        AttrValue::VarLenString(reference.status.as_str().into()),
    );
    rg.set_attr("step", AttrValue::VarLenString(reference_step.into()));
    for q in QUANTITIES {
        let v = match q {
            "t_lo" => reference.t_lo,
            "t_star" => reference.t_star,
            "t_kpeak" => reference.t_kpeak,
            _ => reference.alpha,
        };
        rg.set_attr(
            q,
            AttrValue::VarLenString(v.map_or("none".into(), |v| format!("{v:?}"))),
        );
    }
    g.add_group(rg.finish());
    fb.add_group(g.finish());
    fb.finish().map_err(|e| StoreError::Encode(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::run_scene;
    use crate::scene::Scene;

    #[test]
    fn every_summary_key_has_units_and_a_description() {
        let s = run_scene(&Scene {
            t_end: 0.05,
            ..Scene::with_defaults(0.5, 0.0, 20)
        });
        let v = serde_json::to_value(&s).unwrap();
        for key in v.as_object().unwrap().keys() {
            assert!(summary_meta(key).is_some(), "{key}");
        }
        for series in crate::events::series::scalar_series() {
            assert!(
                !series_meta(series.name()).1.is_empty(),
                "{}",
                series.name()
            );
        }
    }
}
