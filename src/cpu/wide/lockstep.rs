//! Runs stepped side by side, one per SIMD lane (issue 16): [`LaneStepper`] is
//! [`Stepper`]'s SHAKE/RATTLE step for [`LANES`] runs that share a chain at rest (the same
//! `pi2`, pulled length and resolution: the same node count, segment length and masses), any
//! `pi3`, each lane with its own step size, active sets, Newton iterations and stop.
//! [`run_group`] is the twin of `run_scene`'s loop for such a group, and the sweep scheduler
//! ([`crate::engine`]) forms the groups.
//!
//! One run's step is a chain of dependent operations (docs/benchmarks.md, "Where the time
//! goes"); several runs' steps are independent chains, which the processor overlaps and the
//! compiler vectorises (each node's values are `[f64; LANES]`, one register: the step is
//! compiled a second time for the width's instructions, AVX2 or AVX-512, and chosen at run
//! time). Each lane performs the IEEE operations [`Stepper::step`] performs for its run, in
//! the same order: a lane's results are the single-run path's bit for bit (tested). Where the scalar step branches on a node's
//! contact, the lanes compute both sides and keep each lane's with a bit-mask select (and skip
//! the contact part where no lane is near the disk); where it stops iterating, the lane's mask
//! drops and its state is left as it was (a lane that has converged recomputes its last pass,
//! which changes nothing, and its multipliers are held). A group iterates until its slowest
//! lane has converged: that is the lanes' cost.
//!
//! The group steps while any lane runs: a lane whose run ended is refilled with the next run
//! of the group's queue ([`run_group`]), so lanes idle only at the queue's end.

use super::LANES;
use super::lanes::{Aligned, Lane, LaneMat, LaneSystem, Mask};
use super::simd::{F8, M8, V8};
use crate::cpu::run::step_size;
use crate::cpu::solve::SingularBlock;
use crate::cpu::step::{
    FREEZE_ACTIVE_SET_AFTER, MAX_NEWTON_ITERS, MAX_VELOCITY_PASSES, NEWTON_EPS_FACTOR, StepError,
    StepReport, Stepper, TENSION_WINDOW,
};
use crate::events::liftoff::{LiftOffRule, NodeView};
use crate::math::Vec2;
use crate::scene::Scene;
use crate::scene::chain::initial_chain;
use crate::summary::record::{RunRecord, node_energy};
use crate::summary::{RunSummary, Status};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Whether any lane of `m` is set.
#[inline(always)]
fn any(m: &Mask) -> bool {
    m.iter().fold(false, |a, &b| a | b)
}

/// The state of [`LANES`] runs of one segment length and the scratch of their step,
/// allocated once: the fields of [`Stepper`] that a step without observed forces reads,
/// each node's value per lane.
#[derive(Debug, Clone)]
pub struct LaneStepper {
    /// Block rows of the group: the most segments of its lanes' chains.
    n: usize,
    /// Segment length `ds` (units of `L`), one for every lane.
    pub ds: f64,
    /// Pulley radius `R = pi2` per lane (units of `L`).
    radius: F8,
    /// Where each lane's chain lies among the group's rows.
    pad: Padding,
    /// Node masses and inverse masses per lane (zero on padding; the pulled end's inverse
    /// mass zero).
    mass: Vec<F8>,
    inv_mass: Vec<F8>,
    /// The same of a chain of the group's segments, one value for every lane: what the steps
    /// read without padding (a broadcast rather than a lane value per node).
    mass_one: Vec<f64>,
    inv_mass_one: Vec<f64>,
    /// Gravity `g = pi3` per lane (units of `a`).
    pub gravity: Lane,
    x_end0: V8,
    x_scale: Lane,
    /// Current time per lane.
    pub t: Lane,
    /// Time of the observation per lane (the start of the last step).
    pub t_obs: Lane,
    x: Vec<V8>,
    v: Vec<V8>,
    contact: Vec<Mask>,
    x_obs: Vec<V8>,
    v_obs: Vec<V8>,
    contact_obs: Vec<Mask>,
    /// Each lane's [`Stepper::tension_window_obs`].
    pub tension_window_obs: [Option<(f64, f64)>; LANES],
    w_acc: Vec<F8>,
    w_dur: Lane,
    force_work: Vec<V8>,
    tension_max_vel: Lane,
    have_force_vel: Mask,
    force_pos: Vec<V8>,
    force_pos_prev: Vec<V8>,
    h_prev: Lane,
    force_vel: Vec<V8>,
    e_old: Vec<V8>,
    n_old: Vec<V8>,
    e_new: Vec<V8>,
    n_new: Vec<V8>,
    x_tilde: Vec<V8>,
    x_new: Vec<V8>,
    v_new: Vec<V8>,
    mult: Vec<V8>,
    active: Vec<Mask>,
    contact_new: Vec<Mask>,
    sys: LaneSystem,
}

/// Where each lane's chain lies among a group's nodes: its node `i` is the group's node
/// `from + i`, for `i` in `0..=segs` (the pulled end at `end = from + segs`). The other rows
/// are padding: decoupled rows whose multipliers stay zero (module docs). Without padding in
/// any lane (`on` false: every lane's chain is the group's) the masks are skipped.
#[derive(Debug, Clone, Copy)]
struct Padding {
    on: bool,
    from: [u64; LANES],
    segs: [u64; LANES],
    end: [u64; LANES],
}

/// Per-node values of a group: one per lane where the group is padded, else one for every
/// lane.
#[derive(Clone, Copy)]
struct PerNode<'a> {
    on: bool,
    lanes: &'a [F8],
    one: &'a [f64],
}

impl<'a> PerNode<'a> {
    /// The first `k` nodes' values: `lanes` where `on`, else `one`.
    #[inline(always)]
    fn of(on: bool, lanes: &'a [F8], one: &'a [f64], k: usize) -> PerNode<'a> {
        PerNode {
            on,
            lanes: &lanes[..k],
            one: &one[..k],
        }
    }

    #[inline(always)]
    fn at(&self, i: usize) -> F8 {
        if self.on {
            self.lanes[i]
        } else {
            F8::splat(self.one[i])
        }
    }
}

impl Padding {
    /// The same, with `on` the constant `PAD` of the step that reads it (the compiler drops
    /// every mask of a step without padding). `PAD` must be `self.on`.
    #[inline(always)]
    fn with<const PAD: bool>(self) -> Padding {
        debug_assert_eq!(PAD, self.on);
        Padding { on: PAD, ..self }
    }

