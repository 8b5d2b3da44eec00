//! Helpers shared by the tests: the `atwood` binary, temporary folders, the GPU context
//! (or a skip), and the tools that read our files as users do (h5py, h5dump).

use atwood::gpu::GpuContext;
use std::path::Path;
use std::process::{Command, Output};

/// The `atwood` binary run with `args` in `dir` (no backtraces in its messages).
pub fn atwood_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_atwood"))
        .args(args)
        .current_dir(dir)
        .env("RUST_BACKTRACE", "0")
        .output()
        .expect("atwood runs")
}

/// `atwood ARGS` in `dir`, which must succeed; its standard output.
pub fn atwood_ok(dir: &Path, args: &[&str]) -> String {
    let out = atwood_in(dir, args);
    assert!(
        out.status.success(),
        "atwood {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `atwood ARGS` in `dir`, which must fail; its standard error.
pub fn atwood_fails(dir: &Path, args: &[&str]) -> String {
    let out = atwood_in(dir, args);
    assert!(!out.status.success(), "atwood {args:?} succeeded");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The `atwood` binary run with `args` in the repository (its `sweeps/` at hand).
pub fn atwood(args: &[&str]) -> Output {
    atwood_in(Path::new(env!("CARGO_MANIFEST_DIR")), args)
}

/// The file `sweeps/NAME` of the repository.
pub fn sweep_file(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("sweeps")
        .join(name)
}

/// A fresh temporary folder, removed when dropped.
pub fn tmp() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("atwood-test-")
        .tempdir()
        .expect("a temporary folder")
}

/// Finished runs in a sweep journal (its entry lines; 0 where there is none).
pub fn journal_entries(journal: &Path) -> usize {
    std::fs::read_to_string(journal).map_or(0, |t| {
        t.lines().filter(|l| l.contains(" {\"entry\":")).count()
    })
}

/// Whether the GPU tests must run (CI sets `ATWOOD_REQUIRE_GPU=1`, on lavapipe).
pub fn gpu_required() -> bool {
    std::env::var("ATWOOD_REQUIRE_GPU").as_deref() == Ok("1")
}

/// A context on the first adapter with SHADER_F64, or `None` (skip) off CI.
pub fn gpu_context() -> Option<GpuContext> {
    match GpuContext::new() {
        Ok(c) => {
            eprintln!("adapter: {:?}", c.adapter);
            Some(c)
        }
        Err(e) => {
            assert!(
                !gpu_required(),
                "ATWOOD_REQUIRE_GPU=1 but no suitable adapter: {e}"
            );
            eprintln!("skipping the GPU test: {e}");
            None
        }
    }
}

/// Whether a command that asked for the GPU path failed for want of an adapter where that is
/// allowed (off CI): the test then skips. Under `ATWOOD_REQUIRE_GPU=1` it never is.
pub fn gpu_missing(out: &Output) -> bool {
    let err = String::from_utf8_lossy(&out.stderr);
    let missing = !out.status.success() && err.contains("adapter") && !gpu_required();
    if missing {
        eprintln!("skipping: {err}");
    }
    missing
}

/// Whether `program args` runs. h5py and h5dump are installed by .ci/run: on a developer
/// machine without them a test says so and skips; in CI it fails.
pub fn tool_available(program: &str, args: &[&str]) -> bool {
    let ok = Command::new(program)
        .args(args)
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("CI").is_none(),
            "{program} {args:?} is needed in CI (.ci/run installs it)"
        );
        eprintln!("skipping: {program} {args:?} is not available");
    }
    ok
}

/// Whether h5py imports (see [`tool_available`]).
pub fn have_h5py() -> bool {
    tool_available("python3", &["-c", "import h5py"])
}

/// Whether xarray and h5netcdf import (see [`tool_available`]).
pub fn have_xarray() -> bool {
    tool_available("python3", &["-c", "import xarray, h5netcdf"])
}

/// Runs a Python check in `dir` and fails with its output.
pub fn python(dir: &Path, script: &str) {
    let py = Command::new("python3")
        .args(["-c", script])
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "{}{}",
        String::from_utf8_lossy(&py.stdout),
        String::from_utf8_lossy(&py.stderr)
    );
}

/// The sweep files `a` and `b` in `dir` hold the same datasets and attributes with the same
/// values bit for bit, the wall times (`wall_s`) and the root's creation time apart (h5py).
pub fn assert_same_sweep_files(dir: &Path, a: &str, b: &str) {
    python(
        dir,
        &format!(
            r#"
import h5py, numpy as np
a, b = h5py.File("{a}", "r"), h5py.File("{b}", "r")
def walk(g, out, p=""):
    for k in g:
        o = g[k]
        if isinstance(o, h5py.Group):
            walk(o, out, p + "/" + k)
        else:
            out[p + "/" + k] = o
da, db = {{}}, {{}}
walk(a, da); walk(b, db)
assert sorted(da) == sorted(db), set(da) ^ set(db)
for k in da:
    if k.endswith("wall_s"):
        continue
    x, y = da[k][()], db[k][()]
    assert x.dtype == y.dtype and x.shape == y.shape, k
    if x.dtype.kind == "f":
        assert np.array_equal(x.view(np.uint64), y.view(np.uint64)), k
    else:
        assert np.array_equal(x, y), k
    refs = ("DIMENSION_LIST", "REFERENCE_LIST")
    plain = lambda d: {{n: v for n, v in d.attrs.items() if n not in refs}}
    assert plain(da[k]) == plain(db[k]), k
    # Dimension scales are compared by what they name, not by address.
    scales = lambda d: [[s.name for s in dim.values()] for dim in d.dims]
    assert scales(da[k]) == scales(db[k]), k
for k in a.attrs:
    if k != "created_unix_s":
        assert np.array_equal(a.attrs[k], b.attrs[k]), k
"#
        ),
    );
}

/// `h5dump file` in `dir` reads all of it: it succeeds and says nothing on stderr (nothing
/// checked if h5dump is missing, off CI).
pub fn assert_h5dump_reads_all(dir: &Path, file: &str) {
    if !tool_available("h5dump", &["--version"]) {
        return;
    }
    let dump = Command::new("h5dump")
        .arg(file)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        dump.status.success() && dump.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&dump.stderr)
    );
}

/// `h5dump -H file` in `dir` succeeds; returns its output (`None` if h5dump is missing, off CI).
pub fn h5dump_header(dir: &Path, file: &str) -> Option<String> {
    if !tool_available("h5dump", &["--version"]) {
        return None;
    }
    let dump = Command::new("h5dump")
        .args(["-H", file])
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        dump.status.success(),
        "{}",
        String::from_utf8_lossy(&dump.stderr)
    );
    Some(String::from_utf8_lossy(&dump.stdout).into_owned())
}
