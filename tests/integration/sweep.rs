//! `atwood sweep`: the HDF5 file read by h5py against `atwood run --json` of the same scenes,
//! results independent of the thread count, and a sweep killed with SIGKILL, resumed, ends
//! with the file of an uninterrupted sweep.

use crate::common;

use atwood::engine::Engine;
use atwood::sweep::Sweep;
use atwood::sweep::exec::{SweepOptions, journal_path, run_sweep};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::AtomicBool;

fn quick() -> PathBuf {
    common::sweep_file("quick.toml")
}

/// Writes `s.toml`: quick.toml at 200 segments per L with 2 x 6 runs of about 0.1 s each.
fn twelve_runs(dir: &Path) {
    let text = std::fs::read_to_string(quick())
        .unwrap()
        .replace("segments_per_length = 100", "segments_per_length = 200")
        .replace("values = [0, 1]", "values = [0, 0.5, 1, 1.5, 2, 2.5]");
    std::fs::write(dir.join("s.toml"), &text).unwrap();
}

/// Waits (at most a minute) until the journal holds `runs` finished runs.
fn wait_for_journal(journal: &Path, runs: usize) {
    let start = std::time::Instant::now();
    while common::journal_entries(journal) < runs && start.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let sweep = Sweep::load(&quick()).unwrap();
    let tmp = common::tmp();
    let dir = tmp.path();
    for threads in [1, 2, 8] {
        let opts = SweepOptions {
            engine: Engine::cpu(Some(threads)).unwrap(),
            out: dir.join(format!("t{threads}.h5")),
            resume: false,
            allow_other_build: false,
            force: true,
            progress: false,
            shard: None,
        };
        let out = run_sweep(&sweep, &opts, &AtomicBool::new(false)).unwrap();
        assert!(!out.stopped);
    }
    // Bitwise, every dataset and attribute but the wall times.
    common::assert_same_sweep_files(dir, "t1.h5", "t2.h5");
    common::assert_same_sweep_files(dir, "t1.h5", "t8.h5");
}