    /// `v` in the lanes where row (or dynamic node) `i` is the chain's, else `other`.
    #[inline(always)]
    fn keep(&self, i: usize, v: F8, other: F8) -> F8 {
        if self.on {
            M8::span(i, &self.from, &self.segs).sel(v, other)
        } else {
            v
        }
    }
    /// [`Padding::keep`] for 2-vectors.
    #[inline(always)]
    fn keep_v(&self, i: usize, v: V8, other: V8) -> V8 {
        if self.on {
            V8::sel(M8::span(i, &self.from, &self.segs), v, other)
        } else {
            v
        }
    }
    /// `m` in the lanes where row `i` is the chain's, else unset.
    #[inline(always)]
    fn and(&self, i: usize, m: M8) -> M8 {
        if self.on {
            m & M8::span(i, &self.from, &self.segs)
        } else {
            m
        }
    }
    /// `end_v` in the lanes whose pulled end is node `i`, else `v`.
    #[inline(always)]
    fn at_end(&self, i: usize, end_v: V8, v: V8) -> V8 {
        if self.on {
            V8::sel(M8::at(i, &self.end), end_v, v)
        } else {
            v
        }
    }
}

/// Lane `l` of `dst` set to `src` from row `from` on, `before` in the rows before it and
/// `after` in those after it (a chain's values amid its padding, [`LaneStepper::load`]).
fn put_vecs(dst: &mut [V8], l: usize, from: usize, src: &[Vec2], before: Vec2, after: Vec2) {
    for (i, d) in dst.iter_mut().enumerate() {
        let p = match i.checked_sub(from) {
            None => before,
            Some(k) => src.get(k).copied().unwrap_or(after),
        };
        d.x.0[l] = p.x;
        d.y.0[l] = p.y;
    }
}

/// [`put_vecs`] for scalars, zero outside `src`.
fn put_values(dst: &mut [F8], l: usize, from: usize, src: &[f64]) {
    for (i, d) in dst.iter_mut().enumerate() {
        d.0[l] = i.checked_sub(from).and_then(|k| src.get(k)).map_or(0.0, |v| *v);
    }
}

/// [`put_vecs`] for flags, unset outside `src`.
fn put_flags(dst: &mut [Mask], l: usize, from: usize, src: &[bool]) {
    for (i, d) in dst.iter_mut().enumerate() {
        d[l] = i.checked_sub(from).and_then(|k| src.get(k)).is_some_and(|f| *f);
    }
}

impl LaneStepper {
    /// Lanes for runs on the chain of `template` (every lane empty until [`LaneStepper::load`]).
    pub fn new(template: &Stepper) -> Self {
        Self::with_rows(template.n_segments(), template.ds)
    }

    /// Lanes for runs of at most `n` segments of length `ds` (every lane empty until
    /// [`LaneStepper::load`]).
    pub fn with_rows(n: usize, ds: f64) -> Self {
        assert!(n >= 2, "a chain needs at least two segments");
        let nodes = vec![V8::ZERO; n + 1];
        let rows = vec![V8::ZERO; n];
        let flags = vec![[false; LANES]; n];
        Self {
            n,
            ds,
            radius: F8::splat(1.0),
            pad: Padding {
                on: false,
                from: [0; LANES],
                segs: [n as u64; LANES],
                end: [n as u64; LANES],
            },
            mass: vec![F8::splat(0.0); n + 1],
            inv_mass: vec![F8::splat(0.0); n + 1],
            mass_one: vec![0.0; n + 1],
            inv_mass_one: vec![0.0; n + 1],
            gravity: [0.0; LANES],
            x_end0: V8::ZERO,
            x_scale: [0.0; LANES],
            t: [0.0; LANES],
            t_obs: [0.0; LANES],
            x: nodes.clone(),
            v: nodes.clone(),
            contact: flags.clone(),
            x_obs: nodes.clone(),
            v_obs: nodes.clone(),
            contact_obs: flags.clone(),
            tension_window_obs: [None; LANES],
            w_acc: vec![F8::splat(0.0); n],
            w_dur: [0.0; LANES],
            force_work: rows.clone(),
            tension_max_vel: [0.0; LANES],
            have_force_vel: [false; LANES],
            force_pos: rows.clone(),
            force_pos_prev: rows.clone(),
            h_prev: [0.0; LANES],
            force_vel: rows.clone(),
            e_old: rows.clone(),
            n_old: rows.clone(),
            e_new: rows.clone(),
            n_new: rows.clone(),
            x_tilde: nodes.clone(),
            x_new: nodes.clone(),
            v_new: nodes,
            mult: rows,
            active: flags.clone(),
            contact_new: flags,
            sys: LaneSystem::new(n),
        }
    }

    /// Number of segments.
    pub fn n_segments(&self) -> usize {
        self.n
    }

    /// Where a chain of `segs` segments lies among `n` rows: its first node. The group's
    /// solve meets its fronts at row `n / 2`, the run's solve alone at `segs / 2`: the chain
    /// starts `n / 2 - segs / 2` rows in, so that each lane's fronts meet where its own
    /// solve's do (and each lane's rows see the same operations in the same order).
    pub fn offset(n: usize, segs: usize) -> usize {
        n / 2 - segs / 2
    }

