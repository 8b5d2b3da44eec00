//! The groups of one run: its summary (one dataset per field of
//! [`crate::summary::FIELDS`]) and the series it recorded, as a run file
//! (`atwood run --out run.h5`) and a sweep's `/runNNNNNN` groups hold them.
//!
//! ```text
//! /                      attrs: engine, engine_version, git_commit, backend, adapter, precision,
//!                        created_unix_s, scene
//! /run0000               attrs: status, status_reason
//! /run0000/summary/KEY   one dataset per summary field: [1], a pair [2], rows [k, 2]; NaN if missing
//! /run0000/series/t      sample times; /run0000/series/NAME for each requested scalar series
//! /run0000/shape/t       snapshot times [m]; /run0000/shape/x node positions [m, n_nodes, 2]
//! /run0000/collapse/...  t, kbar, s_mean [k]; stilde, kappa_over_kbar [k, n]
//! ```
//!
//! Every dataset names its dimensions as dimension scales (`super::scales`): in `summary`,
//! `run` (one run), `bound` (a window's two ends), and `KEY_row` by `KEY_column` (a field's
//! rows, such as `alpha_local`'s `[t* - t, exponent]`); in
//! `series`, `t`; in `shape`, `t`, `node` (indices, 0 the free end) and `xy`; in `collapse`,
//! `t` and `node` (indices over the free side).

use super::{Attr, Group, Provenance, StoreError, encode, root};
use crate::events::series::{CollapseProfile, Recorded};
use crate::scene::Series;
use crate::summary::{FIELDS, RunSummary, Value};

/// Units and description of a scalar series.
pub fn series_meta(series: Series) -> (&'static str, &'static str) {
    match series {
        Series::Kbar => (
            "1",
            "curvature norm (int_0^1 kappabar^6 dsbar)^(1/5) over the free side",
        ),
        Series::SMean => (
            "L",
            "curvature-weighted position int s kappa^6 / int kappa^6",
        ),
        Series::VHang => ("sqrt(a L)", "mean speed of the straight free-end part"),
        Series::VFreeEnd => ("sqrt(a L)", "speed of the free end"),
        Series::DeltaS => ("L", "chain length between C and C*, s_C* - s_C"),
        Series::ThetaStar => ("rad", "angle between C and C* at the pulley centre"),
        Series::DeltaL => ("L", "excess length delta_s - R theta_star"),
        Series::TensionMax => ("rho a L", "largest tension"),
        Series::DriveAccel => (
            "a",
            "mean downward acceleration of the pulled end since the previous sample (1: the prescribed drive)",
        ),
        Series::Shape => ("L", "node positions"),
        Series::Collapse => ("1", "collapse profiles"),
    }
}

/// The group `summary`: one dataset per summary field, with its units and description.
pub fn summary_group(s: &RunSummary) -> Group {
    let mut g = Group::new("summary");
    for f in FIELDS {
        match (f.get)(s) {
            Value::Num(v) => g.column(f.name, vec![v.unwrap_or(f64::NAN)], f.units, f.description),
            Value::Text(t) => g.texts(f.name, vec![t.to_string()], f.units, f.description),
            Value::Pair(p) => g.column(
                f.name,
                p.unwrap_or([f64::NAN; 2]).to_vec(),
                f.units,
                f.description,
            ),
            Value::Rows(rows) => g.numbers(
                f.name,
                rows.iter().flatten().copied().collect(),
                &[rows.len() as u64, 2],
                f.units,
                f.description,
            ),
        }
    }
    let mut rows = Vec::new();
    g.name_dims(|d| match d.shape().as_slice() {
        [1] => vec!["run".into()],
        [_] => vec!["bound".into()],
        _ => vec![format!("{}_row", d.name), format!("{}_column", d.name)],
    });
    for d in &g.datasets {
        if d.dims.len() == 2 {
            rows.push((d.dims[0].clone(), d.shape()[0]));
            rows.push((d.dims[1].clone(), d.shape()[1]));
        }
    }
    g.dimension("run", 1);
    g.dimension("bound", 2);
    for (name, n) in rows {
        g.dimension(&name, n);
    }
    g
}

