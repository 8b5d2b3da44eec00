//! One run on the CPU: a scene becomes a chain, the chain is stepped
//! ([`crate::cpu::step`]), the events read every step's state, and the run's record
//! ([`crate::summary::record`]) ends it with a [`RunSummary`]. The loop is the twin of the step
//! kernel's loop over steps (kernels/step.wgsl, `step`): the step size, the step, the
//! observation, the bookkeeping, in that order.

use crate::cpu::bending::{bending_energy, wave_speed_squared};
use crate::cpu::profile::{Phase, Profile};
use crate::cpu::step::Stepper;
use crate::events::liftoff::LiftOffRule;
use crate::events::series::{Recorded, SeriesRecorder};
use crate::math::Vec2;
use crate::scene::Scene;
use crate::scene::chain::initial_chain;
use crate::summary::record::{RunRecord, node_energy};
use crate::summary::{RunSummary, Status};
use std::time::Instant;

/// Largest angle (radians) any segment may turn in one step. The CFL bound alone lets the
/// free tip, which turns fast near the snap, rotate too far per step (docs/model.md).
pub const MAX_ROTATION_PER_STEP: f64 = 0.05;
/// The step may grow by at most this factor from one step to the next.
pub const MAX_DT_GROWTH: f64 = 1.25;

/// Chooses the next step from the current tension and rotation rate, or the scene's fixed
/// `dt`; the last step ends at `t_end`.
pub fn next_dt(st: &Stepper, scene: &Scene, tension_bound: f64, dt_prev: Option<f64>) -> f64 {
    step_size(
        scene,
        st.ds,
        st.t,
        st.tension_max_latest().unwrap_or(tension_bound),
        st.bend_stiffening,
        || st.rotation_rate_max(),
        dt_prev,
    )
}

/// [`next_dt`] from its inputs: the segment length `ds`, the time `t`, the latest largest
/// tension (before the first step: the run's tension bound), the largest stiffening of the
/// state's angles (with bending: [`crate::cpu::bending::stiffening`]) and the largest rotation rate
/// (asked for only without a fixed `dt`). The lanes of [`crate::cpu::wide`] choose each
/// lane's step with it.
pub fn step_size(
    scene: &Scene,
    ds: f64,
    t: f64,
    tension: f64,
    stiffening: f64,
    rotation_rate: impl FnOnce() -> f64,
    dt_prev: Option<f64>,
) -> f64 {
    let mut h = match scene.dt {
        Some(dt) => dt,
        None => {
            let t_max = tension.max(1e-300);
            // With bending the bending wave's term joins the tension's.
            let c2 = wave_speed_squared(t_max, scene.bending, ds, stiffening);
            let mut h = scene.cfl * ds / c2.sqrt();
            let w = rotation_rate();
            if w > 0.0 {
                h = h.min(MAX_ROTATION_PER_STEP / w);
            }
            if let Some(p) = dt_prev {
                h = h.min(MAX_DT_GROWTH * p);
            }
            h
        }
    };
    let left = scene.t_end - t;
    // Avoid a sliver of a last step.
    if h >= left || left - h < 1e-3 * h {
        h = left;
    }
    h
}

/// Runs one scene on the CPU.
pub fn run_scene(scene: &Scene) -> RunSummary {
    run_scene_with(scene, LiftOffRule::default())
}

/// Runs one scene on the CPU with a non-default lift-off rule. No observer: the constraint
/// forces of each state, which only an observer or a series reads, are not computed.
pub fn run_scene_with(scene: &Scene, rule: LiftOffRule) -> RunSummary {
    run_scene_inner(scene, rule, None, None).0
}

/// Runs one scene on the CPU; `observer` reads the stepper after every step (its
/// observation fields hold the state and forces at `t_obs`).
pub fn run_scene_observed(
    scene: &Scene,
    rule: LiftOffRule,
    observer: &mut dyn FnMut(&Stepper),
) -> RunSummary {
    run_scene_inner(scene, rule, Some(observer), None).0
}

/// Runs one scene on the CPU, with the series its `[output]` asks for (`None` when it asks
/// for none).
pub fn run_scene_recorded(scene: &Scene) -> (RunSummary, Option<Recorded>) {
    let (s, rec, _) = run_scene_inner(scene, LiftOffRule::default(), None, None);
    (s, rec)
}

/// Runs one scene on the CPU keeping a [`Profile`] of where the time goes, split at the
/// lift-off (`atwood bench --breakdown`). The results are those of [`run_scene`].
pub fn run_scene_profiled(scene: &Scene) -> (RunSummary, Profile) {
    let (s, _, p) = run_scene_inner(
        scene,
        LiftOffRule::default(),
        None,
        Some(Box::new(Profile::new())),
    );
    (s, *p.expect("the profile given"))
}