    /// Puts the run `st` (SHAKE, at most the group's segments, of its segment length) in lane
    /// `l`, as it stands; the lane's other rows become padding.
    pub fn load(&mut self, l: usize, st: &Stepper) {
        let (n, segs) = (self.n, st.n_segments());
        assert!(
            segs <= n && st.ds.to_bits() == self.ds.to_bits(),
            "a lane takes a run of at most the group's segments, of its segment length"
        );
        let from = Self::offset(n, segs);
        let pad = &mut self.pad;
        pad.from[l] = from as u64;
        pad.segs[l] = segs as u64;
        pad.end[l] = (from + segs) as u64;
        pad.on = pad.segs.iter().any(|&k| k != n as u64);
        self.radius.0[l] = st.radius;
        // Padding: nodes held at the chain's two ends (they are never near the disk, and
        // every reduction over nodes or rows skips them), at rest, without mass, no contact.
        let (first, last, zero) = (st.x[0], st.x[segs], Vec2::zeros());
        let f = from;
        put_vecs(&mut self.x, l, f, &st.x, first, last);
        put_vecs(&mut self.v, l, f, &st.v, zero, zero);
        put_flags(&mut self.contact, l, f, &st.contact);
        put_vecs(&mut self.x_obs, l, f, &st.x_obs, first, last);
        put_vecs(&mut self.v_obs, l, f, &st.v_obs, zero, zero);
        put_flags(&mut self.contact_obs, l, f, &st.contact_obs);
        if segs == n {
            self.mass_one.copy_from_slice(&st.mass);
            self.inv_mass_one.copy_from_slice(&st.inv_mass);
        }
        put_values(&mut self.mass, l, f, &st.mass);
        put_values(&mut self.inv_mass, l, f, &st.inv_mass);
        put_values(&mut self.w_acc, l, f, &st.w_acc);
        self.gravity[l] = st.gravity;
        self.x_end0.x.0[l] = st.x_end0.x;
        self.x_end0.y.0[l] = st.x_end0.y;
        self.x_scale[l] = st.x_scale;
        self.t[l] = st.t;
        self.t_obs[l] = st.t_obs;
        self.tension_window_obs[l] = st.tension_window_obs;
        self.w_dur[l] = st.w_dur;
        put_vecs(&mut self.force_work, l, f, &st.force_work, zero, zero);
        self.tension_max_vel[l] = st.tension_max_vel;
        self.have_force_vel[l] = st.have_force_vel;
        put_vecs(&mut self.force_pos, l, f, &st.force_pos, zero, zero);
        put_vecs(&mut self.force_pos_prev, l, f, &st.force_pos_prev, zero, zero);
        self.h_prev[l] = st.h_prev;
        put_vecs(&mut self.force_vel, l, f, &st.force_vel, zero, zero);
        put_vecs(&mut self.e_old, l, f, &st.e_old, zero, zero);
        put_vecs(&mut self.n_old, l, f, &st.n_old, zero, zero);
        put_vecs(&mut self.e_new, l, f, &st.e_new, zero, zero);
        put_vecs(&mut self.n_new, l, f, &st.n_new, zero, zero);
        put_vecs(&mut self.x_tilde, l, f, &st.x_tilde, first, last);
        put_vecs(&mut self.x_new, l, f, &st.x_new, first, last);
        put_vecs(&mut self.v_new, l, f, &st.v_new, zero, zero);
        put_vecs(&mut self.mult, l, f, &st.mult, zero, zero);
        put_flags(&mut self.active, l, f, &st.active);
        put_flags(&mut self.contact_new, l, f, &st.contact_new);
    }

    /// The rows (= dynamic nodes) of lane `l`'s chain among the group's.
    fn rows_of(&self, l: usize) -> std::ops::Range<usize> {
        let from = self.pad.from[l] as usize;
        from..from + self.pad.segs[l] as usize
    }

    /// Lane `l`'s largest tension of its latest velocity stage ([`Stepper::tension_max_latest`]).
    pub fn tension_max_latest(&self, l: usize) -> Option<f64> {
        self.have_force_vel[l].then_some(self.tension_max_vel[l])
    }

    /// Every lane's [`Stepper::rotation_rate_max`].
    pub fn rotation_rate_max(&self) -> Lane {
        #[cfg(target_arch = "x86_64")]
        {
            if super::isa() {
                // SAFETY: the processor has the lanes' instructions (checked above).
                return unsafe { self.rotation_rate_simd() };
            }
        }
        self.rotation_rate_portable()
    }

    lane_isa! {
        unsafe fn rotation_rate_simd(&self) -> Lane {
            self.rotation_rate_portable()
        }
    }

    #[inline(always)]
    fn rotation_rate_portable(&self) -> Lane {
        let mut w_max = F8::splat(0.0);
        let (x, v) = (&self.x[..self.n + 1], &self.v[..self.n + 1]);
        for k in 0..self.n {
            let d = x[k + 1] - x[k];
            let dv = v[k + 1] - v[k];
            let w = (d.x * dv.y - d.y * dv.x).abs();
            // The padding's segments are not the chain's (a maximum with 0 changes nothing).
            w_max = w_max.max_of(self.pad.keep(k, w, F8::splat(0.0)));
        }
        (w_max / F8::splat(self.ds * self.ds)).0
    }

