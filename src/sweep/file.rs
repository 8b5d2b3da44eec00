//! The HDF5 file of a sweep, built from the results known so far (`None`: not run yet).
//!
//! ```text
//! /                 attrs: engine, engine_version, git_commit, backend, adapter, precision,
//!                   created_unix_s, sweep (the file's text), axes (keys), shape
//! /axes/NAME        coordinate values of each axis (NAME = the key without its section)
//! /runs/KEY         one 1-D dataset per summary field over all runs (NaN where missing or
//!                   not run); /runs/done (1 where the run finished); texts as strings
//!                   (`not_run` where not run); windows as [n, 2]
//! /runs/AXIS        the axis value of each run (chain.pi2 -> pi2, ...)
//! /grid/KEY         the grid fields (`Store::Grid`) reshaped to the grid, for pcolormesh
//! /runNNNNNN/...    series of run NNNNNN, only when the scene asks for series
//! ```

use super::{Sweep, axis_name, grid_point};
use crate::events::series::Recorded;
use crate::store::run::run_group;
use crate::store::{Attr, Group, Provenance, StoreError, encode, root};
use crate::summary::{FIELDS, Field, RunSummary, Store, Value, field};

/// One run's result in a sweep: its summary and the series it recorded.
pub type RunResult = (RunSummary, Option<Recorded>);

/// Units of an axis: those of the summary field of its name, else dimensionless.
fn axis_units(name: &str) -> &'static str {
    field(name).map_or("1", |f| f.units)
}

/// The bytes of the sweep file of `sweep` with `results` (one per run, `None` where not run).
pub fn sweep_file(
    sweep: &Sweep,
    results: &[Option<RunResult>],
    prov: &Provenance,
) -> Result<Vec<u8>, StoreError> {
    encode(&sweep_group(sweep, results, prov))
}

/// The tree of [`sweep_file`] (a shard adds its `/shard` group before encoding).
pub fn sweep_group(sweep: &Sweep, results: &[Option<RunResult>], prov: &Provenance) -> Group {
    let mut r = root("sweep", &sweep.text, prov);
    let keys: Vec<String> = sweep.axes.iter().map(|a| a.key.clone()).collect();
    r.attr("axes", Attr::Texts(keys));
    let shape: Vec<u64> = sweep.shape().iter().map(|&n| n as u64).collect();
    r.attr("shape", Attr::U64s(shape.clone()));

    let mut axes = Group::new("axes");
    for a in &sweep.axes {
        let name = axis_name(&a.key);
        axes.column(
            name,
            a.values.clone(),
            axis_units(name),
            &format!("values of the axis {}", a.key),
        );
    }
    r.add(axes);

    let fields: Vec<&Field> = if sweep.fields.is_empty() {
        FIELDS.iter().collect()
    } else {
        sweep.fields.iter().filter_map(|n| field(n)).collect()
    };
    let summaries: Vec<Option<&RunSummary>> =
        results.iter().map(|r| r.as_ref().map(|(s, _)| s)).collect();
    let mut runs = Group::new("runs");
    let done: Vec<f64> = summaries.iter().map(|s| s.is_some() as u8 as f64).collect();
    runs.column(
        "done",
        done,
        "1",
        "1 where the run finished, 0 where it did not run",
    );
    for (k, a) in sweep.axes.iter().enumerate() {
        let name = axis_name(&a.key);
        if !fields.iter().any(|f| f.name == name) {
            let col = (0..results.len())
                .map(|i| grid_point(&sweep.axes, i)[k])
                .collect();
            runs.column(
                name,
                col,
                axis_units(name),
                &format!("{} of each run", a.key),
            );
        }
    }
    let mut grid = Group::new("grid");
    for f in fields {
        let values: Vec<Option<Value>> = summaries.iter().map(|s| s.map(|s| (f.get)(s))).collect();
        match f.store {
            Store::Text => {
                let texts = values
                    .iter()
                    .map(|v| match v {
                        Some(Value::Text(t)) => t.to_string(),
                        _ => "not_run".to_string(),
                    })
                    .collect();
                runs.texts(f.name, texts, f.units, f.description);
            }
            Store::Pair => {
                let flat: Vec<f64> = values
                    .iter()
                    .flat_map(|v| match v {
                        Some(Value::Pair(Some(p))) => *p,
                        _ => [f64::NAN; 2],
                    })
                    .collect();
                runs.numbers(
                    f.name,
                    flat,
                    &[results.len() as u64, 2],
                    f.units,
                    f.description,
                );
            }
            // A variable number of rows per run: in the runs' own files only.
            Store::Rows => {}
            Store::Column | Store::Grid => {
                let col: Vec<f64> = values
                    .iter()
                    .map(|v| v.and_then(|v| v.number()).unwrap_or(f64::NAN))
                    .collect();
                if f.store == Store::Grid {
                    grid.numbers(
                        f.name,
                        col.clone(),
                        &shape,
                        f.units,
                        &format!("{} (on the grid)", f.description),
                    );
                }
                runs.column(f.name, col, f.units, f.description);
            }
        }
    }
    r.add(runs);
    r.add(grid);
    for (i, res) in results.iter().enumerate() {
        if let Some((_, Some(rec))) = res {
            r.add(run_group(&format!("run{i:06}"), None, Some(rec)));
        }
    }
    r
}
