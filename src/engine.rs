//! The one way every command runs scenes: an [`Engine`] holds the backend (the CPU path on a
//! rayon pool, or the WGSL kernels on one device), says where it runs ([`Engine::describe`],
//! [`Engine::provenance`]) and runs a list of scenes, handing each run's summary and series to
//! the caller as it finishes ([`Engine::run_scenes`]). `sweep`, `check`, `converge` and `bench`
//! all call it; none of them dispatches on the backend itself.
//!
//! On the CPU path each run is stepped on one thread, alone or in a lane group with runs on
//! the same chain ([`plan_cpu_work`]; a lane gives its run's results bit for bit), so results
//! do not depend on the number of threads, on the groups or on the order in which runs finish
//! (only `wall_s` does: in a group, the run's time in the group). On the GPU path runs
//! are batched on the device and `wall_s` is the wall time of a run's batch up to its end.

use crate::cpu::run::run_scene_recorded;
use crate::cpu::wide::{MAX_PADDING, Width, lane_key, lanes_take, run_group};
use crate::events::series::Recorded;
use crate::gpu::step::{DEFAULT_STEPS_PER_DISPATCH, StepVariant, default_hist_cap};
use crate::gpu::{GpuContext, GpuError};
use crate::scene::Scene;
use crate::store::Provenance;
use crate::summary::{RunSummary, error};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;

/// What the user asked for with `--backend`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackendChoice {
    /// The CPU path.
    Cpu,
    /// The GPU path, or an error.
    Gpu,
    /// A hardware adapter with `SHADER_F64` if there is one, else the CPU path with a notice.
    /// Software adapters (lavapipe) are slower than the CPU path on the same cores, so `auto`
    /// passes them over; `gpu` takes them.
    Auto,
}

/// Where the runs are computed.
#[derive(Debug, Clone)]
pub enum Backend {
    /// The CPU reference path, one run per thread.
    Cpu,
    /// The WGSL kernels on this device, batches of runs at once.
    Gpu(Arc<GpuContext>),
}

/// How the GPU path batches and specialises its runs (the defaults serve every command; the
/// tests and benchmarks set them to compare pipelines or to force host fits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpuOptions {
    /// Steps each run takes per dispatch.
    pub steps_per_dispatch: u32,
    /// History entries per run (`None`: [`default_hist_cap`] of the scenes).
    pub hist_cap: Option<u32>,
    /// The pipelines carry at least these parts ([`StepVariant::ALL`]: the general pipeline).
    pub at_least: StepVariant,
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions {
            steps_per_dispatch: DEFAULT_STEPS_PER_DISPATCH,
            hist_cap: None,
            at_least: StepVariant::default(),
        }
    }
}

/// Why scenes could not be run.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// The GPU path failed (the runs reported before are kept by the caller).
    #[error("GPU: {0}")]
    Gpu(#[from] GpuError),
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    Pool(String),
}

/// Runs scenes on one backend.
#[derive(Debug, Clone)]
pub struct Engine {
    backend: Backend,
    threads: usize,
    pool: Arc<rayon::ThreadPool>,
    gpu: GpuOptions,
    lanes: Option<Width>,
}

/// A share of the CPU path's work: one run, or runs of one segment length stepped side by side
/// in SIMD lanes ([`crate::cpu::wide`]).
#[derive(Debug, Clone, PartialEq)]
pub enum CpuWork {
    /// One run on the single-run path.
    One(usize),
    /// Runs of one [`lane_key`], in one lane group of this width.
    Lanes(Width, Vec<usize>),
}

