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
