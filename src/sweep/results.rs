//! The finished runs of a sweep in memory, kept as the file's columns ([`Results`]).
//!
//! A sweep holds no summary of a finished run: each run's stored fields go into one column per
//! field as it ends (8 bytes a number, 16 a pair, 4 a text, which is a code into the field's
//! table of distinct texts), with its series when the scene records them and, in a shard, the
//! JSON text its file carries for the merge. So a sweep's memory is its columns', a fixed
//! number of bytes per run ([`Results::bytes_per_run`]), whatever the runs measured, and its
//! file is written from them without rebuilding anything ([`super::file::sweep_group`]).
//! The t_LO comparison printed at the end of a sweep is kept as the runs end
//! ([`crate::report::lift_off::Independence::observe`]).

use super::Sweep;
use crate::events::series::Recorded;
use crate::report::lift_off::Independence;
use crate::summary::{FIELDS, Field, RunSummary, Status, Store, Value, field};
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

/// The text of a text field where the run did not run.
pub const NOT_RUN: &str = "not_run";

/// One field's values over the runs. The values are shared with the file's tree while a
/// snapshot is written ([`super::file::sweep_group`]), so it takes no copy of them; the next
/// run's insert finds them unshared again.
#[derive(Debug, Clone)]
pub enum Column {
    /// Numbers (NaN where missing or not run).
    Numbers(Arc<Vec<f64>>),
    /// Pairs, row-major `[n, 2]` (NaN where missing or not run).
    Pairs(Arc<Vec<f64>>),
    /// Texts, as codes into `table` (code 0 is [`NOT_RUN`]).
    Texts {
        /// Each run's code.
        codes: Arc<Vec<u32>>,
        /// The distinct texts, in the order they first came.
        table: Arc<Vec<String>>,
        /// The code of each text of `table`.
        index: HashMap<String, u32>,
    },
}

/// The finished runs of a sweep: which ran, and the columns of the fields its file stores.
#[derive(Debug, Clone)]
pub struct Results {
    done: Vec<bool>,
    /// Each finished run's status (`None`: not run), for the counts.
    statuses: Vec<Option<Status>>,
    /// The stored fields, in the file's order, each with its column.
    columns: Vec<(&'static Field, Column)>,
    series: BTreeMap<usize, Recorded>,
    /// A shard's entries (index -> JSON), `None` outside a shard; shared with the file's
    /// tree while it is written.
    entries: Option<BTreeMap<usize, Arc<str>>>,
    independence: Independence,
}

/// The fields a sweep's file stores: `[sweep] fields`, or all; never the rows
/// (`alpha_local`, of varying length), which only a run's own file holds.
pub fn stored_fields(sweep: &Sweep) -> Vec<&'static Field> {
    let fields: Vec<&'static Field> = if sweep.fields.is_empty() {
        FIELDS.iter().collect()
    } else {
        sweep.fields.iter().filter_map(|n| field(n)).collect()
    };
    fields
        .into_iter()
        .filter(|f| f.store != Store::Rows)
        .collect()
}

impl Results {
    /// No run finished yet, for the `runs` runs of a sweep storing `fields`; `entries` keeps
    /// each run's JSON for a shard's file.
    pub fn new(runs: usize, fields: Vec<&'static Field>, entries: bool) -> Results {
        let columns = fields
            .into_iter()
            .map(|f| {
                let c = match f.store {
                    Store::Pair => Column::Pairs(Arc::new(vec![f64::NAN; 2 * runs])),
                    Store::Text => Column::Texts {
                        codes: Arc::new(vec![0; runs]),
                        table: Arc::new(vec![NOT_RUN.to_string()]),
                        index: HashMap::from([(NOT_RUN.to_string(), 0)]),
                    },
                    Store::Column | Store::Grid | Store::Rows => {
                        Column::Numbers(Arc::new(vec![f64::NAN; runs]))
                    }
                };
                (f, c)
            })
            .collect();
        Results {
            done: vec![false; runs],
            statuses: vec![None; runs],
            columns,
            series: BTreeMap::new(),
            entries: entries.then(BTreeMap::new),
            independence: Independence::default(),
        }
    }

    /// No run finished yet, for `sweep` (a shard's keeps its entries).
    pub fn of(sweep: &Sweep, shard: bool) -> Results {
        Results::new(sweep.runs.len(), stored_fields(sweep), shard)
    }

    /// Runs of the sweep.
    pub fn runs(&self) -> usize {
        self.done.len()
    }

    /// Whether run `i` finished.
    pub fn is_done(&self, i: usize) -> bool {
        self.done[i]
    }

    /// Runs finished.
    pub fn count_done(&self) -> usize {
        self.done.iter().filter(|&&d| d).count()
    }

