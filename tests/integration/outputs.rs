//! Nothing mixed, nothing false: a resume that checks what it resumes, outputs that only ever
//! replace a regular file the user meant, one writer per output, the exit status of a stopped
//! sweep, a backend's refusal before any output, messages that name the key, and big sweeps
//! that say what they cost before they start.

use crate::common::{self, atwood_in, journal_entries};
use atwood::cpu::run::run_scene_recorded;
use atwood::sweep::Sweep;
use atwood::sweep::journal::{Identity, Journal, digest, journal_path};
use std::path::Path;
use std::process::{Command, Output, Stdio};

/// Four quick runs (about 0.05 s each).
const FOUR: &str = "[chain]\npi2 = 0.5\n[numerics]\nsegments_per_length = 40\nt_end = 0.3\n\
                    [[sweep.axis]]\nkey = \"chain.pi3\"\nvalues = [0, 0.5, 1, 1.5]\n";

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn sweep_in(dir: &Path, args: &[&str]) -> Output {
    let mut all = vec!["sweep"];
    all.extend_from_slice(args);
    all.push("--quiet");
    atwood_in(dir, &all)
}

/// Writes `s.toml` with `text`, and the journal of an interrupted sweep of it that finished
/// the runs `done` (computed as the sweep computes them), as the engine writes it.
fn interrupted(dir: &Path, text: &str, done: &[usize]) -> Sweep {
    std::fs::write(dir.join("s.toml"), text).unwrap();
    let sweep = Sweep::load(&dir.join("s.toml")).unwrap();
    let id = Identity::of(&sweep);
    let mut j = Journal::start(&journal_path(&dir.join("s.h5")), &id, false).unwrap();
    for &i in done {
        let (s, rec) = run_scene_recorded(&sweep.runs[i]);
        j.append(i, &id.scene(i), &s, rec.as_ref()).unwrap();
    }
    sweep
}

/// The lines of the journal of `s.h5` in `dir`.
fn journal_lines(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(journal_path(&dir.join("s.h5")))
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect()
}

fn write_journal(dir: &Path, lines: &[String]) {
    std::fs::write(journal_path(&dir.join("s.h5")), lines.join("\n") + "\n").unwrap();
}

/// A line with its JSON changed by `edit` and its checksum made again (a line that proves
/// itself but says something else).
fn resealed(line: &str, edit: impl Fn(&str) -> String) -> String {
    let body = edit(line.split_once(' ').unwrap().1);
    format!("{} {body}", digest(&body))
}

#[test]
fn resume_refuses_another_sweep_and_names_what_differs() {
    let tmp = common::tmp();
    let dir = tmp.path();
    interrupted(dir, FOUR, &[0]);
    // Other axis values, the same number of runs.
    std::fs::write(dir.join("s.toml"), FOUR.replace("1.5]", "2]")).unwrap();
    let r = sweep_in(dir, &["s.toml", "--resume"]);
    assert!(!r.status.success());
    let e = stderr(&r);
    assert!(
        e.contains("the journal is of another sweep: the sweep file differs from line 8")
            && e.contains("values = [0, 0.5, 1, 1.5]")
            && e.contains("values = [0, 0.5, 1, 2]"),
        "{e}"
    );
    // Another base resolution.
    std::fs::write(dir.join("s.toml"), FOUR.replace("= 40", "= 50")).unwrap();
    let e = stderr(&sweep_in(dir, &["s.toml", "--resume"]));
    assert!(e.contains("differs from line 4"), "{e}");
    // Another number of runs.
    std::fs::write(dir.join("s.toml"), FOUR.replace(", 1.5]", "]")).unwrap();
    let e = stderr(&sweep_in(dir, &["s.toml", "--resume"]));
    assert!(e.contains("it has 4 runs, this sweep 3"), "{e}");
    // Nothing was run or written.
    assert!(!dir.join("s.h5").exists());
    assert_eq!(journal_entries(&journal_path(&dir.join("s.h5"))), 1);
}

