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

use super::results::{Column, Results};
use super::{Sweep, axis_name, grid_point};
use crate::store::run::run_group;
use crate::store::{Attr, Group, Provenance, root};
use crate::summary::{Store, field};

/// Units of an axis: those of the summary field of its name, else dimensionless.
fn axis_units(name: &str) -> &'static str {
    field(name).map_or("1", |f| f.units)
}

/// The tree of the sweep file of `sweep` with `results`; a shard adds its `/shard` group
/// before writing it. The datasets share the results' columns (no copy): drop the results
/// before writing the tree, and each column's memory goes as it is written.
pub fn sweep_group(sweep: &Sweep, results: &Results, prov: &Provenance) -> Group {
    let n = results.runs();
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

    let mut runs = Group::new("runs");
    runs.column(
        "done",
        results.done_column(),
        "1",
        "1 where the run finished, 0 where it did not run",
    );
    let columns = results.columns();
    for (k, a) in sweep.axes.iter().enumerate() {
        let name = axis_name(&a.key);
        if !columns.iter().any(|(f, _)| f.name == name) {
            let col = (0..n).map(|i| grid_point(&sweep.axes, i)[k]).collect();
            runs.column(
                name,
                col,
                axis_units(name),
                &format!("{} of each run", a.key),
            );
        }
    }
    let mut grid = Group::new("grid");
    for (f, column) in columns {
        match column {
            Column::Texts { codes, table, .. } => {
                runs.coded_texts(f.name, codes.clone(), table.clone(), f.units, f.description);
            }
            Column::Pairs(pairs) => {
                let shape = [n as u64, 2];
                runs.shared_numbers(f.name, pairs.clone(), &shape, f.units, f.description);
            }
            Column::Numbers(col) => {
                if f.store == Store::Grid {
                    grid.shared_numbers(
                        f.name,
                        col.clone(),
                        &shape,
                        f.units,
                        &format!("{} (on the grid)", f.description),
                    );
                }
                let shape = [n as u64];
                runs.shared_numbers(f.name, col.clone(), &shape, f.units, f.description);
            }
        }
    }
    r.add(runs);
    r.add(grid);
    for (i, rec) in results.series() {
        r.add(run_group(&format!("run{i:06}"), None, Some(rec)));
    }
    r
}
