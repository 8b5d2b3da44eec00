//! `atwood slurm SWEEP.toml --tasks N`: the script that runs a sweep as a Slurm job array, one
//! shard per task, and merges the shards once the array has succeeded (docs/cluster.md).
//!
//! The script is plain bash. It writes two job files beside the sweep's output and submits
//! them: `NAME.array.sbatch`, the array (`--array=0-(N-1)%K`), each task running its shard
//! with `--resume` (so a requeued or preempted task continues where it stopped), and
//! `NAME.merge.sbatch`, the merge, submitted with `--dependency=afterok` on the array. A task
//! that failed or was cancelled is sent again alone with `sbatch --array=I NAME.array.sbatch`,
//! and the merge with `sbatch NAME.merge.sbatch`. Each task names its shard as
//! `$SLURM_ARRAY_TASK_ID/N` (the array counts from 0), not by `--shard slurm`: a task sent
//! again alone sees an array of one task.

use super::shard::Shard;
use std::path::{Path, PathBuf};

/// What the script is asked for.
#[derive(Debug, Clone)]
pub struct SlurmJob {
    /// The sweep file (absolute).
    pub sweep: PathBuf,
    /// The folder the jobs run in, where the shards and the merged file go (absolute).
    pub dir: PathBuf,
    /// The merged file's name, relative to `dir`.
    pub out: PathBuf,
    /// The `atwood` binary the tasks run (absolute).
    pub atwood: PathBuf,
    /// Array tasks (shards).
    pub tasks: usize,
    /// At most this many tasks at once (`%K`).
    pub throttle: Option<usize>,
    /// One GPU per task (`--gres=gpu:1`) and the GPU path.
    pub gpu: bool,
    /// The tasks' time limit (`--time`).
    pub time: Option<String>,
    /// The partition (`--partition`).
    pub partition: Option<String>,
}

/// Whether `s` is a name the job files, logs and `#SBATCH` lines take as it is (letters,
/// digits, `.`, `_`, `-`; the merged file's stem and the partition).
pub fn plain_name(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
}

/// `HH:MM:SS`, `MM:SS`, `D-HH:MM:SS` or minutes: a Slurm time limit (`--time`).
pub fn check_time(t: &str) -> Result<(), String> {
    let (days, rest) = match t.split_once('-') {
        Some((d, r)) => (Some(d), r),
        None => (None, t),
    };
    let digits = |s: &str| !s.is_empty() && s.len() <= 3 && s.chars().all(|c| c.is_ascii_digit());
    let parts: Vec<&str> = rest.split(':').collect();
    let ok = days.is_none_or(digits) && parts.len() <= 3 && parts.iter().all(|p| digits(p));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "--time {t}: give HH:MM:SS, MM:SS, D-HH:MM:SS or minutes (Slurm's --time)"
        ))
    }
}

/// Quotes `s` for bash (single quotes).
fn q(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn p(path: &Path) -> String {
    q(&path.to_string_lossy())
}

impl SlurmJob {
    /// The shards' files, in order (relative to `dir`).
    pub fn shard_files(&self) -> Vec<PathBuf> {
        (0..self.tasks)
            .map(|i| {
                Shard {
                    index: i,
                    count: self.tasks,
                }
                .default_out(&self.out)
            })
            .collect()
    }

    /// The name the job files and logs take (`NAME.array.sbatch`, ...): the merged file's stem.
    fn name(&self) -> String {
        self.out
            .file_stem()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned()
    }

    /// The bash script.
    pub fn script(&self) -> String {
        let name = self.name();
        let n = self.tasks;
        let mut array = vec![
            "#!/bin/bash".to_string(),
            format!("#SBATCH --job-name=atwood-{name}"),
            format!(
                "#SBATCH --array=0-{}{}",
                n - 1,
                self.throttle.map_or(String::new(), |k| format!("%{k}"))
            ),
            format!("#SBATCH --output={name}.shard%a.log"),
            "#SBATCH --requeue".to_string(),
        ];
        if let Some(t) = &self.time {
            array.push(format!("#SBATCH --time={t}"));
        }
        if let Some(part) = &self.partition {
            array.push(format!("#SBATCH --partition={part}"));
        }
        if self.gpu {
            array.push("#SBATCH --gres=gpu:1".to_string());
        }
        let backend = if self.gpu { "gpu" } else { "cpu" };
        array.push(format!(
            "exec {} sweep {} --out \"{name}.shard${{SLURM_ARRAY_TASK_ID}}of{n}.h5\" \
             --shard \"${{SLURM_ARRAY_TASK_ID}}/{n}\" --resume --quiet --backend {backend}",
            p(&self.atwood),
            p(&self.sweep),
        ));
        let shards: Vec<String> = self.shard_files().iter().map(|f| p(f)).collect();
        let mut merge = vec![
            "#!/bin/bash".to_string(),
            format!("#SBATCH --job-name=atwood-{name}-merge"),
            format!("#SBATCH --output={name}.merge.log"),
        ];
        if let Some(t) = &self.time {
            merge.push(format!("#SBATCH --time={t}"));
        }
        if let Some(part) = &self.partition {
            merge.push(format!("#SBATCH --partition={part}"));
        }
        merge.push(format!(
            "exec {} merge {} {} --force",
            p(&self.atwood),
            p(&self.out),
            shards.join(" ")
        ));
        format!(
            "#!/bin/bash\n\
             # atwood slurm: {sweep} as a Slurm array of {n} shards and their merge into {out}\n\
             # (docs/cluster.md). Run it with bash; it prints the array's and the merge's job ids.\n\
             # A task that failed or was cancelled: sbatch --array=I {name}.array.sbatch, then\n\
             # sbatch {name}.merge.sbatch.\n\
             set -euo pipefail\n\
             cd {dir}\n\
             cat > {name}.array.sbatch <<'ATWOOD_ARRAY'\n{array}\nATWOOD_ARRAY\n\
             cat > {name}.merge.sbatch <<'ATWOOD_MERGE'\n{merge}\nATWOOD_MERGE\n\
             array=$(sbatch --parsable {name}.array.sbatch)\n\
             array=${{array%%;*}}\n\
             merge=$(sbatch --parsable --dependency=afterok:$array {name}.merge.sbatch)\n\
             echo \"array $array merge ${{merge%%;*}}\"\n",
            sweep = self.sweep.display(),
            out = self.out.display(),
            dir = p(&self.dir),
            name = name,
            array = array.join("\n"),
            merge = merge.join("\n"),
        )
    }
}