#[test]
fn resume_refuses_another_build_unless_allowed() {
    let tmp = common::tmp();
    let dir = tmp.path();
    interrupted(dir, FOUR, &[0, 1]);
    let mut lines = journal_lines(dir);
    lines[0] = resealed(&lines[0], |b| {
        b.replace("\"git_commit\":\"", "\"git_commit\":\"another-")
    });
    write_journal(dir, &lines);
    let r = sweep_in(dir, &["s.toml", "--resume"]);
    let e = stderr(&r);
    assert!(!r.status.success() && e.contains("commit another-"), "{e}");
    assert!(e.contains("--allow-other-build"), "{e}");
    let r = sweep_in(dir, &["s.toml", "--resume", "--allow-other-build"]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(
        String::from_utf8_lossy(&r.stdout).contains("4/4 runs (2 from the journal)"),
        "{}",
        String::from_utf8_lossy(&r.stdout)
    );
}

#[test]
fn lines_that_do_not_prove_themselves_are_reported_and_their_runs_run_again() {
    let tmp = common::tmp();
    let dir = tmp.path();
    let sweep = interrupted(dir, FOUR, &[0, 1, 2]);
    let mut lines = journal_lines(dir);
    assert_eq!(lines.len(), 5, "identity, holder, three entries");
    // Run 1's t_final edited by hand; run 2's entry given run 3's index with a new checksum (it
    // proves itself, but its scene is not run 3's); a garbage line; the last cut short.
    let t_final = |l: &str| {
        let v: serde_json::Value = serde_json::from_str(l.split_once(' ').unwrap().1).unwrap();
        v["entry"]["summary"]["t_final"].to_string()
    };
    let original = t_final(&lines[3]);
    lines[3] = lines[3].replace(&format!("\"t_final\":{original}"), "\"t_final\":0.5");
    assert_ne!(t_final(&lines[3]), original, "the edit took");
    lines[4] = resealed(&lines[4], |b| b.replace("\"index\":2", "\"index\":3"));
    lines.push("not a journal line".into());
    let cut = lines[2].clone();
    lines.push(cut[..cut.len() / 2].to_string());
    write_journal(dir, &lines);
    let r = sweep_in(dir, &["s.toml", "--resume"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let e = stderr(&r);
    assert!(
        e.contains("3 line(s) of the journal could not be trusted")
            && e.contains("the first is line 4")
            && e.contains("1 entr(ies) are of another scene")
            && e.contains("their runs run again"),
        "{e}"
    );
    let out = String::from_utf8_lossy(&r.stdout);
    assert!(out.contains("4/4 runs (1 from the journal)"), "{out}");
    // The file holds the runs as computed, not as edited.
    if common::have_h5py() {
        let expect = run_scene_recorded(&sweep.runs[1]).0.t_final;
        common::python(
            dir,
            &format!(
                "import h5py\nt = h5py.File('s.h5', 'r')['runs/t_final'][()]\nassert t[1] == {expect:?} != 0.5, t\n"
            ),
        );
    }
}

#[test]
fn outputs_replace_only_a_regular_file_the_user_meant() {
    let tmp = common::tmp();
    let dir = tmp.path();
    std::fs::write(dir.join("s.toml"), FOUR).unwrap();
    let refused = |args: &[&str], says: &str| {
        let r = sweep_in(dir, args);
        let e = stderr(&r);
        assert!(!r.status.success() && e.contains(says), "{args:?}: {e}");
    };
    // A device stays a device, with or without --force (a null device of our own, made where
    // the test may: as root, as CI runs; /dev/null itself is not put at risk).
    let dev = dir.join("dev.h5");
    let made = Command::new("mknod")
        .args([dev.to_str().unwrap(), "c", "1", "3"])
        .status()
        .is_ok_and(|s| s.success());
    if made {
        refused(&["s.toml", "--out", "dev.h5", "--force"], "is a device");
        assert!(!dev.is_file(), "the device was replaced by a file");
    } else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI runs as root and can make a device node"
        );
        eprintln!("skipping the device case: mknod needs root");
    }
    // A FIFO.
    let fifo = dir.join("fifo.h5");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    refused(&["s.toml", "--out", "fifo.h5", "--force"], "is a FIFO");
    // A folder: refused before any run, nothing left behind.
    std::fs::create_dir(dir.join("d.h5")).unwrap();
    refused(&["s.toml", "--out", "d.h5"], "is a directory");
    assert_eq!(std::fs::read_dir(dir.join("d.h5")).unwrap().count(), 0);
    // The input itself, as the default output (the sweep file named s2.h5).
    std::fs::write(dir.join("s2.h5"), FOUR).unwrap();
    refused(&["s2.h5", "--force"], "is the input file of this command");
    assert_eq!(std::fs::read_to_string(dir.join("s2.h5")).unwrap(), FOUR);
    // A link, dangling or not, is not replaced by a file.
    std::os::unix::fs::symlink("nowhere.h5", dir.join("dangling.h5")).unwrap();
    refused(
        &["s.toml", "--out", "dangling.h5"],
        "is a symbolic link (to nowhere.h5)",
    );
    std::fs::write(dir.join("target.h5"), b"kept").unwrap();
    std::os::unix::fs::symlink("target.h5", dir.join("link.h5")).unwrap();
    refused(
        &["s.toml", "--out", "link.h5", "--force"],
        "is a symbolic link",
    );
    assert_eq!(std::fs::read(dir.join("target.h5")).unwrap(), b"kept");
    assert!(
        std::fs::symlink_metadata(dir.join("link.h5"))
            .unwrap()
            .file_type()
            .is_symlink()
    );
    // No temporary file or journal was left by any refusal.
    let left: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp-") || n.ends_with(".journal"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn a_failed_write_leaves_no_temporary_file() {
    let tmp = common::tmp();
    let dir = tmp.path();
    // The rename fails: the target is a folder that is not empty.
    let target = dir.join("busy.h5");
    std::fs::create_dir(&target).unwrap();
    std::fs::write(target.join("x"), b"x").unwrap();
    assert!(atwood::store::write_atomic(&target, b"bytes").is_err());
    let names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["busy.h5"]);
}

