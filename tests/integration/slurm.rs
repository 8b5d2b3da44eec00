//! `atwood slurm` against a real single-node Slurm cluster (Debian's slurm-wlm and munge;
//! `scripts/slurm-cluster` starts it): the generated script's array of shards and its merge
//! give the single-process file; a task cancelled mid-run and sent again resumes from its
//! journal, and the merge is still the same. Skipped where Slurm is not installed, unless
//! `ATWOOD_REQUIRE_SLURM=1` (CI) makes that a failure.

use crate::common;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// Whether a cluster answers; starts one with `scripts/slurm-cluster up` where it can (and
/// says so: the test then stops it).
fn cluster() -> Option<bool> {
    let answers = || {
        Command::new("sinfo")
            .args(["-h", "-o", "%t"])
            .output()
            .is_ok_and(|o| {
                o.status.success() && String::from_utf8_lossy(&o.stdout).contains("idle")
            })
    };
    if answers() {
        return Some(false);
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/slurm-cluster");
    let up = Command::new(&script).arg("up").output();
    if up.as_ref().is_ok_and(|o| o.status.success()) && answers() {
        return Some(true);
    }
    let why = up.map_or_else(
        |e| e.to_string(),
        |o| String::from_utf8_lossy(&o.stderr).into_owned(),
    );
    assert!(
        std::env::var("ATWOOD_REQUIRE_SLURM").is_err(),
        "ATWOOD_REQUIRE_SLURM is set and no Slurm cluster answers: {why}"
    );
    eprintln!("skipped: no Slurm cluster ({why})");
    None
}

/// Waits (at most `limit`) until none of `jobs` is queued or running.
fn wait_for(jobs: &[&str], limit: Duration) {
    let start = Instant::now();
    loop {
        let out = Command::new("squeue")
            .args(["-h", "-o", "%i", "-j", &jobs.join(",")])
            .output()
            .unwrap();
        if String::from_utf8_lossy(&out.stdout).trim().is_empty() {
            return;
        }
        assert!(
            start.elapsed() < limit,
            "jobs {jobs:?} still queued: {}",
            String::from_utf8_lossy(&out.stdout)
        );
        std::thread::sleep(Duration::from_millis(300));
    }
}

/// The job ids the script prints (`array A merge M`).
fn job_ids(said: &str) -> (String, String) {
    let line = said
        .lines()
        .find(|l| l.starts_with("array "))
        .expect("the job ids");
    let w: Vec<&str> = line.split_whitespace().collect();
    (w[1].to_string(), w[3].to_string())
}

fn sbatch(dir: &Path, args: &[&str]) -> String {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "sbatch {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .trim()
        .split(';')
        .next()
        .unwrap()
        .to_string()
}

#[test]
fn a_slurm_array_of_shards_merges_into_the_single_process_file() {
    let Some(started) = cluster() else { return };
    let limit = Duration::from_secs(300);
    let dir = common::tmp();
    let d = dir.path();
    // 12 runs of about half a second each at 1000 per L.
    let text = "[chain]\npi2 = 0.3\npi3 = 0.0\n\n[numerics]\nsegments_per_length = 1000\n\
                t_end = 1.2\n\n[[sweep.axis]]\nkey = \"chain.pi2\"\nvalues = [0.2, 0.35, 0.6]\n\n\
                [[sweep.axis]]\nkey = \"chain.pi3\"\nvalues = [0, 0.3, 0.6, 1]\n";
    std::fs::write(d.join("s.toml"), text).unwrap();
    common::atwood_ok(
        d,
        &[
            "sweep",
            "s.toml",
            "--quiet",
            "--backend",
            "cpu",
            "--out",
            "whole.h5",
        ],
    );

    // Four tasks, then the merge after them.
    let a = d.join("a");
    std::fs::create_dir(&a).unwrap();
    let sweep = d.join("s.toml");
    let said = common::atwood_ok(
        &a,
        &[
            "slurm",
            sweep.to_str().unwrap(),
            "--tasks",
            "4",
            "--time",
            "00:10:00",
            "--submit",
        ],
    );
    let (array, merge) = job_ids(&said);
    wait_for(&[&array, &merge], limit);
    assert!(
        a.join("s.h5").exists(),
        "the merge job ran: {}",
        std::fs::read_to_string(a.join("s.merge.log")).unwrap_or_default()
    );
    std::fs::copy(d.join("whole.h5"), a.join("whole.h5")).unwrap();
    common::assert_same_sweep_files(&a, "whole.h5", "s.h5");

    // One task at a time; the first cancelled once it has finished a run, then sent again.
    let b = d.join("b");
    std::fs::create_dir(&b).unwrap();
    let said = common::atwood_ok(
        &b,
        &[
            "slurm",
            sweep.to_str().unwrap(),
            "--tasks",
            "2",
            "--throttle",
            "1",
            "--submit",
        ],
    );
    let (array, merge) = job_ids(&said);
    let journal = b.join("s.shard0of2.h5.journal");
    let start = Instant::now();
    while common::journal_entries(&journal) < 1 {
        assert!(start.elapsed() < limit, "task 0 finished no run");
        std::thread::sleep(Duration::from_millis(50));
    }
    let cancel = Command::new("scancel")
        .arg(format!("{array}_0"))
        .output()
        .unwrap();
    assert!(cancel.status.success());
    wait_for(&[&array], limit);
    // The merge waits for a success that will not come: cancel it too.
    Command::new("scancel").arg(&merge).output().unwrap();
    wait_for(&[&merge], limit);
    let done_before = common::journal_entries(&journal);
    assert!(
        done_before < 6,
        "task 0 was cancelled mid-run ({done_before} of its 6 runs done)"
    );
    assert!(!b.join("s.h5").exists(), "no merge after a cancelled task");
    let again = sbatch(&b, &["--array=0", "s.array.sbatch"]);
    wait_for(&[&again], limit);
    let log = std::fs::read_to_string(b.join("s.shard0.log")).unwrap();
    assert!(
        log.contains(&format!("({done_before} from the journal)")),
        "{log}"
    );
    let merged = sbatch(&b, &["s.merge.sbatch"]);
    wait_for(&[&merged], limit);
    std::fs::copy(d.join("whole.h5"), b.join("whole.h5")).unwrap();
    common::assert_same_sweep_files(&b, "whole.h5", "s.h5");

    if started {
        let down = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/slurm-cluster");
        assert!(Command::new(down).arg("down").status().unwrap().success());
    }
}
