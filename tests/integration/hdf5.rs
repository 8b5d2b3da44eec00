//! `atwood run --out run.h5`: h5py (as a user would) and h5dump read the file back, and its
//! summary equals the `--json` output of the same run.

use crate::common;

#[test]
fn h5py_reads_back_the_summary_series_and_snapshots() {
    if !common::have_h5py() {
        return;
    }
    let tmp = common::tmp();
    let dir = tmp.path();
    let scene = dir.join("scene.toml");
    std::fs::write(
        &scene,
        "[chain]\npi2 = 0.15915494309189535\n[numerics]\nsegments_per_length = 500\nt_end = 1.45\n\
         [output]\nseries = [\"kbar\", \"s_mean\", \"v_hang\", \"v_free_end\", \"delta_s\", \
         \"theta_star\", \"delta_l\", \"tension_max\", \"shape\", \"collapse\"]\n\
         interval = 0.002\nshape_interval = 0.1\n",
    )
    .unwrap();
    let out = dir.join("run.h5");
    let json = dir.join("run.json");
    let run = common::atwood_in(
        dir,
        &[
            "run",
            scene.to_str().unwrap(),
            "--json",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    std::fs::write(&json, &run.stdout).unwrap();
    // Without --force an existing file is kept.
    let again = common::atwood_in(
        dir,
        &[
            "run",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));

    let check = format!(
        r#"
import h5py, json, math
f = h5py.File({h5:?}, "r")
s = json.load(open({js:?}))
g = f["run0000"]
assert g.attrs["status"] == s["status"] == "snapped", (g.attrs["status"], s["status"])
assert f.attrs["backend"] == "cpu" and f.attrs["precision"] == "f64"
assert "segments_per_length = 500" in f.attrs["scene"]
n = 0
for key, value in s.items():
    d = g["summary"][key]
    assert d.attrs["description"], key
    assert "units" in d.attrs, key
    if isinstance(value, str):
        assert d.asstr()[0] == value, key
    elif value is None:
        assert math.isnan(d[0]), key
    elif isinstance(value, list):
        assert d.shape[0] == len(value), key
        flat = [x for row in value for x in (row if isinstance(row, list) else [row])]
        assert all(abs(a - b) <= 1e-12 * max(1, abs(b)) for a, b in zip(d[()].ravel(), flat)), key
    else:
        assert abs(d[0] - value) <= 1e-12 * max(1.0, abs(value)), (key, d[0], value)
    n += 1
series = g["series"]
m = series["t"].shape[0]
assert m > 100
for name in ["kbar", "s_mean", "v_hang", "v_free_end", "delta_s", "theta_star", "delta_l", "tension_max"]:
    assert series[name].shape == (m,), name
    assert series[name].attrs["units"] is not None and series[name].attrs["description"], name
t = series["t"][()]
assert all(b > a for a, b in zip(t, t[1:]))
dl, ds, th = series["delta_l"][()], series["delta_s"][()], series["theta_star"][()]
for a, b, c in zip(dl, ds, th):
    if not math.isnan(a):
        assert abs(a - (b - s["pi2"] * c)) < 1e-12
x = g["shape/x"]
assert x.ndim == 3 and x.shape[1] == s["segments"] + 1 and x.shape[2] == 2, x.shape
assert g["shape/t"].shape[0] == x.shape[0]
c = g["collapse"]
assert c["stilde"].shape == c["kappa_over_kbar"].shape and c["stilde"].shape[1] == 500
print("checked", n, "summary keys,", m, "samples")
"#,
        h5 = out.to_str().unwrap(),
        js = json.to_str().unwrap()
    );
    common::python(dir, &check);
    if let Some(header) = common::h5dump_header(dir, out.to_str().unwrap()) {
        assert!(header.contains("DATASET \"kappa_over_kbar\""), "{header}");
    }
}

/// A tree with datasets above `DEFERRED_DATASET_BYTES` is written in two parts (the small
/// datasets at once, then each large one in its own commit): h5py reads from it exactly what
/// it reads from the same tree encoded whole, its dimension scales included (filled in after
/// the last commit), and h5dump reads all of it without an error.
#[test]
fn a_large_tree_written_a_dataset_at_a_time_reads_as_the_whole_tree() {
    use atwood::store::{
        Attr, DEFERRED_DATASET_BYTES, Group, Provenance, encode, root, write_atomic, write_tree,
    };
    use std::sync::Arc;
    let tmp = common::tmp();
    let dir = tmp.path();
    let n = 3 * DEFERRED_DATASET_BYTES / 8;
    let mut r = root("sweep", "[chain]\npi2 = 0.1\n", &Provenance::default());
    r.attr("shape", Attr::U64s(vec![n as u64 / 4, 4]));
    let col = Arc::new(
        (0..n)
            .map(|i| (i as f64).sqrt() - 7.0)
            .collect::<Vec<f64>>(),
    );
    let mut runs = Group::new("runs");
    runs.column("small", vec![1.0, f64::NAN, 3.0], "1", "a small column");
    runs.shared_numbers("big", col.clone(), &[n as u64], "T", "a large column");
    let pairs: Vec<f64> = (0..2 * n).map(|i| i as f64 * 0.5).collect();
    runs.numbers(
        "pairs",
        pairs,
        &[n as u64, 2],
        "T",
        "a large [n, 2] dataset",
    );
    let codes: Vec<u32> = (0..n as u32).map(|i| i % 3).collect();
    let table = vec![
        "not_run".into(),
        "snapped".into(),
        "compressed, at t = 0.25".into(),
    ];
    runs.coded_texts(
        "status",
        Arc::new(codes),
        Arc::new(table),
        "",
        "texts by code",
    );
    runs.column("run", (0..n).map(|i| i as f64).collect(), "1", "run index");
    runs.dimension("bound", 2);
    runs.name_dims(|d| match (d.name.as_str(), d.shape().len()) {
        ("small", _) => vec![],
        (_, 1) => vec!["run".into()],
        _ => vec!["run".into(), "bound".into()],
    });
    let mut grid = Group::new("grid");
    grid.shared_numbers(
        "big",
        col,
        &[n as u64 / 4, 4],
        "T",
        "the large column on a grid",
    );
    grid.column(
        "a",
        (0..n / 4).map(|i| i as f64).collect(),
        "1",
        "first axis",
    );
    grid.column("b", vec![1.0, 2.0, 3.0, 4.0], "1", "second axis");
    grid.name_dims(|d| match d.name.as_str() {
        "big" => vec!["a".into(), "b".into()],
        axis => vec![axis.into()],
    });
    r.add(runs);
    r.add(grid);
    write_atomic(&dir.join("whole.h5"), &encode(r.clone()).unwrap()).unwrap();
    write_tree(&dir.join("parts.h5"), r).unwrap();
    if !common::have_h5py() {
        return;
    }
    common::assert_same_sweep_files(dir, "whole.h5", "parts.h5");
    common::python(
        dir,
        &format!(
            r#"
import h5py
f = h5py.File("parts.h5", "r")
assert f["runs/big"].shape == ({n},) and f["grid/big"].shape == ({n} // 4, 4)
assert list(f["runs/status"].asstr()[:4]) == ["not_run", "snapped", "compressed, at t = 0.25", "not_run"]
assert f["runs/big"].attrs["units"] == "T"
names = lambda d: [[s.name for s in dim.values()] for dim in d.dims]
assert names(f["runs/big"]) == [["/runs/run"]] and names(f["runs/pairs"]) == [["/runs/run"], ["/runs/bound"]]
assert names(f["grid/big"]) == [["/grid/a"], ["/grid/b"]] and names(f["runs/small"]) == [[]]
assert len(f["runs/run"].attrs["REFERENCE_LIST"]) == 3
"#
        ),
    );
    common::assert_h5dump_reads_all(dir, "parts.h5");
}