/// Starts `atwood sweep ARGS` in `dir` without waiting.
fn spawn_sweep(dir: &Path, args: &[&str]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_atwood"))
        .arg("sweep")
        .args(args)
        .arg("--quiet")
        .current_dir(dir)
        .env("RUST_BACKTRACE", "0")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Twelve runs of about a tenth of a second each on one thread, of different lengths: they
/// end one after the other, also where they share a lane group (which steps runs of one chain
/// side by side: runs of one length would end together, the sweep's last moments).
fn slow(dir: &Path) {
    let text = FOUR
        .replace("= 40", "= 120")
        .replace("key = \"chain.pi3\"", "key = \"numerics.t_end\"")
        .replace(
            "[0, 0.5, 1, 1.5]",
            "[0.15, 0.25, 0.35, 0.45, 0.55, 0.65, 0.75, 0.85, 0.95, 1.05, 1.15, 1.25]",
        );
    std::fs::write(dir.join("s.toml"), text).unwrap();
}

#[test]
fn one_writer_per_output() {
    let tmp = common::tmp();
    let dir = tmp.path();
    // Two sweeps started together on one output: exactly one runs, every time.
    slow(dir);
    for trial in 0..6 {
        let _ = std::fs::remove_file(dir.join("s.h5"));
        let (a, b) = (spawn_sweep(dir, &["s.toml"]), spawn_sweep(dir, &["s.toml"]));
        let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
        assert_eq!(
            a.status.success() as u8 + b.status.success() as u8,
            1,
            "trial {trial}: {} / {}",
            stderr(&a),
            stderr(&b)
        );
        let loser = if a.status.success() { &b } else { &a };
        let e = stderr(loser);
        assert!(
            e.contains("another atwood process") || e.contains("exists") || e.contains("is there"),
            "{e}"
        );
        assert!(!journal_path(&dir.join("s.h5")).exists());
    }
    // A sweep in flight: a second one, even with --force, refuses at once and names its pid.
    slow(dir);
    let first = spawn_sweep(dir, &["s.toml", "--out", "x.h5", "--threads", "1"]);
    let journal = journal_path(&dir.join("x.h5"));
    let start = std::time::Instant::now();
    while journal_entries(&journal) < 1 && start.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // Held in flight (stopped, its lock held) while the others try: a sweep this small ends
    // within a second, sooner than two more processes start on a busy machine.
    let signal = |sig: &str| {
        let ok = std::process::Command::new("kill")
            .args([sig, &first.id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok, "kill {sig}");
    };
    signal("-STOP");
    let second = sweep_in(dir, &["s.toml", "--out", "x.h5", "--force"]);
    let e = stderr(&second);
    assert!(
        !second.status.success()
            && e.contains(&format!("another atwood process (pid {})", first.id())),
        "{e}"
    );
    let resume = sweep_in(dir, &["s.toml", "--out", "x.h5", "--resume"]);
    assert!(!resume.status.success() && stderr(&resume).contains("another atwood process"));
    signal("-CONT");
    let first = first.wait_with_output().unwrap();
    assert!(first.status.success(), "{}", stderr(&first));
}

#[test]
fn a_refusal_of_the_backend_comes_before_any_output() {
    use atwood::gpu::step::{node_count, plane};
    let tmp = common::tmp();
    let dir = tmp.path();
    // Runs of about 616 000 nodes: above lavapipe's 128 MiB binding for the node planes, so
    // the GPU path refuses them. An adapter with larger bindings would run them: skip there.
    let text = FOUR
        .replace("pi2 = 0.5", "pi2 = 0.05\npulled_length = 5.0")
        .replace("segments_per_length = 40", "segments_per_length = 100000");
    let scene = atwood::scene::Scene {
        pulled_length: 5.0,
        ..atwood::scene::Scene::with_defaults(0.05, 0.0, 100_000)
    };
    let node_bytes = (node_count(&scene) * plane::NODE_PLANE_BYTES) as u64;
    if let Ok(ctx) = atwood::gpu::GpuContext::new()
        && node_bytes <= ctx.adapter.max_storage_binding
    {
        eprintln!("skipping: the runs fit this adapter's bindings");
        return;
    }
    std::fs::write(dir.join("s.toml"), text).unwrap();
    // (--yes: past the size guard, which would also stop it before any output.)
    let r = sweep_in(dir, &["s.toml", "--backend", "gpu", "--yes"]);
    assert!(!r.status.success());
    let e = stderr(&r);
    // Refused by the GPU path, or for want of an adapter: either way before any output.
    assert!(e.contains("--backend cpu") || e.contains("adapter"), "{e}");
    assert!(!dir.join("s.h5").exists() && !journal_path(&dir.join("s.h5")).exists());
}

#[test]
fn messages_name_the_key_and_what_is_expected() {
    let tmp = common::tmp();
    let dir = tmp.path();
    let reference = common::sweep_file("reference.toml");
    let reference = reference.to_str().unwrap();
    let run = |set: &str| {
        atwood_in(
            dir,
            &[
                "run",
                reference,
                "--set",
                "numerics.t_end=0.02",
                "--set",
                set,
                "--json",
            ],
        )
    };
    // A bare word is taken as the string it means.
    let r = run("numerics.scheme=fast_projection");
    assert!(r.status.success(), "{}", stderr(&r));
    // No value.
    let e = stderr(&run("chain.pi2="));
    assert!(
        e.contains("--set chain.pi2=: no value for chain.pi2 after '='"),
        "{e}"
    );
    // A word where a number is expected: the key and the type.
    let e = stderr(&run("chain.pi2=abc"));
    assert!(
        e.contains("--set chain.pi2=abc: invalid type: string \"abc\", expected f64"),
        "{e}"
    );
    // A huge number is printed short.
    let e = stderr(&run("chain.pi2=1e308"));
    assert!(
        e.contains("chain.pi2 = 1e308 is out of range: allowed (0, 10]"),
        "{e}"
    );
    // A NaN in an axis names the key.
    std::fs::write(
        dir.join("n.toml"),
        FOUR.replace("values = [0, 0.5, 1, 1.5]", "lin = [nan, 1.0]\nn = 3"),
    )
    .unwrap();
    let e = stderr(&sweep_in(dir, &["n.toml"]));
    assert!(
        e.contains("n.toml:6: sweep.axis lin = [NaN, 1] for chain.pi3: both ends must be finite"),
        "{e}"
    );
    // A journal without its file says what it is and what to do.
    std::fs::write(dir.join("s.toml"), FOUR).unwrap();
    std::fs::write(journal_path(&dir.join("s.h5")), "").unwrap();
    let e = stderr(&sweep_in(dir, &["s.toml"]));
    assert!(
        e.contains("the journal of an interrupted sweep is there"),
        "{e}"
    );
}

#[test]
fn no_loader_noise_and_a_closed_pipe_ends_the_program_quietly() {
    let info = Command::new(env!("CARGO_BIN_EXE_atwood"))
        .arg("info")
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .unwrap();
    assert!(info.status.success());
    assert!(
        !stderr(&info).contains("XDG_RUNTIME_DIR"),
        "{}",
        stderr(&info)
    );
    // `atwood run ... | head -1`: the reader goes away after one line.
    let mut child = Command::new(env!("CARGO_BIN_EXE_atwood"))
        .args([
            "run",
            common::sweep_file("reference.toml").to_str().unwrap(),
            "--set",
            "numerics.t_end=0.02",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = child.stdout.take().unwrap();
    let mut first = [0u8; 8];
    std::io::Read::read_exact(&mut out, &mut first).unwrap();
    drop(out);
    let done = child.wait_with_output().unwrap();
    assert!(!stderr(&done).contains("panicked"), "{}", stderr(&done));
    assert_ne!(done.status.code(), Some(101), "a panic's exit status");
}

#[test]
fn a_big_sweep_says_what_it_costs_and_needs_confirming() {
    let tmp = common::tmp();
    let dir = tmp.path();
    std::fs::write(
        dir.join("big.toml"),
        FOUR.replace("= 40", "= 100000")
            .replace("t_end = 0.3", "t_end = 10"),
    )
    .unwrap();
    let dry = sweep_in(dir, &["big.toml", "--dry-run"]);
    assert!(dry.status.success(), "{}", stderr(&dry));
    let text = String::from_utf8_lossy(&dry.stdout);
    assert!(
        text.contains("node-steps") && text.contains("MiB") && text.contains("an output of about"),
        "{text}"
    );
    assert!(text.contains(" s on the CPU path with "), "{text}");
    let r = sweep_in(dir, &["big.toml"]);
    let e = stderr(&r);
    assert!(
        !r.status.success() && e.contains("pass --yes to start it"),
        "{e}"
    );
    assert!(!dir.join("big.h5").exists() && !journal_path(&dir.join("big.h5")).exists());
}