/// The group of one run (`name`: `run0000` in a run file, `runNNNNNN` in a sweep): with
/// `summary`, its status attributes and summary group; then the groups of its series.
pub fn run_group(name: &str, summary: Option<&RunSummary>, recorded: Option<&Recorded>) -> Group {
    let mut run = Group::new(name);
    if let Some(s) = summary {
        run.attr("status", Attr::Text(s.status.as_str().to_string()));
        run.attr("status_reason", Attr::Text(s.status_reason.clone()));
        run.add(summary_group(s));
    }
    if let Some(rec) = recorded {
        for g in recorded_groups(rec) {
            run.add(g);
        }
    }
    run
}

/// The bytes of a run file: the summary and the series of one run, and the scene's text.
pub fn run_file(
    summary: &RunSummary,
    recorded: Option<&Recorded>,
    scene_text: &str,
) -> Result<Vec<u8>, StoreError> {
    let mut r = root("scene", scene_text, &Provenance::default());
    r.add(run_group("run0000", Some(summary), recorded));
    encode(r)
}

/// The groups `series`, `shape` and `collapse` of a recording (each only where recorded).
pub fn recorded_groups(rec: &Recorded) -> Vec<Group> {
    let mut out = Vec::new();
    if !rec.scalars.is_empty() {
        let mut g = Group::new("series");
        g.column("t", rec.t.clone(), "sqrt(L/a)", "sample time");
        for (series, values) in &rec.scalars {
            let (u, d) = series_meta(*series);
            g.column(series.name(), values.clone(), u, d);
        }
        g.name_dims(|_| vec!["t".into()]);
        out.push(g);
    }
    if !rec.shape_t.is_empty() {
        let mut g = Group::new("shape");
        let m = rec.shape_t.len() as u64;
        g.column("t", rec.shape_t.clone(), "sqrt(L/a)", "snapshot time");
        let nodes = (rec.shape_x[0].len() / 2) as u64;
        g.numbers(
            "x",
            rec.shape_x.iter().flatten().copied().collect(),
            &[m, nodes, 2],
            "L",
            "node positions [snapshot, node, (x, y)], node 0 the free end, pulley centre at 0",
        );
        g.indices("node", nodes, "node index, 0 the free end");
        g.name_dims(|d| match d.name.as_str() {
            "x" => vec!["t".into(), "node".into(), "xy".into()],
            name => vec![name.into()],
        });
        g.dimension("xy", 2);
        out.push(g);
    }
    if !rec.collapse.is_empty() {
        let mut g = Group::new("collapse");
        let k = rec.collapse.len() as u64;
        let col =
            |f: fn(&CollapseProfile) -> f64| -> Vec<f64> { rec.collapse.iter().map(f).collect() };
        g.column("t", col(|c| c.t), "sqrt(L/a)", "profile time");
        g.column("kbar", col(|c| c.kbar), "1", "Kbar_6 at the profile");
        g.column("s_mean", col(|c| c.s_mean), "L", "<sbar> at the profile");
        let n = rec.collapse[0].stilde.len() as u64;
        let flat = |f: fn(&CollapseProfile) -> &[f64]| -> Vec<f64> {
            rec.collapse.iter().flat_map(|c| f(c).to_vec()).collect()
        };
        g.numbers(
            "stilde",
            flat(|c| &c.stilde),
            &[k, n],
            "1",
            "(sbar - <sbar>) Kbar per node",
        );
        g.numbers(
            "kappa_over_kbar",
            flat(|c| &c.kappa_over_kbar),
            &[k, n],
            "1",
            "|kappabar| / Kbar per node of the free side",
        );
        g.indices("node", n, "node index of the profiles, 0 the free end");
        g.name_dims(|d| match d.shape().len() {
            2 => vec!["t".into(), "node".into()],
            _ if d.name == "node" => vec!["node".into()],
            _ => vec!["t".into()],
        });
        out.push(g);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::series::scalar_series;

    #[test]
    fn every_scalar_series_has_units_and_a_description() {
        for series in scalar_series() {
            let (u, d) = series_meta(series);
            assert!(!u.is_empty() && !d.is_empty(), "{}", series.name());
        }
    }
}
