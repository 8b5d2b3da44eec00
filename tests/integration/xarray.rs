//! xarray (through its `h5netcdf` engine, as a physicist opens a file) sees every file's
//! datasets over named dimensions with their coordinates, not phony ones: a sweep's grid
//! over its axes and its runs over `run`, a run file's series over `t` and its shapes over
//! (`t`, `node`, `xy`), a converge table over `row`; and the values it reads are h5py's.
//! h5py's `Dataset.dims` names the same scales, and h5dump reads the files without a word.

use crate::common;

/// The Python that checks, for `file`, that no group xarray opens has a phony dimension
/// and that each variable's values are h5py's (NaN equal to NaN).
const SAME_AS_H5PY: &str = r#"
import h5py, numpy as np, xarray as xr
def same_as_h5py(file, group):
    ds = xr.open_dataset(file, engine="h5netcdf", group=group)
    assert not [d for d in ds.dims if str(d).startswith("phony")], (group, dict(ds.sizes))
    g = h5py.File(file, "r")[group]
    for name, v in ds.variables.items():
        h = g[name]
        assert v.shape == h.shape, (group, name)
        if h.dtype.kind == "f":
            assert np.array_equal(v.values, h[()], equal_nan=True), (group, name)
        else:
            assert list(v.values) == list(h.asstr()[()]), (group, name)
        assert "units" in v.attrs and v.attrs["long_name"], (group, name)
        # h5py names the same scales: the dimensions' own datasets in the group.
        scales = [[s.name.split("/")[-1] for s in dim.values()] for dim in h.dims]
        # Attached both ways: DIMENSION_LIST names the scale, REFERENCE_LIST the axis.
        for axis, dim in enumerate(h.dims):
            for s in dim.values():
                assert h5py.h5ds.is_attached(h.id, s.id, axis), (group, name, axis)
                users = [(g.file[r].name, int(a)) for r, a in s.attrs["REFERENCE_LIST"]]
                assert (h.name, axis) in users, (group, name, axis, users)
        assert scales == [[d] for d in v.dims] or list(v.dims) == [name], (group, name, scales)
    return ds
"#;

#[test]
fn xarray_opens_a_sweep_with_its_axes_and_runs_as_dimensions() {
    if !common::have_xarray() {
        return;
    }
    let tmp = common::tmp();
    let dir = tmp.path();
    let sweep = common::sweep_file("quick.toml");
    common::atwood_ok(
        dir,
        &["sweep", sweep.to_str().unwrap(), "--out", "s.h5", "--quiet"],
    );
    common::python(
        dir,
        &format!(
            r#"{SAME_AS_H5PY}
f = h5py.File("s.h5", "r")
axes = [a.split(".")[-1] for a in f.attrs["axes"]]
assert axes == ["pi2", "pi3"], axes
g = same_as_h5py("s.h5", "grid")
assert dict(g.sizes) == {{a: len(f["axes"][a]) for a in axes}}, dict(g.sizes)
for a in axes:
    assert np.array_equal(g[a].values, f["axes"][a][()]), a
    assert a in g.indexes, a
assert g.t_star.dims == ("pi2", "pi3") and g.t_lo.attrs["units"] == "sqrt(L/a)"
row = g.t_lo.sel(pi2=0.16, method="nearest")
assert row.dims == ("pi3",) and float(row.pi2) == f["axes"]["pi2"][0]
r = same_as_h5py("s.h5", "runs")
n = len(f["runs"]["done"])
assert dict(r.sizes) == {{"run": n, "bound": 2}}, dict(r.sizes)
assert r.t_lo_window.dims == ("run", "bound") and r.t_lo.dims == ("run",)
assert list(r.run.values) == list(range(n))
for a in axes:
    assert a in r.coords and np.array_equal(r[a].values, f["runs"][a][()]), a
assert "bound" not in r.variables, "a dimension without coordinates is not a variable"
assert r.where(r.pi3 == 1.0, drop=True).sizes["run"] == 2
a = same_as_h5py("s.h5", "axes")
assert list(a.coords) == axes
print("ok")
"#
        ),
    );
    common::assert_h5dump_reads_all(dir, "s.h5");
}

#[test]
fn xarray_opens_a_run_file_over_time_nodes_and_rows() {
    if !common::have_xarray() {
        return;
    }
    let tmp = common::tmp();
    let dir = tmp.path();
    std::fs::write(
        dir.join("scene.toml"),
        "[chain]\npi2 = 0.15915494309189535\n[numerics]\nsegments_per_length = 100\nt_end = 1.45\n\
         [output]\nseries = [\"kbar\", \"v_hang\", \"shape\", \"collapse\"]\n\
         interval = 0.01\nshape_interval = 0.2\n",
    )
    .unwrap();
    common::atwood_ok(dir, &["run", "scene.toml", "--out", "r.h5"]);
    common::python(
        dir,
        &format!(
            r#"{SAME_AS_H5PY}
f = h5py.File("r.h5", "r")["run0000"]
s = same_as_h5py("r.h5", "run0000/series")
assert dict(s.sizes) == {{"t": len(f["series/t"])}} and s.kbar.dims == ("t",)
assert "t" in s.indexes
sh = same_as_h5py("r.h5", "run0000/shape")
m, nodes, _ = f["shape/x"].shape
assert sh.x.dims == ("t", "node", "xy") and dict(sh.sizes) == {{"t": m, "node": nodes, "xy": 2}}
assert list(sh.node.values) == list(range(nodes))
c = same_as_h5py("r.h5", "run0000/collapse")
assert c.stilde.dims == ("t", "node") and c.kbar.dims == ("t",)
sm = same_as_h5py("r.h5", "run0000/summary")
assert sm.t_lo.dims == ("run",) and sm.t_lo_window.dims == ("bound",)
assert sm.alpha_local.dims == ("alpha_local_row", "alpha_local_column"), sm.alpha_local.dims
print("ok")
"#
        ),
    );
    common::assert_h5dump_reads_all(dir, "r.h5");
}

#[test]
fn xarray_opens_a_converge_table_over_its_rows() {
    if !common::have_xarray() {
        return;
    }
    let tmp = common::tmp();
    let dir = tmp.path();
    std::fs::write(
        dir.join("l.toml"),
        "[chain]\npi2 = 0.15915494309189535\n[numerics]\nt_end = 1.2\n\
         [converge]\nsegments_per_length = [50, 100]\nreference_segments_per_length = 200\n",
    )
    .unwrap();
    common::atwood_ok(dir, &["converge", "l.toml", "--out", "wp.h5"]);
    common::python(
        dir,
        &format!(
            r#"{SAME_AS_H5PY}
c = same_as_h5py("wp.h5", "converge")
assert dict(c.sizes) == {{"row": 2}} and c.error_t_lo.dims == ("row",)
assert list(c.segments_per_length.values) == [50, 100]
print("ok")
"#
        ),
    );
    common::assert_h5dump_reads_all(dir, "wp.h5");
}