    /// Lane `l`'s observed state as the detectors read it, in place: the positions, contact
    /// set and forces of [`Stepper::x_obs`], [`Stepper::contact_obs`] and
    /// [`Stepper::force_work`].
    pub fn observed(&self, l: usize) -> LaneNodes<'_> {
        LaneNodes {
            g: self,
            l,
            from: self.pad.from[l] as usize,
        }
    }

    /// Lane `l`'s kinetic plus gravitational energy at the observation (`energy_of` of
    /// cpu/run.rs).
    pub fn energy(&self, l: usize) -> f64 {
        let mut e = 0.0;
        for i in self.rows_of(l) {
            let v = self.v_obs[i].lane(l);
            e += node_energy(self.mass[i].0[l], v, self.x_obs[i].y.0[l], self.gravity[l]);
        }
        e
    }

    /// Lane `l`'s power of the pulled end at the observation (`power_of` of cpu/run.rs).
    pub fn power(&self, l: usize) -> f64 {
        let n = self.pad.end[l] as usize;
        let e: Vec2 = (self.x_obs[n].lane(l) - self.x_obs[n - 1].lane(l)) / self.ds;
        self.force_work[n - 1].y.0[l] * e.dot(&Vec2::new(0.0, -self.t_obs[l]))
    }

    /// Advances each lane of `live` by its `h` ([`Stepper::step`] without the observed
    /// forces); the other lanes' results are `None` and their state is undefined. A lane
    /// whose step failed is left mid-step (its run ends there).
    pub fn step(&mut self, h: &Lane, live: Mask) -> [Option<Result<StepReport, StepError>>; LANES] {
        #[cfg(target_arch = "x86_64")]
        {
            if super::isa() {
                // SAFETY: the processor has the lanes' instructions (checked above).
                return unsafe {
                    if self.pad.on {
                        self.step_simd::<true>(h, live)
                    } else {
                        self.step_simd::<false>(h, live)
                    }
                };
            }
        }
        if self.pad.on {
            self.step_portable::<true>(h, live)
        } else {
            self.step_portable::<false>(h, live)
        }
    }

    lane_isa! {
        /// Compiled twice: with the padding's masks (`PAD`) and without, so that a group of
        /// one chain steps as it did before padding existed.
        unsafe fn step_simd<const PAD: bool>(
            &mut self,
            h: &Lane,
            live: Mask,
        ) -> [Option<Result<StepReport, StepError>>; LANES] {
            self.step_portable::<PAD>(h, live)
        }
    }

    #[inline(always)]
    fn step_portable<const PAD: bool>(
        &mut self,
        h: &Lane,
        live: Mask,
    ) -> [Option<Result<StepReport, StepError>>; LANES] {
        let h = F8(*h);
        let t1 = F8(self.t) + h;
        let mut out = [None; LANES];
        let pos = self.position_stage::<PAD>(h, t1, live);
        let mut ok = [false; LANES];
        for l in 0..LANES {
            match pos[l] {
                Some(Ok(_)) => ok[l] = true,
                Some(Err(e)) => out[l] = Some(Err(e)),
                None => {}
            }
        }
        self.contact_new.copy_from_slice(&self.active);
        let vel = self.velocity_stage::<PAD>(h, t1, ok);
        for l in 0..LANES {
            if let (true, Some(Ok((newton_iters, length_residual)))) = (ok[l], pos[l]) {
                out[l] = Some(match vel[l] {
                    Some(e) => Err(e),
                    None => Ok(StepReport {
                        newton_iters,
                        length_residual,
                    }),
                });
            }
        }
        self.tension_window::<PAD>(h);
        std::mem::swap(&mut self.x_obs, &mut self.x);
        std::mem::swap(&mut self.x, &mut self.x_new);
        std::mem::swap(&mut self.v_obs, &mut self.v);
        std::mem::swap(&mut self.v, &mut self.v_new);
        std::mem::swap(&mut self.contact_obs, &mut self.contact);
        std::mem::swap(&mut self.contact, &mut self.contact_new);
        std::mem::swap(&mut self.e_old, &mut self.e_new);
        self.t_obs = self.t;
        self.t = t1.0;
        self.h_prev = h.0;
        out
    }

    /// [`Stepper`]'s `tension_window`, lane by lane.
    #[inline(always)]
    fn tension_window<const PAD: bool>(&mut self, h: F8) {
        let n = self.n;
        let pad = self.pad.with::<PAD>();
        let dur = F8(self.w_dur) + h;
        let close = dur.ge(F8::splat(TENSION_WINDOW * self.ds));
        let inv_dur = F8::splat(1.0) / dur;
        let (acc, work) = (&mut self.w_acc[..n], &self.force_work[..n]);
        let (mut t_min, mut t_max) = (F8::splat(f64::INFINITY), F8::splat(f64::NEG_INFINITY));
        for i in 0..n {
            let a = acc[i] + h * work[i].y;
            let m = a * inv_dur;
            // The padding's rows (zero forces) are not the chain's.
            let on = pad.and(i, close);
            t_min = on.sel(t_min.min_of(m), t_min);
            t_max = on.sel(t_max.max_of(m), t_max);
            acc[i] = close.sel(F8::splat(0.0), a);
        }
        for l in 0..LANES {
            self.tension_window_obs[l] = (close.0[l] != 0).then_some((t_min.0[l], t_max.0[l]));
            self.w_dur[l] = if close.0[l] != 0 { 0.0 } else { dur.0[l] };
        }
    }

    /// [`Stepper`]'s SHAKE position stage, lane by lane for the lanes of `live`: per lane,
    /// the Newton iterations and the largest relative length residual, or the failure.
    #[inline(always)]
    #[allow(clippy::type_complexity)]
    fn position_stage<const PAD: bool>(
        &mut self,
        h: F8,
        t1: F8,
        live: Mask,
    ) -> [Option<Result<(usize, f64), StepError>>; LANES] {
        let n = self.n;
        let (r, r2) = (self.radius, self.radius * self.radius);
        let half = F8::splat(0.5);
        let zero = F8::splat(0.0);
        let scale = half * h * h;
        let mut ratio = [0.0; LANES];
        for l in 0..LANES {
            ratio[l] = if self.h_prev[l] > 0.0 {
                h.0[l] / self.h_prev[l]
            } else {
                0.0
            };
        }
        let ratio = F8(ratio);
        let x_end = V8::new(self.x_end0.x - zero, self.x_end0.y - half * t1 * t1);
        let mut x2_max = x_end.norm_squared();
        let pad = self.pad.with::<PAD>();
        {
            let (x, v, x_tilde) = (&self.x[..n], &self.v[..n], &mut self.x_tilde[..n]);
            let (f_pos, f_prev) = (&self.force_pos[..n], &mut self.force_pos_prev[..n]);
            let (contact, active) = (&self.contact[..n], &mut self.active[..n]);
            let (n_old, mult) = (&mut self.n_old[..n], &mut self.mult[..n]);
            let g = V8::new(zero, -F8(self.gravity));
            for i in 0..n {
                let xt = x[i] + v[i].scale(h) + g.scale(scale);
                x_tilde[i] = xt;
                // The padding's nodes are not the chain's (a maximum with 0 changes nothing).
                x2_max = x2_max.max_of(pad.keep(i, xt.norm_squared(), zero));
                let f = f_pos[i];
                let m = (f + (f - f_prev[i]).scale(ratio)).scale(scale);
                f_prev[i] = f;
                let a = M8::from_flags(&contact[i]);
                mult[i] = V8::new(a.sel(m.x, zero), m.y);
                active[i] = contact[i];
                if a.any() {
                    n_old[i] = V8::sel(a, x[i].unit(), n_old[i]);
                }
            }
        }
        // A lane whose pulled end is not the group's last node: its end's free update is the
        // prescribed position (its inverse mass is zero, so the pass keeps it there).
        for l in 0..LANES {
            let e = self.pad.end[l] as usize;
            if e < n {
                self.x_tilde[e].x.0[l] = x_end.x.0[l];
                self.x_tilde[e].y.0[l] = x_end.y.0[l];
            }
        }
        let mut tol = [0.0; LANES];
        for l in 0..LANES {
            self.x_scale[l] = x2_max.0[l].sqrt().max(self.radius.0[l]);
            tol[l] = NEWTON_EPS_FACTOR * f64::EPSILON * self.x_scale[l] / self.ds;
        }
        let (inv_ds, inv_r) = (F8::splat(1.0 / self.ds), F8::splat(1.0) / self.radius);
        let (ds2, half_inv_ds) = (F8::splat(self.ds * self.ds), F8::splat(0.5 / self.ds));
        let mut out = [None; LANES];
        let mut residual = [f64::INFINITY; LANES];
        let mut iterating = live;
        let mut factorised = [false; LANES];
        // The last solve's corrections, added to the multipliers of its lanes as the next
        // pass reads them (a pass of its own in cpu/step.rs: the same sums).
        let mut pending: Option<M8> = None;
        for iter in 0..MAX_NEWTON_ITERS {
            if !any(&iterating) {
                break;
            }
            let keep = M8::splat(iter < FREEZE_ACTIVE_SET_AFTER);
            let mut changed = M8::splat(false);
            let (mut res_len, mut res_con, mut nan_probe) = (zero, zero, zero);
            let x_new = &mut self.x_new[..n + 1];
            let (x_old, x_tilde) = (&self.x[..n], &self.x_tilde[..n]);
            let mult = &mut self.mult[..n];
            let mass = PerNode::of(PAD, &self.mass, &self.mass_one, n);
            let w = PerNode::of(PAD, &self.inv_mass, &self.inv_mass_one, n + 1);
            let active = &mut self.active[..n];
            let (e_old, n_old, n_new) =
                (&self.e_old[..n], &mut self.n_old[..n], &mut self.n_new[..n]);
            let e_new = &mut self.e_new[..n];
            let rhs = &mut self.sys.rhs[..n];
            // Where every lane takes the correction, no select (decided once per pass: an
            // array comparison in the loop became a `memcmp` call per node at eight lanes).
            let every = pending.is_some_and(|it| it.all());
            let correct = |it: M8, m: V8, c: &Aligned<[Lane; 2]>| {
                if every {
                    m + V8::of(c)
                } else {
                    V8::sel(it, m + V8::of(c), m)
                }
            };
            if let Some(it) = pending {
                mult[0] = correct(it, mult[0], &rhs[0]);
            }
            let mut f_len = e_old[0].scale(mult[0].y);
            let mut xi = x_tilde[0] + (f_len + n_old[0].scale(mult[0].x)).scale(w.at(0));
            x_new[0] = xi;
            for i in 0..n {
                let x_next = if i + 1 < n {
                    if let Some(it) = pending {
                        // rhs[i + 1] is the solve's until this pass writes it at node i + 1.
                        mult[i + 1] = correct(it, mult[i + 1], &rhs[i + 1]);
                    }
                    let f_next = e_old[i + 1].scale(mult[i + 1].y);
                    let xn = x_tilde[i + 1]
                        + (f_next + n_old[i + 1].scale(mult[i + 1].x) - f_len).scale(w.at(i + 1));
                    f_len = f_next;
                    xn
                } else {
                    x_end
                };
                x_new[i + 1] = x_next;
                let rho2 = xi.norm_squared();
                let mu = mult[i].x;
                let was = M8::from_flags(&active[i]);
                // Padding: never near the disk, and its rows' residuals and directions zero.
                let near = pad.and(i, was | rho2.lt(r2));
                // Most nodes are far from the disk in every lane: for them the contact
                // part leaves everything as it is (no lane is active or turns active).
                let con_res = if near.any() {
                    let gap = rho2.sqrt() - r;
                    let want = (mu - mass.at(i) * gap).gt(zero);
                    let flip = near & keep & (want ^ was);
                    let act = was ^ flip;
                    if flip.any() {
                        // Unchanged flags are not rewritten (a mask to flags is a few
                        // instructions per node; 4 % of the lane step at eight lanes).
                        active[i] = act.flags();
                        changed = changed | flip;
                    }
                    n_new[i] = V8::sel(act, xi.scale(inv_r), n_new[i]);
                    res_con = act.sel(res_con.max_of(gap.abs()), res_con);
                    let turn_on = flip & want;
                    if turn_on.any() {
                        n_old[i] = V8::sel(turn_on, x_old[i].unit(), n_old[i]);
                    }
                    act.sel(gap, mu)
                } else {
                    mu
                };
                let d = x_next - xi;
                e_new[i] = pad.keep_v(i, d.scale(inv_ds), V8::ZERO);
                // `length_residual` of cpu/step.rs, lane by lane.
                let len_res = pad.keep(i, (d.norm_squared() - ds2) * half_inv_ds, zero);
                res_len = res_len.max_of(len_res.abs());
                nan_probe = nan_probe + (len_res + con_res);
                *rhs[i] = [(-con_res).0, (-len_res).0];
                xi = x_next;
            }
            let mut factor = [false; LANES];
            for l in 0..LANES {
                if !iterating[l] {
                    continue;
                }
                residual[l] = res_len.0[l].max(res_con.0[l]) * inv_ds.0[l];
                let c = changed.0[l] != 0;
                if !(residual[l].is_finite() && nan_probe.0[l].is_finite()) {
                    out[l] = Some(Err(StepError::NonFinite));
                    iterating[l] = false;
                } else if !c && residual[l] <= tol[l] {
                    out[l] = Some(Ok((iter, res_len.0[l] * inv_ds.0[l])));
                    iterating[l] = false;
                } else {
                    factor[l] = !factorised[l] || c;
                }
            }
            if !any(&iterating) {
                break;
            }
            if any(&factor) {
                let blocks = Blocks::of(factor, pad);
                let rows = (&self.e_new[..n], &self.n_new[..n]);
                let cols = (&self.e_old[..n], &self.n_old[..n]);
                let inv_mass = PerNode::of(PAD, &self.inv_mass, &self.inv_mass_one, n + 1);
                let active = &self.active[..n];
                let sys = &mut self.sys;
                let mut out = (&mut sys.lower[..n], &mut sys.diag[..n], &mut sys.upper[..n]);
                for i in 0..n {
                    blocks.row(&mut out, i, rows, cols, inv_mass, active);
                }
            }
            let failed = self.sys.solve(&self.active, factor);
            for l in 0..LANES {
                if let (true, Some(row)) = (factor[l], failed[l]) {
                    out[l] = Some(Err(StepError::Singular(SingularBlock { row })));
                    iterating[l] = false;
                }
                factorised[l] |= factor[l];
            }
            pending = Some(M8::from_flags(&iterating));
        }
        for l in 0..LANES {
            if iterating[l] {
                out[l] = Some(Err(StepError::NewtonStalled {
                    residual: residual[l],
                }));
            }
        }
        // The forces of the converged lanes, in one pass: a lane's multipliers stay as they
        // were once it has converged (the corrections after it are masked off).
        let converged = out.map(|o| matches!(o, Some(Ok(_))));
        if any(&converged) {
            // Over the components, each one lane value: over the nodes' 2-vectors, the loop
            // vectoriser took eight nodes at a time with gathers (eight lanes; 14 % of the
            // lane step).
            let f_pos = V8::components_mut(&mut self.force_pos[..n]);
            let mult = V8::components(&self.mult[..n]);
            let d = M8::from_flags(&converged);
            for (f, m) in f_pos.iter_mut().zip(mult) {
                *f = d.sel(*m / scale, *f);
            }
        }
        out
    }

    /// [`Stepper`]'s RATTLE velocity stage for the lanes of `ok`: per lane, its failure or
    /// `None`.
    #[inline(always)]
    fn velocity_stage<const PAD: bool>(
        &mut self,
        h: F8,
        t1: F8,
        ok: Mask,
    ) -> [Option<StepError>; LANES] {
        let pad = self.pad.with::<PAD>();
        let n = self.n;
        let zero = F8::splat(0.0);
        let mut out = [None; LANES];
        let inv_h = F8::splat(1.0) / h;
        let half_h = F8::splat(0.5) * h;
        let g_step = V8::new(half_h * zero, half_h * -F8(self.gravity));
        let v_end = V8::new(zero, -t1);
        let mut passing = ok;
        for pass in 0..MAX_VELOCITY_PASSES {
            if !any(&passing) {
                break;
            }
            // One pass: (the first time) v_tilde = (x_new - x)/h + h/2 g, kept in x_tilde;
            // the right-hand side; the blocks at the new configuration.
            {
                let blocks = Blocks::of(passing, pad);
                let (x_new, x) = (&self.x_new[..n], &self.x[..n]);
                let v_tilde = &mut self.x_tilde[..n];
                let (e, nrm, active) = (&self.e_new[..n], &self.n_new[..n], &self.active[..n]);
                let inv_mass = PerNode::of(PAD, &self.inv_mass, &self.inv_mass_one, n + 1);
                let sys = &mut self.sys;
                let rhs = &mut sys.rhs[..n];
                let mut out = (&mut sys.lower[..n], &mut sys.diag[..n], &mut sys.upper[..n]);
                if pass == 0 {
                    v_tilde[0] = (x_new[0] - x[0]).scale(inv_h) + g_step;
                }
                for i in 0..n {
                    let v_next = if i + 1 < n {
                        if pass == 0 {
                            // A lane's pulled end inside the group moves as prescribed.
                            v_tilde[i + 1] = pad.at_end(
                                i + 1,
                                v_end,
                                (x_new[i + 1] - x[i + 1]).scale(inv_h) + g_step,
                            );
                        }
                        v_tilde[i + 1]
                    } else {
                        v_end
                    };
                    let vt = v_tilde[i];
                    let r_con = if any(&active[i]) {
                        M8::from_flags(&active[i]).sel(nrm[i].dot(vt), zero)
                    } else {
                        zero
                    };
                    *rhs[i] = [(-r_con).0, (-e[i].dot(v_next - vt)).0];
                    blocks.row(&mut out, i, (e, nrm), (e, nrm), inv_mass, active);
                }
            }
            let failed = self.sys.solve(&self.active, passing);
            for l in 0..LANES {
                if let (true, Some(row)) = (passing[l], failed[l]) {
                    out[l] = Some(StepError::Singular(SingularBlock { row }));
                    passing[l] = false;
                }
            }
            // One pass: the multipliers of the lanes still passing, the velocities from them
            // (`velocities_from_multipliers` of cpu/step.rs), and (but after the last pass)
            // the release of pulling contacts: a contact may only push.
            let p = M8::from_flags(&passing);
            let release_now = pass + 1 < MAX_VELOCITY_PASSES;
            let mut changed = M8::splat(false);
            {
                let (mult, rhs) = (&mut self.mult[..n], &self.sys.rhs[..n]);
                let (e, nrm, v_tilde) = (&self.e_new[..n], &self.n_new[..n], &self.x_tilde[..n]);
                let w = PerNode::of(PAD, &self.inv_mass, &self.inv_mass_one, n);
                let active = &mut self.active[..n];
                let v_new = &mut self.v_new[..n + 1];
                let mut f_prev = V8::ZERO;
                for i in 0..n {
                    let m = V8::sel(p, V8::of(&rhs[i]), mult[i]);
                    mult[i] = m;
                    let f_len = e[i].scale(m.y);
                    v_new[i] = v_tilde[i] + (f_len + nrm[i].scale(m.x) - f_prev).scale(w.at(i));
                    f_prev = f_len;
                    if release_now {
                        let a = M8::from_flags(&active[i]);
                        let release = p & a & m.x.lt(zero);
                        if release.any() {
                            active[i] = (a & !release).flags();
                            changed = changed | release;
                        }
                    }
                }
                v_new[n] = v_end;
            }
            if !release_now {
                break;
            }
            for l in 0..LANES {
                passing[l] &= changed.0[l] != 0;
            }
        }
        let (mult, force_pos) = (&self.mult[..n], &self.force_pos[..n]);
        let (force_vel, force_work) = (&mut self.force_vel[..n], &mut self.force_work[..n]);
        let inv_scale = F8::splat(1.0) / (F8::splat(0.5) * h);
        let hv = M8::from_flags(&self.have_force_vel);
        let half = F8::splat(0.5);
        let mut t_max_vel = zero;
        let mut finite = M8::splat(true);
        for i in 0..n {
            let (fv, fp) = (force_vel[i], force_pos[i]);
            force_work[i] = V8::sel(hv, (fv + fp).scale(half), fp);
            let f = mult[i].scale(inv_scale);
            finite = finite & f.x.finite() & f.y.finite();
            t_max_vel = t_max_vel.max_of(f.y);
            force_vel[i] = f;
        }
        for l in 0..LANES {
            if !ok[l] {
                continue;
            }
            if out[l].is_none() && finite.0[l] == 0 {
                out[l] = Some(StepError::NonFinite);
            }
            self.tension_max_vel[l] = t_max_vel.0[l];
            self.have_force_vel[l] = true;
        }
        out
    }
}