/// How the CPU path shares `scenes` among `threads` workers. With `lanes` (a width), runs
/// that [`lanes_take`] and that share a segment length ([`lane_key`]) form lane groups, each
/// stepping its width's lanes at a time and taking its next run as one ends. In order of their
/// chains' node counts, a key's runs are cut into spans whose longest chain has at most
/// [`MAX_PADDING`] times the nodes of the shortest (a run whose chain is longer starts the
/// next span), so that no group is padded by more; a span's runs into groups of at most
/// `max(lanes, runs / (2 threads))`, balanced, so that every worker has groups to take, and
/// a group is kept only where the estimates say its lanes pay (else halved, down to runs
/// alone; [`Width::gain`]). Runs on one chain are neighbours in that order, so a chain with
/// enough runs fills its groups alone, and the few runs of many chains (a sweep over `pi2`)
/// share groups with the chains nearest in length. Then, on more than one thread, while
/// there are fewer than two shares per worker or the costliest share is more than one
/// worker's part of the whole, the costliest group that can be halved (at least twice the
/// narrowest width's lanes) is halved, each half placed as a group is (in lanes where they
/// pay, else halved again): a few chains of unequal cost (a large pulley's runs take three
/// times a small one's) would otherwise leave a worker idle while another steps the costly
/// chain. A group that a narrower width holds at once takes that width
/// ([`Width::for_runs`]). The other runs, and a group's lone run, run alone. The shares come
/// largest first, by the estimated node-steps of their runs
/// ([`crate::sweep::nodes_and_steps`], a group's at its longest chain's nodes). The results
/// do not depend on the shares (each lane is its run's single-run path bit for bit).
pub fn plan_cpu_work(scenes: &[Scene], threads: usize, lanes: Option<Width>) -> Vec<CpuWork> {
    let mut work = Vec::new();
    let mut buckets: Vec<(u32, Vec<usize>)> = Vec::new();
    for (i, s) in scenes.iter().enumerate() {
        if !(lanes.is_some() && lanes_take(s)) {
            work.push(CpuWork::One(i));
            continue;
        }
        let key = lane_key(s);
        match buckets.iter_mut().find(|(k, _)| *k == key) {
            Some((_, runs)) => runs.push(i),
            None => buckets.push((key, vec![i])),
        }
    }
    // Each run's estimated nodes and steps, once: the sort, the spans, the groups' checks
    // and the halving read them again and again.
    let est: Vec<(f64, f64)> = scenes.iter().map(crate::sweep::nodes_and_steps).collect();
    let nodes = |i: usize| est[i].0;
    let cost = |w: &CpuWork| -> f64 {
        match w {
            CpuWork::One(i) => est[*i].0 * est[*i].1,
            CpuWork::Lanes(_, runs) => {
                let most = runs.iter().map(|&i| nodes(i)).fold(0.0, f64::max);
                let steps: f64 = runs.iter().map(|&i| est[i].1).sum();
                most * steps
            }
        }
    };
    // Whether `group` steps faster in lanes of `width` than alone, by the estimates: a group
    // steps its longest chain in every lane, each lane one node `gain` times as fast as one
    // run, for as many steps as its longest run or its share of all the runs' steps (lanes
    // are refilled as runs end); alone, each run its own nodes and steps. Two runs in four
    // lanes, for one, take longer than the two alone.
    let lanes_pay = |w: Width, group: &[usize]| -> bool {
        if group.len() < 2 {
            return false;
        }
        let of = || group.iter().map(|&i| est[i]);
        let most = of().map(|e| e.0).fold(0.0, f64::max);
        let (longest, steps) = of().fold((0.0f64, 0.0), |(m, s), e| (m.max(e.1), s + e.1));
        let lanes = w.lanes() as f64;
        let in_lanes = lanes / w.gain() * most * longest.max(steps / lanes);
        let alone: f64 = of().map(|e| e.0 * e.1).sum();
        in_lanes < alone
    };
    // Buckets are filled only with lanes on.
    if let Some(width) = lanes {
        // `group` as a lane group of the width that holds it where its lanes pay, else
        // halved, down to runs alone.
        let place = |group: &[usize], work: &mut Vec<CpuWork>| {
            let mut pending = vec![group];
            while let Some(group) = pending.pop() {
                let w = width.for_runs(group.len());
                if lanes_pay(w, group) {
                    work.push(CpuWork::Lanes(w, group.to_vec()));
                } else if group.len() >= 4 {
                    let (a, b) = group.split_at(group.len().div_ceil(2));
                    pending.extend([b, a]);
                } else {
                    work.extend(group.iter().map(|&i| CpuWork::One(i)));
                }
            }
        };
        for (_, mut runs) in buckets {
            // By node count, then chain (pi2, pulled length), then index: a chain's runs are
            // neighbours, and the order does not depend on the scenes' order but for ties.
            runs.sort_by(|&a, &b| {
                let key = |i: usize| (nodes(i), scenes[i].pi2, scenes[i].pulled_length);
                let (ka, kb) = (key(a), key(b));
                ka.0.total_cmp(&kb.0)
                    .then(ka.1.total_cmp(&kb.1))
                    .then(ka.2.total_cmp(&kb.2))
                    .then(a.cmp(&b))
            });
            // Runs of chains close enough in length to share groups.
            let mut spans: Vec<Vec<usize>> = Vec::new();
            for &i in &runs {
                match spans.last_mut() {
                    // Within a span the longest chain is at most MAX_PADDING times the
                    // shortest, and so is any group's padding.
                    Some(span) if nodes(i) <= MAX_PADDING * nodes(span[0]) => span.push(i),
                    _ => spans.push(vec![i]),
                }
            }
            for span in spans {
                if span.len() == 1 {
                    work.push(CpuWork::One(span[0]));
                    continue;
                }
                let size = width.lanes().max(span.len().div_ceil(2 * threads.max(1)));
                let groups = span.len().div_ceil(size);
                // Balanced: the first `len % groups` groups take one run more.
                let (base, extra) = (span.len() / groups, span.len() % groups);
                let mut at = 0;
                for g in 0..groups {
                    let take = base + usize::from(g < extra);
                    place(&span[at..at + take], &mut work);
                    at += take;
                }
            }
        }
        if threads > 1 {
            // The total once: halving a group does not raise it (its halves' longest chains
            // are at most its own).
            let (total, halvable) = (
                work.iter().map(cost).sum::<f64>(),
                2 * Width::ALL[0].lanes(),
            );
            loop {
                let costliest = (0..work.len())
                    .filter(|&k| matches!(&work[k], CpuWork::Lanes(_, r) if r.len() >= halvable))
                    .map(|k| (k, cost(&work[k])))
                    .max_by(|a, b| a.1.total_cmp(&b.1));
                let Some((k, c)) = costliest else { break };
                if work.len() >= 2 * threads && c <= total / threads as f64 {
                    break;
                }
                let CpuWork::Lanes(_, runs) = work.swap_remove(k) else {
                    unreachable!("only lane groups are halved")
                };
                // Each half is placed as a group is: a half whose lanes do not pay at its
                // width (its share of a long run's steps is larger) is halved again.
                let (a, b) = runs.split_at(runs.len().div_ceil(2));
                for half in [a, b] {
                    place(half, &mut work);
                }
            }
        }
    }
    // Largest first (by the sweep's cost estimate), so that the last shares are small.
    work.sort_by(|a, b| cost(b).total_cmp(&cost(a)));
    work
}

