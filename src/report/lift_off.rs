//! The first use of a sweep across pulley sizes: does the lift-off time depend on `R/L`? The
//! exact solution says it does not (`t_lo = sqrt(2 (1 + pi3) / (3 + pi3))` whatever `pi2`):
//! [`independence`] gives the largest deviation of the measured `t_lo` from it over the runs
//! whose lift-off is valid, and names the runs it leaves out and why.

use crate::summary::{RunSummary, Status};
use std::fmt;

/// The largest `|t_lo / t_lo_theory - 1|` of a set of runs and the runs left out.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Independence {
    /// The largest deviation, the index of its run, and that run's `pi2` and `pi3`; `None`
    /// where no run kept a valid lift-off. On a tie, the lowest index.
    pub worst: Option<(f64, usize, f64, f64)>,
    /// The first [`EXCLUDED_LISTED`] runs left out, by index: index, `pi2`, `pi3`, and why.
    pub excluded: Vec<(usize, f64, f64, String)>,
    /// How many runs were left out in all.
    pub excluded_count: usize,
}

/// Runs left out that the comparison names (the lowest indices); the others are counted. A
/// sweep of a million runs keeps no reason per run, and its file has every run's status.
pub const EXCLUDED_LISTED: usize = 20;

/// Compares the lift-off of every run that kept one (runs that went slack before lift-off
/// report none) and is not `under_resolved` with the exact value. `summaries[i]` is run `i`,
/// `None` where it did not run (not counted).
pub fn independence(summaries: &[Option<&RunSummary>]) -> Independence {
    let mut out = Independence::default();
    for (i, s) in summaries.iter().enumerate() {
        if let Some(s) = s {
            out.observe(i, s);
        }
    }
    out
}

impl Independence {
    /// Takes run `i` into the comparison, in any order of the runs: the result is the same
    /// for every order (a sweep observes its runs as they end). Each run is observed once.
    pub fn observe(&mut self, i: usize, s: &RunSummary) {
        match (s.status, s.t_lo_rel_err) {
            (status, Some(e)) if status != Status::UnderResolved => {
                let e = e.abs();
                if self
                    .worst
                    .is_none_or(|(w, k, ..)| e > w || (e == w && i < k))
                {
                    self.worst = Some((e, i, s.pi2, s.pi3));
                }
            }
            (status, e) => {
                let why = if e.is_none() {
                    format!("{}, no lift-off measured", status.as_str())
                } else {
                    format!("{} ({})", status.as_str(), s.status_reason)
                };
                let at = self.excluded.partition_point(|x| x.0 < i);
                let entry = (i, s.pi2, s.pi3, why);
                if self.excluded.get(at).is_some_and(|x| x.0 == i) {
                    self.excluded[at] = entry;
                } else {
                    self.excluded_count += 1;
                    if at < EXCLUDED_LISTED {
                        self.excluded.insert(at, entry);
                        self.excluded.truncate(EXCLUDED_LISTED);
                    }
                }
            }
        }
    }
}

impl fmt::Display for Independence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.worst {
            Some((w, i, pi2, pi3)) => writeln!(
                f,
                "t_LO vs theory: largest |t_lo/t_lo_theory - 1| = {w:.2e} (run {i}: pi2 = {pi2:.4}, pi3 = {pi3:.4}) over the resolved runs"
            )?,
            None => writeln!(f, "t_LO vs theory: no resolved run measured a lift-off")?,
        }
        if self.excluded_count > 0 {
            writeln!(
                f,
                "excluded from the t_LO comparison ({}):",
                self.excluded_count
            )?;
            for (i, pi2, pi3, why) in &self.excluded {
                writeln!(f, "  run {i} (pi2 = {pi2:.4}, pi3 = {pi3:.4}): {why}")?;
            }
            let more = self.excluded_count - self.excluded.len();
            if more > 0 {
                writeln!(
                    f,
                    "  and {more} more (the file's /runs/status and /runs/status_reason give each)"
                )?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(pi2: f64, status: Status, err: Option<f64>) -> RunSummary {
        RunSummary {
            pi2,
            status,
            t_lo_rel_err: err,
            ..RunSummary::default()
        }
    }

    #[test]
    fn the_largest_valid_deviation_and_the_runs_left_out() {
        let runs = [
            run(0.1, Status::Snapped, Some(-2e-4)),
            run(0.2, Status::UnderResolved, Some(5e-2)),
            run(0.3, Status::Compressed, None),
            run(0.4, Status::Completed, Some(3e-4)),
        ];
        let refs: Vec<Option<&RunSummary>> = runs.iter().map(Some).chain([None]).collect();
        let r = independence(&refs);
        assert_eq!(r.worst, Some((3e-4, 3, 0.4, 0.0)));
        let left: Vec<usize> = r.excluded.iter().map(|e| e.0).collect();
        assert_eq!(left, [1, 2]);
        let text = r.to_string();
        assert!(text.contains("3.00e-4 (run 3"), "{text}");
        assert!(
            text.contains("run 2 (pi2 = 0.3000, pi3 = 0.0000): compressed, no lift-off measured"),
            "{text}"
        );
    }

    #[test]
    fn the_order_the_runs_end_in_does_not_change_the_comparison() {
        // Ties in the deviation, and more runs left out than are listed.
        let n = EXCLUDED_LISTED + 7;
        let runs: Vec<RunSummary> = (0..2 * n)
            .map(|i| match i % 2 {
                0 => run(i as f64, Status::Compressed, None),
                _ => run(
                    i as f64,
                    Status::Completed,
                    Some(if i % 3 == 0 { 1e-3 } else { -1e-3 }),
                ),
            })
            .collect();
        let refs: Vec<Option<&RunSummary>> = runs.iter().map(Some).collect();
        let in_order = independence(&refs);
        assert_eq!(in_order.excluded_count, n);
        assert_eq!(in_order.excluded.len(), EXCLUDED_LISTED);
        assert_eq!(in_order.worst.map(|w| w.1), Some(1));
        let mut reversed = Independence::default();
        for i in (0..runs.len()).rev() {
            reversed.observe(i, &runs[i]);
        }
        assert_eq!(reversed, in_order);
        assert!(in_order.to_string().contains("and 7 more"), "{in_order}");
    }
}