/// `assemble` of cpu/step.rs, lane by lane and row by row, for the lanes of a mask: the
/// lanes outside it keep their blocks (a chord step's substitution reads the blocks of its
/// factorisation).
#[derive(Clone, Copy)]
struct Blocks {
    keep: M8,
    all: bool,
    /// The lanes' chains among the rows.
    pad: Padding,
}

impl Blocks {
    /// Blocks for the lanes of `factor`, their chains padded as `pad` says.
    #[inline(always)]
    fn of(factor: Mask, pad: Padding) -> Blocks {
        Blocks {
            keep: M8::from_flags(&factor),
            all: factor == [true; LANES],
            pad,
        }
    }

    #[inline(always)]
    fn put(&self, out: &mut Lane, new: F8) {
        *out = if self.all {
            new.0
        } else {
            self.keep.sel(new, F8(*out)).0
        };
    }

    /// Row `i`'s blocks: rows are the constraints with gradients `(e_row, n_row)` at the
    /// current configuration, columns the force directions `(e_col, n_col)`; a row that no
    /// lane couples gets only the entries the solve reads (those `assemble` of cpu/step.rs
    /// writes for a decoupled row; the others stay zero). A padding row is `lambda = rhs`
    /// (its directions are zero, so its couplings are too).
    #[inline(always)]
    fn row(
        &self,
        (lower, diag, upper): &mut RowBlocks<'_>,
        i: usize,
        (e_row, n_row): (&[V8], &[V8]),
        (e_col, n_col): (&[V8], &[V8]),
        inv_mass: PerNode<'_>,
        active: &[Mask],
    ) {
        let n = e_row.len();
        let zero = F8::splat(0.0);
        let (w, w1) = (inv_mass.at(i), inv_mass.at(i + 1));
        let (er, nr) = (e_row[i], n_row[i]);
        let e_prev = if i > 0 { e_col[i - 1] } else { V8::ZERO };
        let l11 = w * er.dot(e_prev);
        let d11 = self.pad.keep(i, -(w + w1) * er.dot(e_col[i]), F8::splat(1.0));
        let (u10, u11) = if i + 1 < n {
            (
                if any(&active[i + 1]) {
                    M8::from_flags(&active[i + 1]).sel(w1 * er.dot(n_col[i + 1]), zero)
                } else {
                    zero
                },
                w1 * er.dot(e_col[i + 1]),
            )
        } else {
            (zero, zero)
        };
        let (lower, diag, upper) = (&mut lower[i], &mut diag[i], &mut upper[i]);
        self.put(&mut lower[3], l11);
        self.put(&mut diag[3], d11);
        self.put(&mut upper[2], u10);
        self.put(&mut upper[3], u11);
        if !any(&active[i]) {
            return;
        }
        self.put(&mut lower[0], zero);
        self.put(&mut lower[1], -w * nr.dot(e_prev));
        self.put(&mut lower[2], zero);
        self.put(&mut diag[0], w * nr.dot(n_col[i]));
        self.put(&mut diag[1], w * nr.dot(e_col[i]));
        self.put(&mut diag[2], -w * er.dot(n_col[i]));
        self.put(&mut upper[0], zero);
        self.put(&mut upper[1], zero);
    }
}