/// Worker threads for `--threads`: all cores by default, and at least one (`0` means one).
pub fn thread_count(threads: Option<usize>) -> usize {
    threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1)
}

impl Engine {
    /// An engine on `backend` with `threads` CPU workers ([`thread_count`]).
    pub fn on(backend: Backend, threads: Option<usize>) -> Result<Engine, EngineError> {
        let threads = thread_count(threads);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| EngineError::Pool(e.to_string()))?;
        Ok(Engine {
            backend,
            threads,
            pool: Arc::new(pool),
            gpu: GpuOptions::default(),
            lanes: Width::best(),
        })
    }

    /// The CPU path on `threads` workers.
    pub fn cpu(threads: Option<usize>) -> Result<Engine, EngineError> {
        Self::on(Backend::Cpu, threads)
    }

    /// Resolves `choice`: the engine and, where `auto` fell back to the CPU, the one-line
    /// notice that says why.
    pub fn choose(
        choice: BackendChoice,
        threads: Option<usize>,
    ) -> Result<(Engine, Option<String>), EngineError> {
        let (backend, notice) = match choice {
            BackendChoice::Cpu => (Backend::Cpu, None),
            BackendChoice::Gpu => (
                Backend::Gpu(Arc::new(GpuContext::with_options(true)?)),
                None,
            ),
            BackendChoice::Auto => match GpuContext::with_options(false) {
                Ok(ctx) => (Backend::Gpu(Arc::new(ctx)), None),
                Err(e) => (Backend::Cpu, Some(format!("CPU path: {e}"))),
            },
        };
        Ok((Self::on(backend, threads)?, notice))
    }

    /// The same engine with other GPU options.
    pub fn with_gpu_options(mut self, gpu: GpuOptions) -> Engine {
        self.gpu = gpu;
        self
    }

    /// The same engine with the CPU path's lane groups at a width (the default is the widest
    /// this processor has the instructions for, [`Width::best`]) or off (`None`: every run on
    /// the single-run path, the benchmarks' comparison). The results are the same.
    pub fn with_lanes(mut self, lanes: Option<Width>) -> Engine {
        self.lanes = lanes;
        self
    }

    /// The backend.
    pub fn backend(&self) -> &Backend {
        &self.backend
    }

    /// The GPU context, on the GPU path.
    pub fn gpu(&self) -> Option<&GpuContext> {
        match &self.backend {
            Backend::Gpu(ctx) => Some(ctx),
            Backend::Cpu => None,
        }
    }

    /// Worker threads of the CPU path.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// `cpu` or `gpu`, as the tables print it.
    pub fn name(&self) -> &'static str {
        match self.backend {
            Backend::Cpu => "cpu",
            Backend::Gpu(_) => "gpu",
        }
    }

    /// Where the runs are computed, in one line: `CPU path, N threads` or `GPU path: adapter`.
    pub fn describe(&self) -> String {
        match &self.backend {
            Backend::Cpu => format!("CPU path, {} threads", self.threads),
            Backend::Gpu(ctx) => format!(
                "GPU path: {} ({}, {})",
                ctx.adapter.name, ctx.adapter.device_type, ctx.adapter.backend
            ),
        }
    }

    /// What the HDF5 root attributes record.
    pub fn provenance(&self) -> Provenance {
        match &self.backend {
            Backend::Cpu => Provenance::default(),
            Backend::Gpu(ctx) => Provenance {
                backend: "gpu".into(),
                adapter: format!(
                    "{} ({}, {})",
                    ctx.adapter.name, ctx.adapter.device_type, ctx.adapter.backend
                ),
            },
        }
    }

    /// Whether this backend runs every one of `scenes` (the GPU path refuses what its kernels do
    /// not do, and runs larger than one storage binding): checked before anything runs or is
    /// written.
    pub fn check(&self, scenes: &[Scene]) -> Result<(), EngineError> {
        if let Backend::Gpu(ctx) = &self.backend {
            ctx.check_scenes(
                scenes,
                self.gpu
                    .hist_cap
                    .unwrap_or_else(|| default_hist_cap(scenes)),
            )?;
        }
        Ok(())
    }

    /// Runs `scenes`; `on_done` gets each run's index in `scenes`, summary and series as it
    /// finishes, on the calling thread. Once `stop` is set no new run starts (on the GPU path
    /// the batch in flight is abandoned at its next dispatch): the runs not reported did not
    /// run. A scene with `error_estimate` is also run at half its resolution, right after it
    /// in the list, and reported once both are done, with its error bars
    /// ([`crate::summary::error`]).
    pub fn run_scenes(
        &self,
        scenes: &[Scene],
        on_done: &mut dyn FnMut(usize, RunSummary, Option<Recorded>),
        stop: &AtomicBool,
    ) -> Result<(), EngineError> {
        if !scenes.iter().any(|s| s.error_estimate) {
            return self.run_levels(scenes, on_done, stop);
        }
        // The list as run: each scene, then its run at half the resolution where it asks for
        // error bars; `owner[k]` is the scene run `k` belongs to, `true` for the coarse one.
        let mut all = Vec::with_capacity(2 * scenes.len());
        let mut owner = Vec::with_capacity(2 * scenes.len());
        for (i, s) in scenes.iter().enumerate() {
            all.push(*s);
            owner.push((i, false));
            if s.error_estimate {
                all.push(error::coarse_scene(s));
                owner.push((i, true));
            }
        }
        let mut fine: Vec<Option<(RunSummary, Option<Recorded>)>> = vec![None; scenes.len()];
        let mut coarse: Vec<Option<RunSummary>> = vec![None; scenes.len()];
        self.run_levels(
            &all,
            &mut |k, s, rec| {
                let (i, is_coarse) = owner[k];
                if !scenes[i].error_estimate {
                    return on_done(i, s, rec);
                }
                if is_coarse {
                    coarse[i] = Some(s);
                } else {
                    fine[i] = Some((s, rec));
                }
                if fine[i].is_some() && coarse[i].is_some() {
                    let (f, rec) = fine[i].take().expect("checked");
                    let c = coarse[i].take().expect("checked");
                    on_done(i, error::with_error_bars(f, &c), rec);
                }
            },
            stop,
        )
    }

    /// [`Engine::run_scenes`] without the error bars' second level.
    fn run_levels(
        &self,
        scenes: &[Scene],
        on_done: &mut dyn FnMut(usize, RunSummary, Option<Recorded>),
        stop: &AtomicBool,
    ) -> Result<(), EngineError> {
        match &self.backend {
            Backend::Cpu => {
                let (tx, rx) = mpsc::channel::<(usize, RunSummary, Option<Recorded>)>();
                let work = plan_cpu_work(scenes, self.threads, self.lanes);
                // Each worker takes the next share, largest first (shares differ by ten times
                // and more: pulley sizes, lane groups; rayon's halving of the list could leave
                // one worker the two largest).
                let next = AtomicUsize::new(0);
                let (work, next) = (&work, &next);
                std::thread::scope(|scope| {
                    scope.spawn(move || {
                        self.pool.scope(|s| {
                            for _ in 0..self.threads {
                                let tx = tx.clone();
                                s.spawn(move |_| {
                                    while let Some(w) =
                                        work.get(next.fetch_add(1, Ordering::Relaxed))
                                    {
                                        match w {
                                            CpuWork::One(i) => {
                                                if stop.load(Ordering::Relaxed) {
                                                    continue;
                                                }
                                                let (s, rec) = run_scene_recorded(&scenes[*i]);
                                                let _ = tx.send((*i, s, rec));
                                            }
                                            CpuWork::Lanes(width, runs) => run_group(
                                                *width,
                                                scenes,
                                                runs,
                                                stop,
                                                &mut |i, s| {
                                                    let _ = tx.send((i, s, None));
                                                },
                                            ),
                                        }
                                    }
                                });
                            }
                            drop(tx);
                        });
                    });
                    for (i, s, rec) in rx {
                        on_done(i, s, rec);
                    }
                });
            }
            Backend::Gpu(ctx) => {
                ctx.run_scenes_with(
                    scenes,
                    self.gpu.steps_per_dispatch,
                    self.gpu
                        .hist_cap
                        .unwrap_or_else(|| default_hist_cap(scenes)),
                    self.gpu.at_least,
                    on_done,
                    &|| stop.load(Ordering::Relaxed),
                )?;
            }
        }
        Ok(())
    }

    /// Runs `scenes` to the end and returns their summaries and series in order.
    pub fn run_all(
        &self,
        scenes: &[Scene],
    ) -> Result<Vec<(RunSummary, Option<Recorded>)>, EngineError> {
        let mut out: Vec<Option<(RunSummary, Option<Recorded>)>> = vec![None; scenes.len()];
        self.run_scenes(
            scenes,
            &mut |i, s, rec| out[i] = Some((s, rec)),
            &AtomicBool::new(false),
        )?;
        Ok(out
            .into_iter()
            .map(|r| r.expect("every run reports once"))
            .collect())
    }

    /// Compiles, now, the GPU pipelines that `scenes` need (benchmarks time the runs without
    /// the compilation); returns how many (none on the CPU path).
    pub fn prepare(&self, scenes: &[Scene]) -> Result<usize, EngineError> {
        match &self.backend {
            Backend::Cpu => Ok(0),
            Backend::Gpu(ctx) => Ok(ctx.prepare(scenes, self.gpu.at_least)?),
        }
    }
}
