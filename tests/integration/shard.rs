//! `atwood sweep --shard I/N` and `atwood merge`: shares balanced by cost and the same on every
//! call, shards that merge into the single-process file (every dataset equal but the wall
//! times), a merge that names what is wrong and writes nothing, and the share of a Slurm array
//! task read from its environment.

use crate::common;

use atwood::sweep::shard::{Shard, shares_of};
use std::collections::HashMap;

/// The shares: every run in one, the loads within the costliest run of each other, the same
/// split on every call.
#[test]
fn shares_are_balanced_by_cost_and_deterministic() {
    // Costs spread over three decades, in a scrambled order.
    let costs: Vec<f64> = (0..37)
        .map(|k| 10f64.powf(((k * 17) % 37) as f64 / 12.0))
        .collect();
    for count in [1, 2, 3, 4, 7] {
        let s = shares_of(&costs, count);
        assert_eq!(s, shares_of(&costs, count), "deterministic");
        let mut load = vec![0.0; count];
        for (r, &k) in s.iter().enumerate() {
            assert!(k < count);
            load[k] += costs[r];
        }
        let (lo, hi) = load
            .iter()
            .fold((f64::INFINITY, 0f64), |(a, b), &l| (a.min(l), b.max(l)));
        let top = costs.iter().cloned().fold(0.0, f64::max);
        assert!(hi - lo <= top, "{count} shards: loads {load:?}");
    }
}

/// `I/N` and `slurm` (the array task's id less the array's first, of its count).
#[test]
fn the_shard_is_read_from_its_flag_or_the_slurm_array() {
    assert_eq!(Shard::parse("2/4").unwrap(), Shard { index: 2, count: 4 });
    for bad in ["4/4", "1/0", "x/2", "3"] {
        let e = Shard::parse(bad).unwrap_err();
        assert!(e.contains(bad) && e.contains("0 <= I < N"), "{e}");
    }
    let env = |pairs: &[(&str, &str)]| {
        let m: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k: &str| m.get(k).cloned()
    };
    let task = env(&[
        ("SLURM_ARRAY_TASK_ID", "5"),
        ("SLURM_ARRAY_TASK_MIN", "4"),
        ("SLURM_ARRAY_TASK_COUNT", "3"),
    ]);
    assert_eq!(
        Shard::from_slurm(task).unwrap(),
        Shard { index: 1, count: 3 }
    );
    let by_max = env(&[("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_MAX", "3")]);
    assert_eq!(
        Shard::from_slurm(by_max).unwrap(),
        Shard { index: 2, count: 4 }
    );
    let e = Shard::from_slurm(env(&[])).unwrap_err();
    assert!(e.contains("SLURM_ARRAY_TASK_ID"), "{e}");
    let outside = env(&[
        ("SLURM_ARRAY_TASK_ID", "9"),
        ("SLURM_ARRAY_TASK_COUNT", "4"),
    ]);
    assert!(Shard::from_slurm(outside).is_err());
}

use common::{atwood_fails as fails, atwood_ok as ok};