/// A system's `(lower, diag, upper)` blocks, each a slice of its rows (of one length, so that
/// the row loops index them without bounds checks).
type RowBlocks<'a> = (
    &'a mut [Aligned<LaneMat>],
    &'a mut [Aligned<LaneMat>],
    &'a mut [Aligned<LaneMat>],
);

/// One lane of a group's observed state, read in place ([`LaneStepper::observed`]).
pub struct LaneNodes<'a> {
    g: &'a LaneStepper,
    l: usize,
    /// The lane's first node among the group's.
    from: usize,
}

impl NodeView for LaneNodes<'_> {
    fn nodes(&self) -> usize {
        self.g.pad.segs[self.l] as usize + 1
    }
    fn contacts(&self) -> usize {
        self.g.pad.segs[self.l] as usize
    }
    #[inline]
    fn x(&self, i: usize) -> Vec2 {
        self.g.x_obs[self.from + i].lane(self.l)
    }
    #[inline]
    fn contact(&self, i: usize) -> bool {
        self.g.contact_obs[self.from + i][self.l]
    }
    #[inline]
    fn force(&self, i: usize) -> Vec2 {
        self.g.force_work[self.from + i].lane(self.l)
    }
}

/// One lane's run: its scene, record and clock.
struct Slot {
    index: usize,
    scene: Scene,
    rec: RunRecord,
    start: Instant,
}