fn run_scene_inner(
    scene: &Scene,
    rule: LiftOffRule,
    mut observer: Option<&mut dyn FnMut(&Stepper)>,
    profile: Option<Box<Profile>>,
) -> (RunSummary, Option<Recorded>, Option<Box<Profile>>) {
    let start = Instant::now();
    let chain = initial_chain(scene.pi2, scene.pulled_length, scene.segments_per_length)
        .expect("Scene::validate keeps ds below the pulley diameter");
    let mut st = Stepper::for_scene(scene, &chain);
    st.profile = profile;
    let mut rec = RunRecord::new(scene, rule, &chain);
    let mut recorder = SeriesRecorder::new(scene.output);
    // The constraint forces of each state only where something reads them.
    st.forces_wanted =
        observer.is_some() || recorder.as_ref().is_some_and(SeriesRecorder::needs_forces);

    while st.t < scene.t_end {
        let h = next_dt(&st, scene, rec.tension_bound, rec.dt_prev);
        if scene.dt.is_some() {
            // A fixed step: how far past the CFL number the tension takes it.
            let t_max = st.tension_max_latest().unwrap_or(rec.tension_bound);
            let c2 = wave_speed_squared(t_max.max(0.0), scene.bending, st.ds, st.bend_stiffening);
            rec.fixed_step_cfl(st.t, h * c2.sqrt() / st.ds);
        }
        st.mark(Phase::Bookkeeping);
        match st.step(h) {
            Ok(r) => rec.step_ok(h, r.newton_iters, r.length_residual),
            Err(e) => {
                rec.step_failed(st.t, e);
                break;
            }
        }
        // Events read the observation (the state at the start of the step).
        if let Some(obs) = observer.as_mut() {
            obs(&st);
        }
        let t_obs = st.t_obs;
        rec.lo
            .observe(t_obs, &st.x_obs, &st.contact_obs, &st.force_work);
        st.mark(Phase::LiftOff);
        let lifted = rec.lifted();
        if let Some(p) = st.profile.as_deref_mut() {
            p.banks[p.bank].steps += 1;
            p.bank = lifted as usize;
        }
        // The snap's history only where the scene asks for the snap.
        let watch_snap = lifted && scene.events.snap;
        let need_curvature = watch_snap || recorder.as_ref().is_some_and(|r| r.needs_curvature());
        let curv = need_curvature.then(|| rec.snap.measure(&st.x_obs));
        if let (true, Some(c)) = (watch_snap, curv) {
            rec.snap.record(t_obs, c);
        }
        st.mark(Phase::Curvature);
        if let Some(r) = recorder.as_mut() {
            r.observe(&st, curv.as_ref(), &rec.snap, lifted);
        }
        // The tension range where a tension window closed (its mean: `TENSION_WINDOW`).
        if let Some(range) = st.tension_window_obs
            && rec.tension(t_obs, range, watch_snap)
        {
            break;
        }
        // A run that may end at its events has its energy checked there too.
        let candidate = rec.events_candidate(t_obs);
        if st.friction > 0.0 {
            rec.energy.book_friction(t_obs, st.friction_power_obs);
        }
        let due = rec.energy_due(t_obs, power_of(&st));
        if (due || candidate) && rec.energy_check(t_obs, energy_of(&st)) {
            break;
        }
        if candidate && rec.events_over(t_obs) {
            break;
        }
    }
    // The last steps since the previous check are checked too.
    if rec.status == Status::Completed {
        rec.energy_check(st.t_obs, energy_of(&st));
    }
    st.mark(Phase::Bookkeeping);
    let wall_s = start.elapsed().as_secs_f64();
    (
        rec.finish(st.t, wall_s),
        recorder.map(SeriesRecorder::finish),
        st.profile.take(),
    )
}
/// Kinetic plus gravitational energy of the chain's nodes but the pulled end at the
/// observation (the end is the drive's: prescribed, or the falling mass), and with bending the
/// bending energy of the whole chain.
fn energy_of(st: &Stepper) -> f64 {
    let n = st.n_segments();
    let mut e = 0.0;
    for i in 0..n {
        e += node_energy(st.mass[i], st.v_obs[i], st.x_obs[i].y, st.gravity);
    }
    if st.bending > 0.0 {
        e += bending_energy(&st.x_obs, st.ds, st.bending);
    }
    e
}
/// Power of the pulled end on the rest of the chain at the observation: the last segment's
/// tension times the end's speed along it. The end's velocity is the prescribed one, or the
/// falling mass's: the ledger books the work done on the chain either way, so that its check
/// is as sensitive with a heavy mass as without one.
///
/// With bending the end also moves against the bending force on it, `-F_bend,end . v_end`:
/// the bending energy counts the last angle, which the end's motion changes.
fn power_of(st: &Stepper) -> f64 {
    let n = st.n_segments();
    let e: Vec2 = (st.x_obs[n] - st.x_obs[n - 1]) / st.ds;
    let p = st.force_work[n - 1].y * e.dot(&st.v_obs[n]);
    if st.bending > 0.0 {
        p - st.bend_end_obs.dot(&st.v_obs[n])
    } else {
        p
    }
}