    /// Keeps the finished run `i`: its stored fields, its series, its entry in a shard. A run
    /// is kept once: a second result of it (a journal holding it twice) is ignored.
    pub fn insert(&mut self, i: usize, summary: &RunSummary, recorded: Option<Recorded>) {
        if self.done[i] {
            return;
        }
        if let Some(entries) = &mut self.entries {
            let json = super::shard::entry_json(i, summary, recorded.as_ref());
            entries.insert(i, Arc::from(json));
        }
        self.done[i] = true;
        self.statuses[i] = Some(summary.status);
        for (f, c) in &mut self.columns {
            match (c, (f.get)(summary)) {
                (Column::Numbers(v), Value::Num(x)) => {
                    Arc::make_mut(v)[i] = x.unwrap_or(f64::NAN);
                }
                (Column::Pairs(v), Value::Pair(p)) => {
                    let p = p.unwrap_or([f64::NAN; 2]);
                    Arc::make_mut(v)[2 * i..2 * i + 2].copy_from_slice(&p);
                }
                (
                    Column::Texts {
                        codes,
                        table,
                        index,
                    },
                    Value::Text(t),
                ) => {
                    let code = match index.get(t) {
                        Some(&k) => k,
                        None => {
                            let k = table.len() as u32;
                            Arc::make_mut(table).push(t.to_string());
                            index.insert(t.to_string(), k);
                            k
                        }
                    };
                    Arc::make_mut(codes)[i] = code;
                }
                (_, v) => unreachable!("field {} stored as {:?} has {v:?}", f.name, f.store),
            }
        }
        match recorded {
            Some(r) => {
                self.series.insert(i, r);
            }
            None => {
                self.series.remove(&i);
            }
        }
        self.independence.observe(i, summary);
    }

    /// Finished runs by status.
    pub fn counts(&self) -> BTreeMap<&'static str, usize> {
        let mut counts = BTreeMap::new();
        for s in self.statuses.iter().flatten() {
            *counts.entry(s.as_str()).or_insert(0) += 1;
        }
        counts
    }

    /// Finished runs whose status is not a good one.
    pub fn failures(&self) -> usize {
        self.statuses
            .iter()
            .flatten()
            .filter(|s| !s.is_good())
            .count()
    }

    /// The 1 where each run finished, 0 where it did not.
    pub fn done_column(&self) -> Vec<f64> {
        self.done.iter().map(|&d| d as u8 as f64).collect()
    }

    /// The stored fields with their columns, in the file's order.
    pub fn columns(&self) -> &[(&'static Field, Column)] {
        &self.columns
    }

    /// The column of the stored field `name`.
    pub fn column(&self, name: &str) -> Option<&Column> {
        self.columns
            .iter()
            .find(|(f, _)| f.name == name)
            .map(|(_, c)| c)
    }

    /// The series of the runs that recorded them, by run.
    pub fn series(&self) -> &BTreeMap<usize, Recorded> {
        &self.series
    }

    /// A shard's entries (run -> JSON; `None` outside a shard).
    pub fn entries(&self) -> Option<&BTreeMap<usize, Arc<str>>> {
        self.entries.as_ref()
    }

    /// The t_LO comparison of the finished runs.
    pub fn independence(&self) -> &Independence {
        &self.independence
    }

    /// Bytes the columns take per run (without the tables of distinct texts, the series and a
    /// shard's entries).
    pub fn bytes_per_run(&self) -> usize {
        let cols: usize = self
            .columns
            .iter()
            .map(|(_, c)| match c {
                Column::Numbers(_) => 8,
                Column::Pairs(_) => 16,
                Column::Texts { .. } => 4,
            })
            .sum();
        // `done` and the status.
        cols + 2
    }
}

impl Column {
    /// The text of run `i` (a text column), [`NOT_RUN`] where it did not run.
    pub fn text(&self, i: usize) -> Option<&str> {
        match self {
            Column::Texts { codes, table, .. } => Some(&table[codes[i] as usize]),
            _ => None,
        }
    }

    /// The number of run `i` (a number column).
    pub fn number(&self, i: usize) -> Option<f64> {
        match self {
            Column::Numbers(v) => Some(v[i]),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(t_lo: Option<f64>, reason: &str) -> RunSummary {
        RunSummary {
            t_lo,
            status_reason: reason.to_string(),
            t_lo_window: t_lo.map(|t| [t - 0.1, t]),
            ..RunSummary::default()
        }
    }

    #[test]
    fn runs_keep_their_fields_and_missing_runs_read_as_not_run() {
        let mut r = Results::new(
            3,
            FIELDS.iter().filter(|f| f.store != Store::Rows).collect(),
            false,
        );
        r.insert(2, &summary(Some(0.8), "the end time"), None);
        r.insert(0, &summary(None, "the end time"), None);
        assert_eq!(r.count_done(), 2);
        assert!(!r.is_done(1));
        assert_eq!(r.done_column(), vec![1.0, 0.0, 1.0]);
        let t_lo = r.column("t_lo").unwrap();
        assert_eq!(t_lo.number(2), Some(0.8));
        assert!(t_lo.number(0).unwrap().is_nan() && t_lo.number(1).unwrap().is_nan());
        let reason = r.column("status_reason").unwrap();
        assert_eq!(reason.text(0), Some("the end time"));
        assert_eq!(reason.text(1), Some(NOT_RUN));
        // One text kept once, however many runs share it.
        let Column::Texts { table, .. } = reason else {
            panic!("a text column")
        };
        assert_eq!(table.len(), 2);
        let Some(Column::Pairs(w)) = r.column("t_lo_window") else {
            panic!("a pair column")
        };
        assert_eq!(w[4..6], [0.8 - 0.1, 0.8]);
        assert!(w[0].is_nan());
    }

    #[test]
    fn a_run_is_kept_once() {
        let mut r = Results::new(1, vec![field("t_lo").unwrap()], true);
        r.insert(0, &summary(Some(0.5), "a"), None);
        r.insert(0, &summary(Some(0.7), "a"), None);
        assert_eq!(r.column("t_lo").unwrap().number(0), Some(0.5));
        assert_eq!(r.counts().values().sum::<usize>(), 1);
        assert_eq!(r.entries().unwrap().len(), 1);
        assert_eq!(r.bytes_per_run(), 10);
    }
}