#[test]
fn an_existing_output_is_kept_without_force_and_dry_run_runs_nothing() {
    let tmp = common::tmp();
    let dir = tmp.path();
    let q = quick();
    let dry = common::atwood_in(dir, &["sweep", q.to_str().unwrap(), "--dry-run"]);
    assert!(dry.status.success());
    let text = String::from_utf8_lossy(&dry.stdout);
    assert!(
        text.contains(": 4 runs over [chain.pi2 (2), chain.pi3 (2)]"),
        "{text}"
    );
    assert!(text.contains("node-steps"), "{text}");
    assert!(!dir.join("quick.h5").exists());
    std::fs::write(dir.join("quick.h5"), b"precious").unwrap();
    let again = common::atwood_in(dir, &["sweep", q.to_str().unwrap(), "--quiet"]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    assert_eq!(std::fs::read(dir.join("quick.h5")).unwrap(), b"precious");
}

#[test]
fn h5py_reads_the_sweep_as_the_json_of_its_runs() {
    if !common::have_h5py() {
        return;
    }
    let tmp = common::tmp();
    let dir = tmp.path();
    let q = quick();
    // The CPU path, whatever adapter this machine has: compared bit by bit with `atwood run`.
    let run = common::atwood_in(
        dir,
        &[
            "sweep",
            q.to_str().unwrap(),
            "--out",
            "q.h5",
            "--quiet",
            "--backend",
            "cpu",
        ],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(String::from_utf8_lossy(&run.stdout).contains("t_LO vs theory: largest"));
    assert!(
        !journal_path(&dir.join("q.h5")).exists(),
        "journal removed when done"
    );
    // The same four scenes through `atwood run --json`, in grid order.
    let mut lines = String::new();
    for pi2 in ["0.15915494309189535", "0.5"] {
        for pi3 in ["0", "1"] {
            let r = common::atwood_in(
                dir,
                &[
                    "run",
                    q.to_str().unwrap(),
                    "--set",
                    &format!("chain.pi2={pi2}"),
                    "--set",
                    &format!("chain.pi3={pi3}"),
                    "--json",
                ],
            );
            assert!(r.status.success());
            lines.push_str(&String::from_utf8(r.stdout).unwrap());
        }
    }
    std::fs::write(dir.join("runs.jsonl"), lines).unwrap();
    let check = r#"
import h5py, json, math
f = h5py.File("q.h5", "r")
runs = [json.loads(l) for l in open("runs.jsonl")]
assert list(f.attrs["axes"]) == ["chain.pi2", "chain.pi3"], f.attrs["axes"]
assert list(f.attrs["shape"]) == [2, 2]
assert "[[sweep.axis]]" in f.attrs["sweep"] and f.attrs["backend"] == "cpu"
assert list(f["axes/pi2"][()]) == [0.15915494309189535, 0.5]
assert list(f["runs/done"][()]) == [1, 1, 1, 1]
for key, first in runs[0].items():
    if key in ("alpha_local", "alpha_local_err"):  # rows: run files only
        continue
    d = f["runs"][key]
    assert d.attrs["description"] and "units" in d.attrs, key
    assert d.shape[0] == 4, (key, d.shape)
    for i, r in enumerate(runs):
        v = r[key]
        if key == "wall_s":
            continue
        if isinstance(v, str):
            assert d.asstr()[i] == v, (key, i)
        elif v is None:
            assert all(math.isnan(x) for x in d[i].ravel()) if d.ndim > 1 else math.isnan(d[i]), (key, i)
        elif isinstance(v, list):
            assert list(d[i]) == v, (key, i, d[i], v)
        else:
            assert d[i] == v, (key, i, d[i], v)
g = f["grid/t_lo"]
assert g.shape == (2, 2) and g.attrs["units"] == "sqrt(L/a)"
assert g[1, 0] == runs[2]["t_lo"]
print("ok")
"#;
    common::python(dir, check);
    common::h5dump_header(dir, "q.h5");
}

#[test]
fn a_killed_sweep_resumes_to_the_file_of_an_uninterrupted_one() {
    if !common::have_h5py() {
        return;
    }
    let tmp = common::tmp();
    let dir = tmp.path();
    twelve_runs(dir);
    let full = common::atwood_in(
        dir,
        &[
            "sweep",
            "s.toml",
            "--out",
            "full.h5",
            "--threads",
            "1",
            "--quiet",
        ],
    );
    assert!(
        full.status.success(),
        "{}",
        String::from_utf8_lossy(&full.stderr)
    );

    let mut child = Command::new(env!("CARGO_BIN_EXE_atwood"))
        .args([
            "sweep",
            "s.toml",
            "--out",
            "part.h5",
            "--threads",
            "1",
            "--quiet",
        ])
        .current_dir(dir)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let journal = journal_path(&dir.join("part.h5"));
    wait_for_journal(&journal, 3);
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let done_before = common::journal_entries(&journal);
    assert!(
        (3..12).contains(&done_before),
        "killed after {done_before} runs"
    );

    let resumed = common::atwood_in(
        dir,
        &[
            "sweep",
            "s.toml",
            "--out",
            "part.h5",
            "--threads",
            "2",
            "--resume",
            "--quiet",
        ],
    );
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    let out = String::from_utf8_lossy(&resumed.stdout);
    assert!(out.contains("from the journal"), "{out}");
    let compare = r#"
import h5py
a, b = h5py.File("full.h5", "r"), h5py.File("part.h5", "r")
for k in a.attrs:
    if k != "created_unix_s":
        assert (a.attrs[k] == b.attrs[k]).all() if hasattr(a.attrs[k], "all") else a.attrs[k] == b.attrs[k], k
names = []
a.visit(names.append)
other = []
b.visit(other.append)
assert sorted(names) == sorted(other)
for n in names:
    if isinstance(a[n], h5py.Dataset) and not n.endswith("wall_s"):
        x, y = a[n][()], b[n][()]
        assert x.shape == y.shape, n
        assert (x == y).all() or ((x != x) == (y != y)).all() and ((x == y) | (x != x)).all(), n
print("same")
"#;
    common::python(dir, compare);
}

#[test]
fn ctrl_c_stops_cleanly_and_keeps_the_finished_runs() {
    let tmp = common::tmp();
    let dir = tmp.path();
    twelve_runs(dir);
    let child = Command::new(env!("CARGO_BIN_EXE_atwood"))
        .args([
            "sweep",
            "s.toml",
            "--out",
            "i.h5",
            "--threads",
            "1",
            "--quiet",
        ])
        .current_dir(dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let journal = journal_path(&dir.join("i.h5"));
    wait_for_journal(&journal, 2);
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let out = child.wait_with_output().unwrap();
    // Stopped, not finished: the status a shell gives a command ended by Ctrl-C.
    assert_eq!(out.status.code(), Some(130), "exit {:?}", out.status);
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(
        text.contains("stopped:") && text.contains("atwood sweep s.toml --out i.h5 --resume"),
        "{text}"
    );
    assert!(dir.join("i.h5").exists() && journal.exists());
    let resumed = common::atwood_in(
        dir,
        &["sweep", "s.toml", "--out", "i.h5", "--resume", "--quiet"],
    );
    assert!(resumed.status.success());
    assert!(String::from_utf8_lossy(&resumed.stdout).contains("12/12 runs"));
    assert!(!journal.exists());
}

/// Summary fields of one sweep on both backends agree to this (relative, with an absolute
/// floor of `BACKEND_ATOL` for values near zero such as `energy_balance`): the fits amplify
/// the node-level round-off differences (tests/integration/gpu.rs) to at most 6e-8 (measured on quick.toml:
/// dt_min 6.1e-8, Kbar at the window ends 2.3e-9, t_lo 6e-11, t* 3e-11).
const BACKEND_RTOL: f64 = 1e-6;
const BACKEND_ATOL: f64 = 1e-8;

#[test]
fn a_sweep_gives_the_same_summaries_on_both_backends() {
    if !common::have_h5py() {
        return;
    }
    let tmp = common::tmp();
    let dir = tmp.path();
    // quick.toml with series of every kind: the GPU path records them too.
    let q = dir.join("q.toml");
    std::fs::write(
        &q,
        std::fs::read_to_string(quick()).unwrap()
            + "\n[output]\nseries = [\"kbar\", \"delta_s\", \"tension_max\", \"shape\", \"collapse\"]\ninterval = 0.02\nshape_interval = 0.25\n",
    )
    .unwrap();
    for (backend, out) in [("cpu", "c.h5"), ("gpu", "g.h5")] {
        let r = common::atwood_in(
            dir,
            &[
                "sweep",
                q.to_str().unwrap(),
                "--out",
                out,
                "--quiet",
                "--backend",
                backend,
            ],
        );
        if !r.status.success() {
            let err = String::from_utf8_lossy(&r.stderr);
            assert!(
                backend == "gpu"
                    && err.contains("adapter")
                    && std::env::var("ATWOOD_REQUIRE_GPU").as_deref() != Ok("1"),
                "{backend}: {err}"
            );
            eprintln!("skipping the GPU half: {err}");
            return;
        }
    }
    let check = format!(
        r#"
import h5py, numpy as np
c, g = h5py.File("c.h5", "r"), h5py.File("g.h5", "r")
assert c.attrs["backend"] == "cpu" and c.attrs["adapter"] == "none"
assert g.attrs["backend"] == "gpu" and g.attrs["adapter"] != "none", dict(g.attrs)
# Solver internals (Newton against chord iterations, round-off-level residuals) and timings
# are not results.
skip = {{"wall_s", "newton_iters_max", "newton_iters_mean", "max_length_residual"}}
assert set(c["runs"]) == set(g["runs"])
for k in c["runs"]:
    if k in skip:
        continue
    a, b = c["runs"][k], g["runs"][k]
    if a.dtype.kind in "fiu":
        a, b = a[()].astype(float), b[()].astype(float)
        assert (np.isnan(a) == np.isnan(b)).all(), k
        m = ~np.isnan(a)
        assert np.allclose(a[m], b[m], rtol={BACKEND_RTOL}, atol={BACKEND_ATOL}), (k, a, b)
    else:
        assert list(a.asstr()) == list(b.asstr()), (k, list(a.asstr()), list(b.asstr()))
# The series, snapshots and collapse profiles of every run.
runs = sorted(k for k in c if k.startswith("run") and k != "runs")
assert runs and runs == sorted(k for k in g if k.startswith("run") and k != "runs"), (list(c), list(g))
n = 0
def same(name, a):
    global n
    if isinstance(a, h5py.Dataset):
        b = g[a.name]
        x, y = a[()].astype(float), b[()].astype(float)
        assert x.shape == y.shape, (a.name, x.shape, y.shape)
        assert (np.isnan(x) == np.isnan(y)).all(), a.name
        m = ~np.isnan(x)
        assert np.allclose(x[m], y[m], rtol={BACKEND_RTOL}, atol={BACKEND_ATOL}), a.name
        n += 1
for r in runs:
    c[r].visititems(same)
assert n >= 4 * 6, n
print("ok")
"#
    );
    common::python(dir, &check);
}