/// Three shards of a sweep with series, merged, give the single-process file: the same
/// datasets with the same values bit for bit, the wall times apart. A shard's file is a valid
/// sweep file of its own runs. A merge missing a shard, with one twice, with a shard of
/// another sweep, or with a file that is no shard says which and writes nothing.
#[test]
fn shards_merge_into_the_single_process_file() {
    let dir = common::tmp();
    let d = dir.path();
    // 3 x 3 runs, one of them asking for a series.
    let text = "[chain]\npi2 = 0.3\npi3 = 0.0\n\n[numerics]\nsegments_per_length = 60\n\
                t_end = 1.5\n\n[output]\nseries = [\"kbar\"]\ninterval = 0.05\n\n\
                [[sweep.axis]]\nkey = \"chain.pi2\"\nvalues = [0.1, 0.3, 0.6]\n\n\
                [[sweep.axis]]\nkey = \"chain.pi3\"\nvalues = [0, 0.5, 1]\n";
    std::fs::write(d.join("s.toml"), text).unwrap();
    ok(d, &["sweep", "s.toml", "--quiet", "--out", "whole.h5"]);
    for i in 0..3 {
        let said = ok(
            d,
            &["sweep", "s.toml", "--quiet", "--shard", &format!("{i}/3")],
        );
        assert!(said.contains(&format!("s.shard{i}of3.h5")), "{said}");
    }
    let said = ok(
        d,
        &[
            "merge",
            "merged.h5",
            "s.shard0of3.h5",
            "s.shard1of3.h5",
            "s.shard2of3.h5",
        ],
    );
    assert!(said.contains("9 runs from 3 shards"), "{said}");
    common::assert_same_sweep_files(d, "whole.h5", "merged.h5");
    common::python(
        d,
        r#"
import h5py
assert any(k.startswith("run0") for k in h5py.File("merged.h5", "r")), "a run's series"
# A shard's file: its own runs done, the others not run.
s = h5py.File("s.shard0of3.h5", "r")
done = s["runs/done"][()]
assert 0 < done.sum() < 9, done
assert all(st == "not_run" for st, d in zip(s["runs/status"].asstr()[()], done) if d == 0)
print("ok")
"#,
    );

    let e = fails(d, &["merge", "m.h5", "s.shard0of3.h5", "s.shard2of3.h5"]);
    assert!(e.contains("are in no shard given (runs "), "{e}");
    let e = fails(
        d,
        &[
            "merge",
            "m.h5",
            "s.shard0of3.h5",
            "s.shard0of3.h5",
            "s.shard1of3.h5",
            "s.shard2of3.h5",
        ],
    );
    assert!(e.contains("is in two shards"), "{e}");
    let e = fails(d, &["merge", "m.h5", "s.shard0of3.h5", "whole.h5"]);
    assert!(
        e.contains("whole.h5") && e.contains("no /shard group"),
        "{e}"
    );
    std::fs::write(
        d.join("other.toml"),
        text.replace("t_end = 1.5", "t_end = 1.4"),
    )
    .unwrap();
    ok(d, &["sweep", "other.toml", "--quiet", "--shard", "1/3"]);
    let e = fails(
        d,
        &[
            "merge",
            "m.h5",
            "s.shard0of3.h5",
            "other.shard1of3.h5",
            "s.shard2of3.h5",
        ],
    );
    assert!(
        e.contains("other.shard1of3.h5: a shard of another sweep"),
        "{e}"
    );
    assert!(!d.join("m.h5").exists(), "nothing written");
    // The merged file is not replaced without --force.
    let e = fails(
        d,
        &[
            "merge",
            "merged.h5",
            "s.shard0of3.h5",
            "s.shard1of3.h5",
            "s.shard2of3.h5",
        ],
    );
    assert!(e.contains("--force"), "{e}");
    // A shard resumed without its journal over another sweep's shard file refuses, and leaves
    // neither a journal nor a changed file.
    let sub = d.join("sub");
    std::fs::create_dir(&sub).unwrap();
    std::fs::write(sub.join("s.toml"), text).unwrap();
    std::fs::copy(d.join("other.shard1of3.h5"), sub.join("s.shard1of3.h5")).unwrap();
    let before = std::fs::read(sub.join("s.shard1of3.h5")).unwrap();
    let e = fails(
        &sub,
        &["sweep", "s.toml", "--quiet", "--shard", "1/3", "--resume"],
    );
    assert!(
        e.contains("a shard of another sweep or engine build"),
        "{e}"
    );
    assert!(
        !sub.join("s.shard1of3.h5.journal").exists(),
        "no journal left"
    );
    assert_eq!(std::fs::read(sub.join("s.shard1of3.h5")).unwrap(), before);
}

/// A sweep of 12000 cheap runs: its columns are above the size at which the file's datasets
/// are added one at a time (`store::DEFERRED_DATASET_BYTES`), in the whole file, in the
/// shards' (whose `/shard/entries` hold about 6000 texts each) and in the merge. The merge equals the
/// single-process file, h5py reads each run's axis values where they belong, and h5dump reads
/// the whole file without an error.
#[test]
fn a_sweep_of_twelve_thousand_runs_shards_and_merges_as_a_small_one() {
    let dir = common::tmp();
    let d = dir.path();
    let runs = 12_000;
    assert!(8 * runs > atwood::store::DEFERRED_DATASET_BYTES);
    let text = "[chain]\npi2 = 0.15915494309189535\n\n[numerics]\nsegments_per_length = 10\n\
                t_end = 0.05\n\n[[sweep.axis]]\nkey = \"chain.pi2\"\nlog = [0.1, 1.0]\nn = 3\n\n\
                [[sweep.axis]]\nkey = \"chain.pi3\"\nlin = [0.0, 1.0]\nn = 4000\n";
    std::fs::write(d.join("big.toml"), text).unwrap();
    ok(d, &["sweep", "big.toml", "--quiet", "--out", "whole.h5"]);
    for i in 0..2 {
        ok(
            d,
            &["sweep", "big.toml", "--quiet", "--shard", &format!("{i}/2")],
        );
    }
    let said = ok(
        d,
        &["merge", "merged.h5", "big.shard0of2.h5", "big.shard1of2.h5"],
    );
    assert!(said.contains("12000 runs from 2 shards"), "{said}");
    common::assert_same_sweep_files(d, "whole.h5", "merged.h5");
    common::python(
        d,
        r#"
import h5py, numpy as np
f = h5py.File("merged.h5", "r")
assert f["runs/done"][()].sum() == 12000
pi3 = f["runs/pi3"][()]
assert np.allclose(pi3.reshape(3, 4000), np.linspace(0, 1, 4000), rtol=0, atol=1e-12)
assert f["grid/t_lo"].shape == (3, 4000)
assert set(f["runs/status"].asstr()[()]) <= {"completed", "under_resolved"}
entries = [len(h5py.File(f"big.shard{i}of2.h5", "r")["shard/entries"]) for i in range(2)]
assert sum(entries) == 12000 and min(entries) > 0, entries
"#,
    );
    common::assert_h5dump_reads_all(d, "merged.h5");
}