/// Runs the scenes `order` of `scenes` (all of one segment length,
/// [`crate::cpu::wide::lane_key`], and taken by [`crate::cpu::wide::lanes_take`]) in one
/// lane group of as many rows as its longest chain has segments: [`LANES`] at a time, a lane
/// refilled with the next run as its run ends (a shorter chain padded,
/// [`LaneStepper::load`]). `emit` gets each run's index and summary as it ends, the summary of
/// [`crate::cpu::run::run_scene`] for that scene (bit for bit but for `wall_s`, which is the
/// run's time in the group). Once `stop` is set no new run is loaded.
pub fn run_group(
    scenes: &[Scene],
    order: &[usize],
    stop: &AtomicBool,
    emit: &mut dyn FnMut(usize, RunSummary),
) {
    let rule = LiftOffRule::default();
    let mut queue = order.iter().copied();
    let mut slots: [Option<Slot>; LANES] = Default::default();
    let chain_of = |s: &Scene| {
        initial_chain(s.pi2, s.pulled_length, s.segments_per_length)
            .expect("Scene::validate keeps ds below the pulley diameter")
    };
    // The group's rows: its longest chain's segments (shorter chains are padded).
    let Some(rows) = order
        .iter()
        .map(|&i| chain_of(&scenes[i]).x.len() - 1)
        .max()
    else {
        return;
    };
    let mut lanes: Option<LaneStepper> = None;
    loop {
        // Fill the empty lanes.
        for (l, slot) in slots.iter_mut().enumerate() {
            while slot.is_none() && !stop.load(Ordering::Relaxed) {
                let Some(index) = queue.next() else { break };
                let scene = scenes[index];
                let chain = chain_of(&scene);
                let st = Stepper::new(chain.x.clone(), chain.ds, scene.pi2, scene.pi3);
                let rec = RunRecord::new(&scene, rule, &chain);
                let start = Instant::now();
                let group = lanes.get_or_insert_with(|| LaneStepper::with_rows(rows, st.ds));
                group.load(l, &st);
                *slot = Some(Slot {
                    index,
                    scene,
                    rec,
                    start,
                });
            }
        }
        let live: Mask = std::array::from_fn(|l| slots[l].is_some());
        if !any(&live) {
            return;
        }
        let g = lanes.as_mut().expect("a live lane has its group");
        let w = g.rotation_rate_max();
        let mut h = [1.0; LANES];
        for (l, slot) in slots.iter_mut().enumerate() {
            let Some(s) = slot else { continue };
            h[l] = step_size(
                &s.scene,
                g.ds,
                g.t[l],
                g.tension_max_latest(l).unwrap_or(s.rec.tension_bound),
                // No bending in the lanes (`lanes_take`).
                1.0,
                || w[l],
                s.rec.dt_prev,
            );
            if s.scene.dt.is_some() {
                let t_max = g.tension_max_latest(l).unwrap_or(s.rec.tension_bound);
                s.rec
                    .fixed_step_cfl(g.t[l], h[l] * t_max.max(0.0).sqrt() / g.ds);
            }
        }
        let t_before = g.t;
        let results = g.step(&h, live);
        for (l, slot) in slots.iter_mut().enumerate() {
            let Some(s) = slot else { continue };
            let result = results[l].expect("a live lane steps");
            let ended = match result {
                Ok(r) => {
                    s.rec.step_ok(h[l], r.newton_iters, r.length_residual);
                    observe(g, l, s)
                }
                Err(e) => {
                    s.rec.step_failed(t_before[l], e);
                    Some(t_before[l])
                }
            };
            let end = ended.or((g.t[l] >= s.scene.t_end).then_some(g.t[l]));
            if let Some(t_end) = end {
                let mut s = slot.take().expect("the lane is live");
                if s.rec.status == Status::Completed {
                    s.rec.energy_check(g.t_obs[l], g.energy(l));
                }
                emit(
                    s.index,
                    s.rec.finish(t_end, s.start.elapsed().as_secs_f64()),
                );
            }
        }
    }
}

