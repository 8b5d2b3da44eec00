//! Helpers shared by the tests that read our files as users do (h5py, h5dump).

use std::path::Path;
use std::process::Command;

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
