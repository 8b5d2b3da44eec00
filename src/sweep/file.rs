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
//! /runs/run         the run index (the dimension `run`); /runs/bound: the dimension of a
//!                   window's two ends
//! /grid/KEY         the grid fields (`Store::Grid`) reshaped to the grid, for pcolormesh
//! /grid/AXIS        the axis values again, as the grid's coordinates
//! /runNNNNNN/...    series of run NNNNNN, only when the scene asks for series
//! ```
//!
//! Every dataset names its dimensions as dimension scales (`crate::store::scales`): the
//! axes in `/axes` and `/grid`, `run` (and `bound`) in `/runs`, whose datasets also list the
//! axis columns in `coordinates` (the netCDF convention for coordinates along `run`).

use super::results::{Column, Results};
use super::{Sweep, axis_name, grid_point};
use crate::store::run::run_group;
use crate::store::{Attr, Group, Provenance, root};
use crate::summary::{Store, field};

/// Units of an axis: those of the summary field of its name, else dimensionless.
fn axis_units(name: &str) -> &'static str {
    field(name).map_or("1", |f| f.units)
}

/// The `long_name` of an axis's coordinates (a plot's axis label): the description of the
/// summary field of its name, else its key.
fn axis_long_name(key: &str) -> String {
    field(axis_name(key)).map_or(key.to_string(), |f| f.description.to_string())
}

/// Adds the axis `a` to `g` as the coordinates of its dimension.
fn add_axis(g: &mut Group, a: &super::Axis) {
    let name = axis_name(&a.key);
    g.column(
        name,
        a.values.clone(),
        axis_units(name),
        &format!("values of the axis {}", a.key),
    );
    let d = g.dataset_mut(name).expect("just added");
    d.dims = vec![name.to_string()];
    d.attrs
        .push(("long_name".into(), Attr::Fixed(axis_long_name(&a.key))));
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
        add_axis(&mut axes, a);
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
    runs.indices(
        "run",
        n as u64,
        "run index (the group runNNNNNN of a run's series)",
    );
    runs.dimension("bound", 2);
    let axis_names: Vec<&str> = sweep.axes.iter().map(|a| axis_name(&a.key)).collect();
    runs.name_dims(|d| match d.shape().len() {
        1 => vec!["run".to_string()],
        _ => vec!["run".to_string(), "bound".to_string()],
    });
    let coordinates = axis_names.join(" ");
    for d in &mut runs.datasets {
        if !axis_names.contains(&d.name.as_str()) && d.name != "run" && !coordinates.is_empty() {
            d.attrs
                .push(("coordinates".into(), Attr::Fixed(coordinates.clone())));
        }
    }
    // The grid's coordinates: each axis's values, unless a grid field has its name.
    let named = !sweep.axes.is_empty()
        && axis_names
            .iter()
            .all(|a| !grid.datasets.iter().any(|d| d.name == *a));
    if named {
        grid.name_dims(|_| axis_names.iter().map(|a| a.to_string()).collect());
        for a in &sweep.axes {
            add_axis(&mut grid, a);
        }
    }
    r.add(runs);
    r.add(grid);
    for (i, rec) in results.series() {
        r.add(run_group(&format!("run{i:06}"), None, Some(rec)));
    }
    r
}