/// The events and checks of `run_scene`'s loop after a step, for lane `l`; the run's end
/// time where they end it.
fn observe(g: &LaneStepper, l: usize, s: &mut Slot) -> Option<f64> {
    let rec = &mut s.rec;
    let t_obs = g.t_obs[l];
    // The detectors read the lane in place (copying a lane's positions, contacts and forces
    // out took about 4 % of a lane group's time).
    let view = g.observed(l);
    if !rec.lo.is_done() {
        rec.lo.observe_view(t_obs, &view);
    }
    let lifted = rec.lifted();
    let watch_snap = lifted && s.scene.events.snap;
    if watch_snap {
        let c = rec.snap.measure_by(view.nodes(), |i| view.x(i));
        rec.snap.record(t_obs, c);
    }
    if let Some(range) = g.tension_window_obs[l]
        && rec.tension(t_obs, range, watch_snap)
    {
        return Some(g.t[l]);
    }
    let candidate = rec.events_candidate(t_obs);
    let due = rec.energy_due(t_obs, g.power(l));
    if (due || candidate) && rec.energy_check(t_obs, g.energy(l)) {
        return Some(g.t[l]);
    }
    if candidate && rec.events_over(t_obs) {
        return Some(g.t[l]);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::chain::initial_chain;

    fn lane_of(v: &[V8], l: usize) -> Vec<Vec2> {
        v.iter().map(|s| s.lane(l)).collect()
    }

    /// Lanes step as their scalar steppers do, bit for bit, step after step, each with its
    /// own gravity and step size.
    #[test]
    fn a_lane_steps_as_the_stepper() {
        let chain = initial_chain(0.5 / std::f64::consts::PI, 1.0, 100).unwrap();
        let r = 0.5 / std::f64::consts::PI;
        let mut sts: Vec<(usize, Stepper)> = [(0, 0.0), (1, 0.5), (3, 2.0)]
            .into_iter()
            .map(|(l, g)| {
                let mut st = Stepper::new(chain.x.clone(), chain.ds, r, g);
                st.forces_wanted = false;
                (l, st)
            })
            .collect();
        let mut g = LaneStepper::new(&sts[0].1);
        let mut live = [false; LANES];
        for (l, st) in &sts {
            g.load(*l, st);
            live[*l] = true;
        }
        for step in 0..1500 {
            let mut hs = [1.0; LANES];
            for (l, st) in &sts {
                hs[*l] = 0.5 * st.ds / st.tension_max_latest().unwrap_or(4.0).sqrt();
            }
            let b = g.step(&hs, live);
            for (l, st) in sts.iter_mut() {
                let l = *l;
                if !live[l] {
                    continue;
                }
                let a = st.step(hs[l]);
                let r = b[l].unwrap();
                match (a, r) {
                    (Ok(a), Ok(r)) => assert_eq!(
                        (a.newton_iters, a.length_residual.to_bits()),
                        (r.newton_iters, r.length_residual.to_bits()),
                        "step {step} lane {l}"
                    ),
                    (Err(a), Err(r)) => {
                        assert_eq!(a, r, "step {step} lane {l}");
                        live[l] = false;
                        continue;
                    }
                    (a, r) => panic!("step {step} lane {l}: {a:?} against {r:?}"),
                }
                assert_eq!(st.x, lane_of(&g.x, l), "x: step {step} lane {l}");
                assert_eq!(st.v, lane_of(&g.v, l), "v: step {step} lane {l}");
                assert_eq!(st.force_work, lane_of(&g.force_work, l), "fw: step {step}");
                assert_eq!(st.force_pos, lane_of(&g.force_pos, l), "fp: step {step}");
                assert_eq!(
                    st.tension_window_obs, g.tension_window_obs[l],
                    "step {step}"
                );
                assert_eq!(
                    st.rotation_rate_max(),
                    g.rotation_rate_max()[l],
                    "step {step}"
                );
            }
        }
    }
}
