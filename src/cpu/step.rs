//! One time step of one run: RATTLE (velocity Verlet with SHAKE positions) for an
//! inextensible chain with unilateral frictionless contact on the pulley.
//!
//! Twin of the future `kernels/step.wgsl`: flat per-run arrays, every buffer allocated once
//! in [`Stepper::new`], the same loop shape node by node, and the global constraint solve
//! of [`crate::cpu::solve`].
//!
//! # Discretisation (dimensionless: `L = a = rho = 1`)
//!
//! - `n_nodes = n_segments + 1` nodes, node `0` is the free end, node `n_segments` the pulled
//!   end. Segment `k` joins nodes `k` and `k + 1` and has length `ds`. Lumped masses:
//!   `ds` for interior nodes, `ds / 2` for the free end; the pulled end is prescribed
//!   (inverse mass 0) and follows `x_end(t) = x_end(0) - t^2 / 2 e_y` exactly.
//! - With a falling mass (`drive.mass_ratio = pi1 > 0`) the pulled end is a dynamic node of
//!   mass `1/pi1 + ds/2` (the mass `M` and the chain's half segment) under the constant
//!   force `M a` and gravity on its `ds/2` of chain: its free acceleration is
//!   [`Stepper::end_accel`] downward, and the last segment's tension acts on it through its
//!   inverse mass in the same block rows (no row is added: the end has no contact). The
//!   prescribed drive is the limit `pi1 -> 0`, and with `pi1 = 0` the code path is the
//!   prescribed one.
//! - Block row `i` (one per dynamic node `i = 0..n_segments`) holds `(mu_i, lambda_i)`:
//!   `mu_i >= 0` pushes node `i` out along the disk normal (contact force, units `rho a L`),
//!   `lambda_i` is the tension of segment `i` (units `rho a L`).
//! - Position stage (SHAKE): `x_{n+1} = x_n + h v_n + h^2/2 (g + M^-1 F(Lambda_p))` with the
//!   constraint directions taken at `x_n`, solved for `Lambda_p` by Newton on the banded
//!   system (its Jacobian uses the directions at the current iterate; it is factorised once
//!   per step and reused for chord steps while the active set holds, which converge as fast
//!   here because the first correction is already small) and a primal-dual active set for
//!   contact (node `i` active while `q_mu - m_i gap_i > 0`). Directions are `d/ds` and `x/R`:
//!   unit up to the residual, which is round-off at convergence.
//! - Velocity stage (RATTLE): `v_{n+1} = (x_{n+1} - x_n)/h + h/2 (g + M^-1 F(Lambda_v))`
//!   with `G(x_{n+1}) v_{n+1}` matching the pulled end, contact again an active set.
//! - Forces (tensions, contact forces) reported for time `t_n` are the constraint forces of
//!   the state `(x_n, v_n)` at the acceleration level ([`Stepper::acceleration_forces`]: one
//!   linear solve with the velocity stage's matrix, its factorisation reused). Multipliers of
//!   the position or velocity stage over `h^2` or `h` carry the Newton tolerance amplified by
//!   `1/h^2`, so that their error grew as the step shrank (a maximum tension of 111 where it
//!   is 2.5, at a fixed step of 1e-6 on 50 segments per L; a false compression at cfl 0.005);
//!   these do not, and the run starts with them at rest. The stages' multipliers are kept
//!   where they are the right ones: `(Lambda_v of step n-1 + Lambda_p of step n) / 2`
//!   (second order: `Lambda_p` approximates the force at `t_n + h/3`, `Lambda_v` at
//!   `t_n - h/3`) is what the steps applied, impacts of arriving nodes included, so the pull's
//!   work is booked with it (`force_work`), and the lift-off rule fits the contact pressure
//!   near C with it: the arrivals' impulses are part of the pressure the arc carries (without
//!   them the root of `P_C` came 3 % early at 200 per L); the step size follows `Lambda_v`'s largest
//!   tension, as the stability limit was measured; `Lambda_p` warm-starts the next step.
//!
//! # The second scheme: fast projection (`numerics.scheme = "fast_projection"`)
//!
//! First order (Goldenthal et al. 2007, "Efficient simulation of inextensible cloth"): a
//! symplectic-Euler free step `x* = x_n + h (v_n + h g)`, then a Newton-like projection onto
//! the length and active contact constraints with the gradients taken at the current iterate
//! `x_j` (rows and columns of the banded system, where SHAKE keeps the columns at `x_n`):
//! `(G_j M^-1 G_j^T) dLambda = -C(x_j)`, `x_{j+1} = x_j + M^-1 G_j^T dLambda`, until the same
//! round-off tolerance; `v_{n+1} = (x_{n+1} - x_n) / h`. Same solve, same primal-dual contact
//! active set, same tolerance and iteration limits, and the same forces at the acceleration
//! level; the summed multipliers over `h^2` are the forces the step applied (first order, at
//! `t_{n+1}`: the pull's work is booked with the previous step's at `t_n`).

use super::bending::bending_forces;
use super::profile::{Phase, Profile};
use super::solve::{BlockTridiagonal, SingularBlock};
use crate::math::{Mat2, Vec2, max_of, min_of};
use crate::scene::Scheme;

/// Newton on the position constraints stops once every relative length residual
/// `| |x_{k+1} - x_k|^2 - ds^2 | / (2 ds^2)` ([`length_residual`] over `ds`) and contact gap
/// over `ds` is below
/// `NEWTON_EPS_FACTOR * eps * x_scale / ds`: the round-off floor of a length computed
/// from coordinates of size `x_scale` (docs/model.md: a fixed absolute tolerance fails at fine
/// meshes). 64 leaves room for the summation over a few terms per entry.
pub const NEWTON_EPS_FACTOR: f64 = 64.0;
/// Newton iterations allowed per step before the step is declared stalled.
pub const MAX_NEWTON_ITERS: usize = 40;
/// After this many Newton iterations the contact active set is frozen, so that a node
/// grazing the disk cannot make the primal-dual active set cycle forever.
pub const FREEZE_ACTIVE_SET_AFTER: usize = 16;
/// Passes of the velocity-stage active set (each pass is one linear solve).
pub const MAX_VELOCITY_PASSES: usize = 6;
/// Length of the tension window in units of `ds / sqrt(a L)` (docs/model.md, "Tension and
/// compression"): the tension range, the compression check and the extreme tensions read
/// the mean of [`Stepper::force_work`] over windows at least this long. The forces the steps
/// applied carry each impact within one step (spikes of `1/h` as the step shrinks); the
/// constraint-acceleration forces miss the impacts' mean and the velocity noise biases them
/// low (by 25 % at the pulled end at `t = 0.8`, `pi3 = 2.5`, at every mesh). Over a window
/// the impacts average out: measured at 100 per L, the largest tension to `t = 1.5` is 29.2,
/// 29.4 and 30.7 at cfl 0.5, 0.05 and 0.005 (per step 33.1 to 33.9, and a false compression
/// at 0.005), and at `pi2 = 0.0928, pi3 = 2.5`, 400 per L, the compression comes at
/// `t = 0.9589` at cfl 0.5 and 0.05 (exact 0.9574; the window delays it by at most its
/// length, `0.5 ds`).
pub const TENSION_WINDOW: f64 = 0.5;

/// Why a step failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepError {
    /// Newton did not reach the round-off tolerance within [`MAX_NEWTON_ITERS`].
    NewtonStalled {
        /// Relative residual reached.
        residual: f64,
    },
    /// A pivot block of the constraint system was singular.
    Singular(SingularBlock),
    /// A position, velocity or multiplier became NaN or infinite.
    NonFinite,
    /// The GPU path only: the step ran into a limit of the device (lavapipe's loop limit).
    DeviceLimit,
}

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Newton iterations of the position stage.
    pub newton_iters: usize,
    /// Largest relative segment-length residual after the step.
    pub length_residual: f64,
}

/// The state of one run and the scratch of its step, allocated once.
#[derive(Debug, Clone)]
pub struct Stepper {
    /// Segment length `ds` (units of `L`).
    pub ds: f64,
    /// Pulley radius `R = pi2` (units of `L`).
    pub radius: f64,
    /// Gravity `g = pi3` (units of `a`).
    pub gravity: f64,
    /// The time-stepping scheme (SHAKE unless set).
    pub scheme: Scheme,
    /// Lumped node masses (units of `rho L`); the pulled end's entry is unused (its inverse
    /// mass is [`end_node`]'s).
    pub mass: Vec<f64>,
    /// Inverse masses; 0 for the prescribed pulled end, `1 / (1/pi1 + ds/2)` with a falling
    /// mass.
    pub inv_mass: Vec<f64>,
    /// `pi1 = rho L / M` of the falling mass at the pulled end; 0: the end is prescribed.
    pub mass_ratio: f64,
    /// Downward acceleration of the pulled end's free motion (units of `a`): 1 for the
    /// prescribed drive (its acceleration), `(1/pi1 + g ds/2) / (1/pi1 + ds/2)` with a
    /// falling mass (the force `M a` and the weight of its half segment over its mass).
    pub end_accel: f64,
    /// Bending stiffness `B / (rho a L^3)` (`chain.bending`); 0: the ideal string, whose
    /// steps take none of the bending passes.
    pub bending: f64,
    /// Bending forces (units of `rho a L`, [`crate::cpu::bending`]) of the current state `x`,
    /// one per node; empty without bending.
    pub(crate) bend: Vec<Vec2>,
    /// Bending forces of the state a step has reached (`x_new`); empty without bending.
    pub(crate) bend_new: Vec<Vec2>,
    /// The largest [`crate::cpu::bending::stiffening`] of the angles of `x` (the step rule's;
    /// 1 without bending).
    pub bend_stiffening: f64,
    bend_stiffening_new: f64,
    /// The bending force on the pulled end at `t_obs` (the drive's work through it enters
    /// the energy ledger; zero without bending).
    pub bend_end_obs: Vec2,
    /// Coulomb friction coefficient of the pulley, `mu` (`contact.friction`); 0: frictionless,
    /// whose steps take none of the friction passes (module docs, "Friction").
    pub friction: f64,
    /// With friction: each node's friction factor `-mu s_i` along the disk's tangent
    /// [`tangent`] for this step (`s_i = +1`: sliding toward the pulled end), so that its
    /// contact force acts along `n + fric t` ([`contact_column`]); empty without friction.
    pub(crate) fric: Vec<f64>,
    /// Nodes stuck to the pulley in this step (held where they are: inverse mass 0, no contact
    /// row); all false without friction.
    pub pinned: Vec<bool>,
    /// With friction: how each node's sliding direction is chosen ([`Slip`]); empty without.
    slip: Vec<Slip>,
    /// With friction: the inverse masses of the step, 0 where a node is stuck; empty without.
    w_eff: Vec<f64>,
    /// With friction: the contact force directions `n + fric t` at the state a stage solves
    /// at (the velocity stage's and the constraint accelerations'); empty without.
    n_col: Vec<Vec2>,
    /// With friction: the warm start's previous forces, kept for a step solved again with
    /// other sliding directions; empty without.
    fp_save: Vec<Vec2>,
    /// Power of the friction forces on the chain at `t_obs` (units of `rho a^(3/2) L^(1/2)`;
    /// never positive where every slide opposes its motion; 0 without friction).
    pub friction_power_obs: f64,
    /// Initial position of the pulled end.
    pub x_end0: Vec2,
    /// Size of the coordinates at the last step (the largest `|x|`), for the round-off floor
    /// of the Newton tolerance.
    pub x_scale: f64,

    /// Current time `tbar`.
    pub t: f64,
    /// Node positions at `t`.
    pub x: Vec<Vec2>,
    /// Node velocities at `t`.
    pub v: Vec<Vec2>,
    /// Contact active set at `t` (nodes on the disk).
    pub contact: Vec<bool>,

    /// Time of the observation (the start of the last step).
    pub t_obs: f64,
    /// Positions at `t_obs`.
    pub x_obs: Vec<Vec2>,
    /// Velocities at `t_obs`.
    pub v_obs: Vec<Vec2>,
    /// Contact set at `t_obs`.
    pub contact_obs: Vec<bool>,
    /// `(contact force mu_i, tension lambda_i)` at `t_obs`: the constraint forces of the state
    /// then, from its constraint accelerations ([`Stepper::acceleration_forces`], module docs;
    /// kept up to date only with [`Stepper::forces_wanted`]).
    pub force_obs: Vec<Vec2>,
    /// Smallest and largest tension at `t_obs` of its constraint-acceleration forces (the
    /// series' largest tension; instantaneous, see [`TENSION_WINDOW`]; with
    /// [`Stepper::forces_wanted`]).
    pub tension_range_obs: (f64, f64),
    /// Smallest and largest mean tension of the tension window that closed at `t_obs`
    /// (`None` while the window is open; [`TENSION_WINDOW`]).
    pub tension_window_obs: Option<(f64, f64)>,
    /// The open window: `h f_work.y` summed per segment, and its length.
    pub(crate) w_acc: Vec<f64>,
    pub(crate) w_dur: f64,
    /// The forces the steps applied at `t_obs`, impacts included (module docs): the pull's
    /// power (the energy ledger) and the contact pressures of the lift-off rule read these.
    pub force_work: Vec<Vec2>,
    /// The constraint forces of the current state (at `t`), the next observation's.
    force_now: Vec<Vec2>,
    /// Smallest and largest tension at `t`.
    tension_range_now: (f64, f64),
    /// The constraint forces of the state a step has reached, before the shift.
    force_next: Vec<Vec2>,
    /// Smallest and largest tension there.
    tension_range_next: (f64, f64),
    pub(crate) tension_max_vel: f64,

    pub(crate) force_pos: Vec<Vec2>,
    pub(crate) force_pos_prev: Vec<Vec2>,
    /// Fast projection: each node's displacement by its contact multipliers in this step
    /// (taken back when the contact is released).
    push: Vec<Vec2>,
    pub(crate) h_prev: f64,
    pub(crate) force_vel: Vec<Vec2>,
    pub(crate) have_force_vel: bool,
    pub(crate) e_old: Vec<Vec2>,
    pub(crate) n_old: Vec<Vec2>,
    pub(crate) e_new: Vec<Vec2>,
    pub(crate) n_new: Vec<Vec2>,
    pub(crate) x_tilde: Vec<Vec2>,
    /// Scratch: each segment's squared length at the position stage's iterate.
    len2: Vec<f64>,
    pub(crate) x_new: Vec<Vec2>,
    pub(crate) v_new: Vec<Vec2>,
    pub(crate) mult: Vec<Vec2>,
    pub(crate) active: Vec<bool>,
    pub(crate) contact_new: Vec<bool>,
    sys: BlockTridiagonal,
    /// Where the time goes, when asked (`atwood bench --breakdown`; [`Stepper::mark`]).
    pub profile: Option<Box<Profile>>,
    /// Whether each step computes the constraint forces of its new state
    /// ([`Stepper::acceleration_forces`]: `force_obs`, `tension_range_obs`). Only an observer
    /// and the `tension_max` series read them (the step size, the tension window and the
    /// energy ledger read the forces the steps applied), so a run that asks for neither
    /// skips them: one linear solve and a pass per step. `true` unless set.
    pub forces_wanted: bool,
}

/// The free (unconstrained) part of the SHAKE position stage for one node:
/// `x + h v + h^2/2 g` with `g = (0, -gravity)`. Twin of `free_update` in kernels/step.wgsl.
#[inline]
pub fn free_update_node(x: Vec2, v: Vec2, h: f64, gravity: f64) -> Vec2 {
    x + h * v + 0.5 * h * h * Vec2::new(0.0, -gravity)
}

/// Lumped mass of node `i` (units of `rho L`): `ds`, half of it at the free end (node 0).
pub fn node_mass(i: usize, ds: f64) -> f64 {
    if i == 0 { 0.5 * ds } else { ds }
}

/// The pulled end as a node, for a falling mass `pi1 = mass_ratio` (of mass `1/pi1 + ds/2`,
/// units of `rho L`) under gravity `g`: its inverse mass and its free downward acceleration
/// `(1/pi1 + g ds/2) / (1/pi1 + ds/2)` (units of `a`), written with `pi1` in the numerators so
/// that they are finite for every `pi1 > 0`. With `mass_ratio = 0`: `(0, 1)`, the prescribed
/// drive. Twin of `end_node` in kernels/step.wgsl.
pub fn end_node(mass_ratio: f64, ds: f64, gravity: f64) -> (f64, f64) {
    if mass_ratio > 0.0 {
        let half = 0.5 * ds * mass_ratio;
        (
            mass_ratio / (1.0 + half),
            (1.0 + gravity * half) / (1.0 + half),
        )
    } else {
        (0.0, 1.0)
    }
}

/// Whether a node of the chain at rest lies on the circle of radius `radius` (to round-off)
/// and so starts in contact.
pub fn starts_on_disk(p: Vec2, radius: f64, ds: f64) -> bool {
    p.norm() - radius <= 1e-12 * radius.max(ds)
}

/// The disk's unit tangent at the unit normal `n`, turned clockwise: `(n_y, -n_x)`, the
/// direction in which the chain slides from the free side over the top to the pulled side.
/// Twin of `tangent` in kernels/step.wgsl.
#[inline]
pub fn tangent(n: Vec2) -> Vec2 {
    Vec2::new(n.y, -n.x)
}

/// The direction of node `x`'s contact force per unit normal force: the normal `x / |x|`,
/// and with friction (`fric = Some(-mu s)`) the Coulomb force `-mu s` along the tangent.
#[inline]
fn contact_column(x: Vec2, fric: Option<&f64>) -> Vec2 {
    let n = unit(x);
    match fric {
        Some(&f) => column_at(n, f),
        None => n,
    }
}

/// The contact column at the unit normal `n` of a node whose friction factor is `fric`
/// (`-mu s`): `n + fric t`. Twin of `column_at` in kernels/step.wgsl.
#[inline]
fn column_at(n: Vec2, fric: f64) -> Vec2 {
    n + fric * tangent(n)
}

/// How a node's friction is decided in a step (`Stepper::position_stage_friction`): its
/// sliding direction from its velocity, a trial of either direction for a node stuck at the
/// step's start, or stuck.
/// The kernel keeps it in a flag plane as its `SLIP_*` codes (`Slip as u32`).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(u32)]
pub enum Slip {
    /// Sliding the way its tangential velocity points (forward where it is 0).
    Motion = 0,
    /// A stuck node tried as sliding forward (toward the pulled end).
    Forward = 1,
    /// A stuck node tried as sliding backward.
    Backward = 2,
    /// Stuck: neither direction is consistent, the friction holds it.
    Stuck = 3,
}

impl Slip {
    /// The sliding direction `s` (0 when stuck).
    fn sign(self, v_t: f64) -> f64 {
        match self {
            Slip::Motion => {
                if v_t < 0.0 {
                    -1.0
                } else {
                    1.0
                }
            }
            Slip::Forward => 1.0,
            Slip::Backward => -1.0,
            Slip::Stuck => 0.0,
        }
    }

    /// What a node tries next once its slide ran against its friction: a slide from motion
    /// has stopped within the step (stuck); a stuck node tries the other way, then sticks.
    fn next(self) -> Slip {
        match self {
            Slip::Motion | Slip::Backward | Slip::Stuck => Slip::Stuck,
            Slip::Forward => Slip::Backward,
        }
    }
}

/// Which scratch positions [`Stepper::add_bending`] adds to.
#[derive(Debug, Clone, Copy)]
enum Scratch {
    /// `x_tilde`: the SHAKE free update, or RATTLE's `v_tilde`.
    XTilde,
    /// `x_new`: the fast projection's free step.
    XNew,
}

/// [`Stepper::mark`] on the profile field alone, for code that holds other fields borrowed.
#[inline]
fn mark_in(profile: &mut Option<Box<Profile>>, phase: Phase) {
    if let Some(p) = profile.as_deref_mut() {
        p.mark(phase);
    }
}

#[inline]
fn unit(d: Vec2) -> Vec2 {
    d / d.norm()
}

impl Stepper {
    /// A run at rest in configuration `x` (node 0 the free end, the last node the pulled end),
    /// segments of length `ds`; nodes on the circle (to round-off) start in contact. The
    /// pulled end is prescribed.
    pub fn new(x: Vec<Vec2>, ds: f64, radius: f64, gravity: f64) -> Self {
        Self::with_terms(x, ds, radius, gravity, 0.0, 0.0, 0.0)
    }

    /// The run of `scene` at rest on its chain `chain` (`initial_chain` of the scene): its
    /// pulley, gravity, drive and scheme.
    pub fn for_scene(
        scene: &crate::scene::Scene,
        chain: &crate::scene::chain::InitialChain,
    ) -> Self {
        let mut st = Self::with_terms(
            chain.x.clone(),
            chain.ds,
            scene.pi2,
            scene.pi3,
            scene.mass_ratio,
            scene.bending,
            scene.friction,
        );
        st.scheme = scene.scheme;
        st
    }

    /// [`Stepper::new`] with a falling mass `M` at the pulled end, `mass_ratio = pi1 = rho L /
    /// M` (0: the prescribed end).
    pub fn with_mass_ratio(
        x: Vec<Vec2>,
        ds: f64,
        radius: f64,
        gravity: f64,
        mass_ratio: f64,
    ) -> Self {
        Self::with_terms(x, ds, radius, gravity, mass_ratio, 0.0, 0.0)
    }

    /// [`Stepper::with_mass_ratio`] with bending stiffness `bending = B / (rho a L^3)` (0: the
    /// ideal string) and the pulley's friction coefficient `friction = mu` (0: frictionless;
    /// SHAKE only).
    pub fn with_terms(
        x: Vec<Vec2>,
        ds: f64,
        radius: f64,
        gravity: f64,
        mass_ratio: f64,
        bending: f64,
        friction: f64,
    ) -> Self {
        let n_nodes = x.len();
        assert!(n_nodes >= 3, "a chain needs at least two segments");
        let n_dyn = n_nodes - 1;
        let mass: Vec<f64> = (0..n_nodes).map(|i| node_mass(i, ds)).collect();
        let mut inv_mass: Vec<f64> = mass.iter().map(|m| 1.0 / m).collect();
        let (end_inv_mass, end_accel) = end_node(mass_ratio, ds, gravity);
        inv_mass[n_nodes - 1] = end_inv_mass;
        let contact: Vec<bool> = x[..n_dyn]
            .iter()
            .map(|&p| starts_on_disk(p, radius, ds))
            .collect();
        let x_scale = x.iter().map(|p| p.norm()).fold(radius, f64::max);
        let e_old: Vec<Vec2> = (0..n_dyn).map(|k| unit(x[k + 1] - x[k])).collect();
        let zeros = vec![Vec2::zeros(); n_nodes];
        // The bending forces only where the scene asks for bending.
        let bend_len = if bending > 0.0 { n_nodes } else { 0 };
        let mut bend = vec![Vec2::zeros(); bend_len];
        let mut bend_stiffening = 1.0;
        if bending > 0.0 {
            // A chain at rest does not fold back; were it to, its forces are NaN and its first
            // step fails non-finite.
            bend_stiffening = bending_forces(&x, ds, bending, &mut bend).unwrap_or(1.0);
        }
        // The friction arrays only where the scene asks for friction.
        let fric_len = if friction > 0.0 { n_dyn } else { 0 };
        let mut st = Self {
            friction,
            fric: vec![0.0; fric_len],
            pinned: vec![false; n_dyn],
            slip: vec![Slip::Motion; fric_len],
            w_eff: if friction > 0.0 {
                inv_mass.clone()
            } else {
                Vec::new()
            },
            n_col: vec![Vec2::zeros(); fric_len],
            fp_save: vec![Vec2::zeros(); fric_len],
            friction_power_obs: 0.0,
            ds,
            radius,
            gravity,
            scheme: Scheme::Shake,
            mass,
            inv_mass,
            mass_ratio,
            end_accel,
            bending,
            bend_end_obs: bend.last().copied().unwrap_or_else(Vec2::zeros),
            bend_new: vec![Vec2::zeros(); bend_len],
            bend,
            bend_stiffening,
            bend_stiffening_new: 1.0,
            x_end0: x[n_nodes - 1],
            x_scale,
            t: 0.0,
            v: zeros.clone(),
            contact: contact.clone(),
            t_obs: 0.0,
            x_obs: x.clone(),
            v_obs: zeros.clone(),
            contact_obs: contact.clone(),
            force_obs: vec![Vec2::zeros(); n_dyn],
            tension_range_obs: (0.0, 0.0),
            tension_window_obs: None,
            w_acc: vec![0.0; n_dyn],
            w_dur: 0.0,
            force_work: vec![Vec2::zeros(); n_dyn],
            force_now: vec![Vec2::zeros(); n_dyn],
            tension_range_now: (0.0, 0.0),
            force_next: vec![Vec2::zeros(); n_dyn],
            tension_range_next: (0.0, 0.0),
            tension_max_vel: 0.0,
            force_pos: vec![Vec2::zeros(); n_dyn],
            force_pos_prev: vec![Vec2::zeros(); n_dyn],
            push: vec![Vec2::zeros(); n_dyn],
            h_prev: 0.0,
            force_vel: vec![Vec2::zeros(); n_dyn],
            have_force_vel: false,
            e_old,
            n_old: vec![Vec2::zeros(); n_dyn],
            e_new: vec![Vec2::zeros(); n_dyn],
            n_new: (0..n_dyn).map(|i| x[i] / radius).collect(),
            x_tilde: zeros.clone(),
            len2: vec![0.0; n_dyn],
            x_new: zeros.clone(),
            v_new: zeros,
            mult: vec![Vec2::zeros(); n_dyn],
            contact_new: contact.clone(),
            active: contact,
            sys: BlockTridiagonal::new(n_dyn),
            profile: None,
            forces_wanted: true,
            x,
        };
        // The run starts consistently: the forces of the chain at rest, at the acceleration
        // level (a singular system at rest leaves them zero; the first step then fails).
        if st.acceleration_forces(false, false).is_ok() {
            st.force_now.copy_from_slice(&st.force_next);
            st.force_obs.copy_from_slice(&st.force_next);
            st.tension_range_now = st.tension_range_next;
            st.tension_range_obs = st.tension_range_next;
        }
        if friction > 0.0 {
            // At rest a contact sticks: its first step tries either way before it slides. The
            // forces at rest (the frictionless ones: friction at rest is indeterminate) start
            // the warm start, and hold the tension of a stretch that stays stuck.
            for i in 0..n_dyn {
                if st.contact[i] {
                    st.slip[i] = Slip::Stuck;
                }
            }
            st.force_pos.copy_from_slice(&st.force_next);
            st.force_pos_prev.copy_from_slice(&st.force_next);
        }
        st
    }

    /// With friction, how node `i`'s friction is decided ([`Slip`]; `Motion` without friction).
    pub fn slip(&self, i: usize) -> Slip {
        self.slip.get(i).copied().unwrap_or(Slip::Motion)
    }

    /// Books the time since the last mark to `phase` where a profile is kept (a no-op
    /// otherwise: one branch).
    #[inline]
    pub fn mark(&mut self, phase: Phase) {
        mark_in(&mut self.profile, phase);
    }

    /// Number of nodes, `n_segments + 1`.
    pub fn n_nodes(&self) -> usize {
        self.x.len()
    }

    /// Number of segments (= dynamic nodes = block rows).
    pub fn n_segments(&self) -> usize {
        self.x.len() - 1
    }

    /// Whether the pulled end carries a falling mass (a dynamic node) rather than being
    /// prescribed.
    pub fn end_is_free(&self) -> bool {
        self.mass_ratio > 0.0
    }

    /// Prescribed position of the pulled end at time `t`.
    pub fn x_end(&self, t: f64) -> Vec2 {
        self.x_end0 - Vec2::new(0.0, 0.5 * t * t)
    }

    /// Prescribed velocity of the pulled end at time `t`.
    pub fn v_end(&self, t: f64) -> Vec2 {
        Vec2::new(0.0, -t)
    }

    /// Largest tension of the latest velocity stage (or `None` before the first step).
    pub fn tension_max_latest(&self) -> Option<f64> {
        self.have_force_vel.then_some(self.tension_max_vel)
    }

    /// Largest rate of rotation of a segment at `t`, `|d_k x (v_{k+1} - v_k)| / ds^2`
    /// (1/time; `|d_k| = ds` to round-off).
    pub fn rotation_rate_max(&self) -> f64 {
        let mut w_max = 0.0f64;
        for k in 0..self.n_segments() {
            let d = self.x[k + 1] - self.x[k];
            let dv = self.v[k + 1] - self.v[k];
            w_max = max_of(w_max, (d.x * dv.y - d.y * dv.x).abs());
        }
        w_max / (self.ds * self.ds)
    }

    /// Advances the run by `h`. On success the observation fields hold the state and the
    /// forces at the old time.
    pub fn step(&mut self, h: f64) -> Result<StepReport, StepError> {
        let t1 = self.t + h;
        let (newton_iters, length_residual) = match self.scheme {
            Scheme::Shake => {
                let r = if self.friction > 0.0 {
                    self.position_stage_friction(h, t1)?
                } else {
                    self.position_stage(h, t1)?
                };
                self.bending_new()?;
                // The position stage's active set is the geometric contact at t_{n+1}; the
                // velocity stage works on its own copy. A stuck node is in contact, outside
                // the active set (it has no contact row).
                self.contact_new.copy_from_slice(&self.active);
                if self.friction > 0.0 {
                    for (c, &p) in self.contact_new.iter_mut().zip(&self.pinned) {
                        *c |= p;
                    }
                }
                self.velocity_stage(h, t1)?;
                r
            }
            Scheme::FastProjection => {
                let r = self.fast_projection(h, t1)?;
                self.bending_new()?;
                r
            }
        };
        self.tension_window(h);
        self.mark(Phase::Window);
        if self.friction > 0.0 {
            self.friction_power_obs = self.friction_power();
        }
        // The forces of the new state, where they are read. SHAKE's last velocity pass has
        // factorised their matrix, with its active set.
        if self.forces_wanted {
            self.acceleration_forces(true, self.scheme == Scheme::Shake)?;
        }
        // Shift: the old state becomes the observation, the new one the current state; the
        // directions at x_{n+1} computed by the last Newton iterate serve the next step.
        std::mem::swap(&mut self.x_obs, &mut self.x);
        std::mem::swap(&mut self.x, &mut self.x_new);
        std::mem::swap(&mut self.v_obs, &mut self.v);
        std::mem::swap(&mut self.v, &mut self.v_new);
        std::mem::swap(&mut self.contact_obs, &mut self.contact);
        std::mem::swap(&mut self.contact, &mut self.contact_new);
        std::mem::swap(&mut self.e_old, &mut self.e_new);
        if self.bending > 0.0 {
            self.bend_end_obs = self.bend[self.n_segments()];
            std::mem::swap(&mut self.bend, &mut self.bend_new);
            self.bend_stiffening = self.bend_stiffening_new;
        }
        self.t_obs = self.t;
        self.t = t1;
        self.h_prev = h;
        // The forces at t_n become the observation's, the new state's the current ones.
        std::mem::swap(&mut self.force_obs, &mut self.force_now);
        std::mem::swap(&mut self.force_now, &mut self.force_next);
        self.tension_range_obs = self.tension_range_now;
        self.tension_range_now = self.tension_range_next;
        self.mark(Phase::Window);
        Ok(StepReport {
            newton_iters,
            length_residual,
        })
    }

    /// The power of the friction forces the step applied at `t_n` on the chain,
    /// `sum_i mu_i fric_i (v_i . t_i)` over the sliding contacts (`mu_i` of
    /// [`Stepper::force_work`]): never positive where each slide opposes its motion, which the
    /// position stage checks; stuck nodes do not move.
    fn friction_power(&self) -> f64 {
        let n = self.n_segments();
        let mut p = 0.0;
        for i in 0..n {
            if self.contact[i] && !self.pinned[i] {
                let t = tangent(unit(self.x[i]));
                p += self.force_work[i].x * self.fric[i] * self.v[i].dot(&t);
            }
        }
        p
    }

    /// The friction of this step's nodes from their [`Slip`]: the factor `-mu s` of the
    /// sliding ones, with `s` from the tangential velocity at `x_n` where it is the motion's,
    /// and the stuck ones pinned (inverse mass 0).
    fn friction_modes(&mut self) {
        let n = self.n_segments();
        lock_islands(&mut self.slip[..n], &self.contact[..n]);
        for i in 0..n {
            let v_t = self.v[i].dot(&tangent(unit(self.x[i])));
            let slip = self.slip[i];
            self.fric[i] = -self.friction * slip.sign(v_t);
            self.pinned[i] = slip == Slip::Stuck;
            self.w_eff[i] = if self.pinned[i] {
                0.0
            } else {
                self.inv_mass[i]
            };
        }
        self.w_eff[n] = self.inv_mass[n];
    }

    /// SHAKE's position stage with Coulomb friction on the pulley (module docs, "Friction").
    /// Each contact slides with its friction opposing its assumed direction, or sticks. After
    /// each solve a sliding contact that was on the disk at `x_n` is checked: its displacement
    /// along the tangent must not oppose its direction (the friction would have reversed the
    /// slide it opposes). Where it does, the node's [`Slip`] moves on (a slide from motion
    /// sticks, a stuck node's forward trial turns backward, then sticks) and the stage is
    /// solved again from the same warm start. A node stuck at the step's start tries forward,
    /// then backward: it stays stuck only where neither slide is consistent, which is where the
    /// friction bound holds it (for the chain's one sliding motion, the capstan bound). Nodes
    /// arriving on the disk within the step slide the way they move. Each solve again moves at
    /// least one node's slip on, and each node's at most twice: at most `2 n + 1` solves, and the
    /// last is consistent.
    fn position_stage_friction(&mut self, h: f64, t1: f64) -> Result<(usize, f64), StepError> {
        let n = self.n_segments();
        for i in 0..n {
            self.slip[i] = match (self.contact[i], self.slip[i]) {
                (true, Slip::Stuck) => Slip::Forward,
                _ => Slip::Motion,
            };
        }
        self.fp_save.copy_from_slice(&self.force_pos_prev);
        let mut report = (0, 0.0);
        // Each solve again moves at least one node's slip on, and a node's slip moves on at
        // most twice: at most 2 n + 1 solves (one in practice; three for a chain held at rest).
        for attempt in 0..=2 * n {
            if attempt > 0 {
                // The same warm start: position_stage moved force_pos into force_pos_prev.
                self.force_pos.copy_from_slice(&self.force_pos_prev);
                self.force_pos_prev.copy_from_slice(&self.fp_save);
            }
            self.friction_modes();
            report = self.position_stage(h, t1)?;
            let mut again = false;
            for i in 0..n {
                if !self.contact[i] || !self.active[i] || self.pinned[i] {
                    continue;
                }
                let t = tangent(unit(self.x[i]));
                let along = (self.x_new[i] - self.x[i]).dot(&t);
                // fric = -mu s: a slide in direction s moves along s.
                if self.fric[i] * along > 0.0 {
                    self.slip[i] = self.slip[i].next();
                    again = true;
                }
            }
            if !again {
                break;
            }
        }
        self.mark(Phase::Friction);
        Ok(report)
    }

    /// The forces of the stuck nodes in `forces` (rows `0..n`), solved at the state `(e, x)`
    /// (`new`: `x_new`'s bending forces): each stuck stretch's tensions
    /// ([`stuck_stretch_tensions`]), then each stuck node's contact force, the reaction that
    /// holds it ([`Stepper::stuck_reaction`]). The position stage, the velocity stage and the
    /// constraint accelerations each call it on their forces.
    fn hold_stuck(&self, forces: &mut [Vec2], (e, x): (&[Vec2], &[Vec2]), new: bool) {
        stuck_stretch_tensions(forces, &self.pinned);
        for i in 0..forces.len() {
            if self.pinned[i] {
                forces[i].x = self.stuck_reaction(i, forces, (e, x), new);
            }
        }
    }

    /// The reaction on stuck node `i` that holds it at rest against the tensions `forces`
    /// (`.y`, of the segments on either side), gravity and, with bending, the bending force of
    /// the state (`new`: of `x_new`), along its normal: its contact force.
    fn stuck_reaction(
        &self,
        i: usize,
        forces: &[Vec2],
        (e, x): (&[Vec2], &[Vec2]),
        new: bool,
    ) -> f64 {
        let mut f = forces[i].y * e[i];
        if i > 0 {
            f -= forces[i - 1].y * e[i - 1];
        }
        if self.bending > 0.0 {
            f += if new { self.bend_new[i] } else { self.bend[i] };
        }
        let weight = Vec2::new(0.0, -self.gravity * self.mass[i]);
        -unit(x[i]).dot(&(f + weight))
    }

    /// The bending forces of the state a step has reached (`x_new`, into `bend_new`), with
    /// bending; a chain folded back at a node is a non-finite step.
    fn bending_new(&mut self) -> Result<(), StepError> {
        if self.bending > 0.0 {
            // The tail of the stage before (fast projection's velocities and forces).
            self.mark(Phase::VelocityStage);
            let Some(s) = bending_forces(&self.x_new, self.ds, self.bending, &mut self.bend_new)
            else {
                return Err(StepError::NonFinite);
            };
            self.bend_stiffening_new = s;
            self.mark(Phase::Bending);
        }
        Ok(())
    }

    /// Adds `c M^-1 F_bend` to `out` node by node (the pulled end's only where it is free), for
    /// the bending forces of the current state (`new`: of `x_new`), and returns the largest
    /// `|out|^2` of the nodes changed. A pass taken only with bending: twin of `add_bending`
    /// in kernels/step.wgsl.
    fn add_bending(&mut self, new: bool, c: f64, which: Scratch) -> f64 {
        let n = self.n_segments();
        let last = if self.end_is_free() { n + 1 } else { n };
        let bend = if new { &self.bend_new } else { &self.bend };
        let out = match which {
            Scratch::XTilde => &mut self.x_tilde,
            Scratch::XNew => &mut self.x_new,
        };
        let mut x2_max = 0.0f64;
        for i in 0..last {
            out[i] += (c * self.inv_mass[i]) * bend[i];
            x2_max = max_of(x2_max, out[i].norm_squared());
        }
        self.mark(Phase::Bending);
        x2_max
    }

    /// Books the forces the steps applied at `t_n` over the step `h` into the tension window,
    /// and closes it once it is [`TENSION_WINDOW`] `ds` long: `tension_window_obs` is then
    /// the range of its mean tensions. Twin of `tension_window` in kernels/step.wgsl.
    fn tension_window(&mut self, h: f64) {
        let n = self.n_segments();
        let dur = self.w_dur + h;
        let close = dur >= TENSION_WINDOW * self.ds;
        let (acc, work) = (&mut self.w_acc[..n], &self.force_work[..n]);
        let (mut t_min, mut t_max) = (f64::INFINITY, f64::NEG_INFINITY);
        let inv_dur = 1.0 / dur;
        for i in 0..n {
            let a = acc[i] + h * work[i].y;
            if close {
                t_min = min_of(t_min, a * inv_dur);
                t_max = max_of(t_max, a * inv_dur);
                acc[i] = 0.0;
            } else {
                acc[i] = a;
            }
        }
        self.tension_window_obs = close.then_some((t_min, t_max));
        self.w_dur = if close { 0.0 } else { dur };
    }

    /// The constraint forces of the state a step has reached (`new`: `x_new`, `v_new`,
    /// `contact_new`, `e_new`; else the current state `x`, `v`, `contact`, `e_old`): the multipliers
    /// `Lambda = (mu_i, lambda_i)` for which the constraint accelerations vanish,
    /// `G M^-1 G^T Lambda = -(G a0 + (dG/dt) v)`: for the length constraints
    /// `e_k . (a_{k+1} - a_k) = -(|dv_k|^2 - (e_k . dv_k)^2) / ds`, for the active contacts
    /// `n_i . a_i = -(|v_i|^2 - (n_i . v_i)^2) / R`, with `a0` gravity on the dynamic nodes
    /// and the pulled end's free acceleration (prescribed, or the falling mass's). Their error is the round-off of one
    /// linear solve whatever the step, where multipliers recovered from positions carry the
    /// Newton tolerance amplified by `1 / h^2` (module docs). The matrix is the velocity
    /// stage's (rows and columns at that state), whose factorisation is reused with `reuse`;
    /// the contacts are those of `active` (the velocity stage's last set; the contact set at
    /// rest and after a projection), and a contact that would pull is released and the
    /// system solved again, as in the velocity stage. Sets `force_next` and
    /// `tension_range_next`. Twin of `acceleration_forces` in kernels/step.wgsl.
    fn acceleration_forces(&mut self, new: bool, reuse: bool) -> Result<(), StepError> {
        let n = self.n_segments();
        let (inv_ds, inv_r) = (1.0 / self.ds, 1.0 / self.radius);
        let g = Vec2::new(0.0, -self.gravity);
        let a_end = Vec2::new(0.0, -self.end_accel);
        let (x, v, e) = if new {
            (&self.x_new, &self.v_new, &self.e_new)
        } else {
            (&self.x, &self.v, &self.e_old)
        };
        let (x, v, e) = (&x[..n + 1], &v[..n + 1], &e[..n]);
        for pass in 0..MAX_VELOCITY_PASSES {
            let (active, nrm) = (&self.active[..n], &mut self.n_new[..n]);
            let rhs = &mut self.sys.rhs[..n];
            for i in 0..n {
                let dv = v[i + 1] - v[i];
                let e_dv = e[i].dot(&dv);
                let a_next = if i + 1 < n { g } else { a_end };
                let r_len = (dv.norm_squared() - e_dv * e_dv) * inv_ds + e[i].dot(&(a_next - g));
                let r_con = if active[i] {
                    nrm[i] = x[i] * inv_r;
                    let n_v = nrm[i].dot(&v[i]);
                    (v[i].norm_squared() - n_v * n_v) * inv_r + nrm[i].dot(&g)
                } else {
                    0.0
                };
                rhs[i] = -Vec2::new(r_con, r_len);
            }
            if self.bending > 0.0 {
                mark_in(&mut self.profile, Phase::AccelerationForces);
                // The bending accelerations M^-1 F_bend join a0: in the length rows'
                // e . (a0_{i+1} - a0_i) and the contact rows' n . a0_i (the prescribed end's
                // inverse mass is 0).
                let bend = if new { &self.bend_new } else { &self.bend };
                // A stuck node does not accelerate (friction: the step's inverse masses).
                let w_all = if self.friction > 0.0 {
                    &self.w_eff
                } else {
                    &self.inv_mass
                };
                let w = &w_all[..n + 1];
                let mut a_here = w[0] * bend[0];
                for i in 0..n {
                    let a_next = w[i + 1] * bend[i + 1];
                    let con = if active[i] { nrm[i].dot(&a_here) } else { 0.0 };
                    rhs[i] -= Vec2::new(con, e[i].dot(&(a_next - a_here)));
                    a_here = a_next;
                }
                mark_in(&mut self.profile, Phase::Bending);
            }
            if self.friction > 0.0 {
                mark_in(&mut self.profile, Phase::AccelerationForces);
                // A stuck node does not accelerate: its a0 is 0, not g (the rows above took g),
                // and its segments' rows see that. The contact columns at this state.
                for i in 0..n {
                    if self.pinned[i] {
                        rhs[i].y -= e[i].dot(&g);
                        if i > 0 {
                            rhs[i - 1].y += e[i - 1].dot(&g);
                        }
                    }
                    if active[i] {
                        self.n_col[i] = column_at(nrm[i], self.fric[i]);
                    }
                }
                mark_in(&mut self.profile, Phase::Friction);
            }
            mark_in(&mut self.profile, Phase::AccelerationForces);
            if pass == 0 && reuse {
                self.sys.solve_again(&self.active);
                mark_in(&mut self.profile, Phase::Substitution);
            } else {
                let (n_col, w) = if self.friction > 0.0 {
                    (&self.n_col, &self.w_eff)
                } else {
                    (&self.n_new, &self.inv_mass)
                };
                assemble(&mut self.sys, e, &self.n_new, e, n_col, w, &self.active);
                mark_in(&mut self.profile, Phase::Assembly);
                self.sys.solve(&self.active).map_err(StepError::Singular)?;
                mark_in(&mut self.profile, Phase::Factorisation);
            }
            if pass + 1 == MAX_VELOCITY_PASSES {
                break;
            }
            // A contact may only push, here as in the velocity stage: release pulling ones.
            if !release_pulling(&mut self.active[..n], &self.sys.rhs[..n]) {
                break;
            }
        }
        let (mut t_min, mut t_max) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut finite = true;
        for i in 0..n {
            let f = self.sys.rhs[i];
            finite &= f.x.is_finite() && f.y.is_finite();
            t_min = min_of(t_min, f.y);
            t_max = max_of(t_max, f.y);
            self.force_next[i] = f;
        }
        if !finite {
            return Err(StepError::NonFinite);
        }
        if self.friction > 0.0 {
            let mut forces = std::mem::take(&mut self.force_next);
            self.hold_stuck(&mut forces[..n], (e, x), new);
            self.force_next = forces;
            (t_min, t_max) = (f64::INFINITY, f64::NEG_INFINITY);
            for f in &self.force_next[..n] {
                t_min = min_of(t_min, f.y);
                t_max = max_of(t_max, f.y);
            }
        }
        self.tension_range_next = (t_min, t_max);
        mark_in(&mut self.profile, Phase::AccelerationForces);
        Ok(())
    }

    /// The constraint forces of the current state `(x, v)` at `t` (the next observation's),
    /// from its constraint accelerations.
    pub fn forces_now(&self) -> &[Vec2] {
        &self.force_now
    }

    /// Velocities `v_new` from `mult = h/2 Lambda`, starting from `v_tilde` (held in `x_tilde`;
    /// the pulled end's, `v_tilde[n]`, is its prescribed velocity or its free one).
    fn velocities_from_multipliers(&mut self) {
        let n = self.n_segments();
        let free_end = self.end_is_free();
        // With friction: the contact columns and the step's inverse masses.
        let (n_col, w_all) = if self.friction > 0.0 {
            (&self.n_col, &self.w_eff)
        } else {
            (&self.n_new, &self.inv_mass)
        };
        let (mult, w) = (&self.mult[..n], &w_all[..n + 1]);
        let (e, nrm, v_tilde) = (&self.e_new[..n], &n_col[..n], &self.x_tilde[..n + 1]);
        let v_new = &mut self.v_new[..n + 1];
        let mut f_prev = Vec2::zeros();
        for i in 0..n {
            let f_len = mult[i].y * e[i];
            v_new[i] = v_tilde[i] + w[i] * (f_len + mult[i].x * nrm[i] - f_prev);
            f_prev = f_len;
        }
        v_new[n] = if free_end {
            v_tilde[n] - w[n] * f_prev
        } else {
            v_tilde[n]
        };
    }

    /// SHAKE: Newton on the position constraints. Returns the iterations and the largest
    /// relative length residual reached.
    fn position_stage(&mut self, h: f64, t1: f64) -> Result<(usize, f64), StepError> {
        let n = self.n_segments();
        let (r, r2) = (self.radius, self.radius * self.radius);
        // Column directions at x_n: the segment tangents are the last step's row directions
        // (kept in e_old); contact normals are needed only where contact may act.
        let scale = 0.5 * h * h;
        let ratio = if self.h_prev > 0.0 {
            h / self.h_prev
        } else {
            0.0
        };
        // The pulled end: prescribed at t1, or its free update (held in x_tilde[n]).
        self.x_tilde[n] = if self.end_is_free() {
            free_update_node(self.x[n], self.v[n], h, self.end_accel)
        } else {
            self.x_end(t1)
        };
        let mut x2_max = self.x_tilde[n].norm_squared();
        {
            // Local slices of one length let the compiler drop the bounds checks and keep
            // the buffers' addresses in registers.
            let gravity = self.gravity;
            let (x, v, x_tilde) = (&self.x[..n], &self.v[..n], &mut self.x_tilde[..n]);
            let (force_pos, force_pos_prev) = (&self.force_pos[..n], &mut self.force_pos_prev[..n]);
            let (contact, pinned, active) =
                (&self.contact[..n], &self.pinned[..n], &mut self.active[..n]);
            let (n_old, mult, fric) = (&mut self.n_old[..n], &mut self.mult[..n], &self.fric[..]);
            for i in 0..n {
                let xt = free_update_node(x[i], v[i], h, gravity);
                x_tilde[i] = xt;
                x2_max = max_of(x2_max, xt.norm_squared());
                // Warm start from the previous steps' forces, extrapolated linearly in time,
                // and the previous active set; contact forces only where contact is active.
                let f = force_pos[i];
                let mut m = scale * (f + ratio * (f - force_pos_prev[i]));
                force_pos_prev[i] = f;
                // A stuck node has no contact row (all false without friction).
                let on = contact[i] && !pinned[i];
                active[i] = on;
                if on {
                    n_old[i] = contact_column(x[i], fric.get(i));
                } else {
                    m.x = 0.0;
                }
                mult[i] = m;
            }
        }
        self.mark(Phase::FreeUpdate);
        if self.bending > 0.0 {
            // x_tilde += h^2/2 M^-1 F_bend(x_n).
            x2_max = max_of(x2_max, self.add_bending(false, scale, Scratch::XTilde));
        }
        if self.friction > 0.0 {
            // A stuck node stays where it is (after every force of the free update).
            for i in 0..n {
                if self.pinned[i] {
                    self.x_tilde[i] = self.x[i];
                }
            }
            self.mark(Phase::Friction);
        }
        let free_end = self.end_is_free();
        self.x_scale = x2_max.sqrt().max(self.radius);
        let tol = NEWTON_EPS_FACTOR * f64::EPSILON * self.x_scale / self.ds;
        let (inv_ds, inv_r) = (1.0 / self.ds, 1.0 / self.radius);
        let mut residual = f64::INFINITY;
        // Chord iterations reuse the factorisation while the active set stays as it was.
        let mut factorised = false;
        // The last solve's Newton correction (in sys.rhs), added to the multipliers as the
        // next pass reads them: one pass over them fewer per iterate, the same sums.
        let mut correct = false;
        for iter in 0..MAX_NEWTON_ITERS {
            // One pass: positions from the multipliers (the SHAKE map), primal-dual active
            // set (active while q_mu - m gap > 0), residuals, and the row directions of the
            // Jacobian at this iterate.
            let freeze = iter >= FREEZE_ACTIVE_SET_AFTER;
            let mut changed = false;
            let (mut res_con, mut nan_probe) = (0.0f64, 0.0f64);
            // Local slices of one length let the compiler drop the bounds checks.
            let x_new = &mut self.x_new[..n + 1];
            let (x_old, x_tilde) = (&self.x[..n], &self.x_tilde[..n + 1]);
            // The step's inverse masses: 0 where a node is stuck (friction only).
            let w_all = if self.friction > 0.0 {
                &self.w_eff
            } else {
                &self.inv_mass
            };
            let (mult, mass, w) = (&mut self.mult[..n], &self.mass[..n], &w_all[..n + 1]);
            let (pinned, fric) = (&self.pinned[..n], &self.fric[..]);
            let active = &mut self.active[..n];
            let (e_old, n_old, n_new) =
                (&self.e_old[..n], &mut self.n_old[..n], &mut self.n_new[..n]);
            let (e_new, len2) = (&mut self.e_new[..n], &mut self.len2[..n]);
            let rhs = &mut self.sys.rhs[..n];
            // Row i + 1's correction is read before the pass overwrites it with its residual.
            if correct {
                mult[0] += rhs[0];
            }
            // x_i = x_tilde_i + w_i (lambda_i e_i - lambda_{i-1} e_{i-1} + mu_i n_i), scaled.
            let mut f_len = mult[0].y * e_old[0];
            let mut xi = x_tilde[0] + w[0] * (f_len + mult[0].x * n_old[0]);
            x_new[0] = xi;
            for i in 0..n {
                let x_next = if i + 1 < n {
                    if correct {
                        mult[i + 1] += rhs[i + 1];
                    }
                    let m1 = mult[i + 1];
                    let f_next = m1.y * e_old[i + 1];
                    let x = x_tilde[i + 1] + w[i + 1] * (f_next + m1.x * n_old[i + 1] - f_len);
                    f_len = f_next;
                    x
                } else if free_end {
                    // The falling mass: only the last segment's tension acts on it.
                    x_tilde[n] - w[n] * f_len
                } else {
                    x_tilde[n]
                };
                x_new[i + 1] = x_next;
                let rho2 = xi.norm_squared();
                // An inactive node (q_mu = 0) turns active only inside the disk: no sqrt for
                // the test, and none for the many nodes far from the disk.
                let mut con_res = mult[i].x;
                // A stuck node is held on the disk, outside the active set.
                if active[i] || (rho2 < r2 && !pinned[i]) {
                    let rho = rho2.sqrt();
                    let gap = rho - r;
                    let want = mult[i].x - mass[i] * gap > 0.0;
                    if !freeze && want != active[i] {
                        if want {
                            n_old[i] = contact_column(x_old[i], fric.get(i));
                        }
                        active[i] = want;
                        changed = true;
                    }
                    if active[i] {
                        // x / R rather than x / |x|, as for the tangents: unit up to the gap.
                        n_new[i] = xi * inv_r;
                        con_res = gap;
                        res_con = max_of(res_con, gap.abs());
                    }
                }
                let d = x_next - xi;
                xi = x_next;
                // The length residuals are taken by `length_residuals`, below.
                len2[i] = d.norm_squared();
                // d / ds rather than d / |d|: unit up to the length residual (round-off once
                // converged; 1e-5 at the first iterate, where it only perturbs the Jacobian
                // as little as a chord step would), and it spares the divider, which bounds
                // this loop.
                e_new[i] = d * inv_ds;
                // f64::max drops NaN: a running sum keeps it, for the check below.
                nan_probe += con_res;
                rhs[i].x = -con_res;
            }
            let (res_len, len_sum) = length_residuals(len2, self.ds, rhs);
            nan_probe += len_sum;
            residual = res_len.max(res_con) * inv_ds;
            self.mark(Phase::PositionPass);
            if !(residual.is_finite() && nan_probe.is_finite()) {
                return Err(StepError::NonFinite);
            }
            if !changed && residual <= tol {
                for (f, &m) in self.force_pos[..n].iter_mut().zip(&self.mult[..n]) {
                    *f = m / scale;
                }
                if self.friction > 0.0 {
                    let mut forces = std::mem::take(&mut self.force_pos);
                    self.hold_stuck(&mut forces[..n], (&self.e_old, &self.x), false);
                    self.force_pos = forces;
                }
                return Ok((iter, res_len * inv_ds));
            }
            if factorised && !changed {
                self.sys.solve_again(&self.active);
                self.mark(Phase::Substitution);
            } else {
                assemble(
                    &mut self.sys,
                    &self.e_new,
                    &self.n_new,
                    &self.e_old,
                    &self.n_old,
                    if self.friction > 0.0 {
                        &self.w_eff
                    } else {
                        &self.inv_mass
                    },
                    &self.active,
                );
                self.mark(Phase::Assembly);
                self.sys.solve(&self.active).map_err(StepError::Singular)?;
                self.mark(Phase::Factorisation);
                factorised = true;
            }
            correct = true;
        }
        Err(StepError::NewtonStalled { residual })
    }

    /// Assembles the constraint system with rows and columns at the new configuration
    /// (`e_new`, `n_new`: the velocity stage, and the projection's iterate) and solves it.
    /// With friction the contact columns are `n_col` and the inverse masses the step's.
    fn solve_at_new(&mut self) -> Result<(), StepError> {
        let (n_col, w) = if self.friction > 0.0 {
            (&self.n_col, &self.w_eff)
        } else {
            (&self.n_new, &self.inv_mass)
        };
        assemble(
            &mut self.sys,
            &self.e_new,
            &self.n_new,
            &self.e_new,
            n_col,
            w,
            &self.active,
        );
        self.mark(Phase::Assembly);
        let solved = self.sys.solve(&self.active).map_err(StepError::Singular);
        self.mark(Phase::Factorisation);
        solved
    }

    /// The fast-projection step (module docs): free step, projection, velocities and forces.
    /// Returns the iterations and the largest relative length residual reached.
    fn fast_projection(&mut self, h: f64, t1: f64) -> Result<(usize, f64), StepError> {
        let n = self.n_segments();
        let (r, r2) = (self.radius, self.radius * self.radius);
        let g = Vec2::new(0.0, -self.gravity);
        let free_end = self.end_is_free();
        let x_end = if free_end {
            let a_end = Vec2::new(0.0, -self.end_accel);
            self.x[n] + h * (self.v[n] + h * a_end)
        } else {
            self.x_end(t1)
        };
        let mut x2_max = x_end.norm_squared();
        for i in 0..n {
            // Symplectic Euler: the velocity first, then the position with it.
            let xs = self.x[i] + h * (self.v[i] + h * g);
            self.x_new[i] = xs;
            x2_max = max_of(x2_max, xs.norm_squared());
            self.mult[i] = Vec2::zeros();
            self.push[i] = Vec2::zeros();
            self.active[i] = self.contact[i];
        }
        self.x_new[n] = x_end;
        if self.bending > 0.0 {
            self.mark(Phase::PositionPass);
            // x* += h^2 M^-1 F_bend(x_n): the bending force in the symplectic Euler step.
            x2_max = max_of(x2_max, self.add_bending(false, h * h, Scratch::XNew));
        }
        self.x_scale = x2_max.sqrt().max(r);
        let tol = NEWTON_EPS_FACTOR * f64::EPSILON * self.x_scale / self.ds;
        let (inv_ds, inv_r) = (1.0 / self.ds, 1.0 / r);
        let (ds2, half_inv_ds) = (self.ds * self.ds, 0.5 / self.ds);
        let mut done = None;
        let mut residual = f64::INFINITY;
        for iter in 0..MAX_NEWTON_ITERS {
            // Residuals, the primal-dual active set (as in SHAKE: active while q_mu - m gap
            // > 0, q_mu the summed contact multiplier) and the gradients at this iterate.
            let freeze = iter >= FREEZE_ACTIVE_SET_AFTER;
            let mut changed = false;
            let (mut res_len, mut res_con, mut nan_probe) = (0.0f64, 0.0f64, 0.0f64);
            for i in 0..n {
                let xi = self.x_new[i];
                let rho2 = xi.norm_squared();
                let mut con_res = self.mult[i].x;
                if self.active[i] || rho2 < r2 {
                    let gap = rho2.sqrt() - r;
                    let want = self.mult[i].x - self.mass[i] * gap > 0.0;
                    // Once the set is frozen a contact may still be released (never taken
                    // on): there is no velocity stage to release a pulling one, as in SHAKE,
                    // and releases alone cannot cycle.
                    if (!freeze || !want) && want != self.active[i] {
                        self.active[i] = want;
                        changed = true;
                    }
                    if self.active[i] {
                        self.n_new[i] = xi * inv_r;
                        con_res = gap;
                        res_con = max_of(res_con, gap.abs());
                    }
                }
                let d = self.x_new[i + 1] - xi;
                self.e_new[i] = d * inv_ds;
                let len_res = length_residual(d.norm_squared(), ds2, half_inv_ds);
                res_len = max_of(res_len, len_res.abs());
                nan_probe += len_res + con_res;
                self.sys.rhs[i] = -Vec2::new(con_res, len_res);
            }
            residual = res_len.max(res_con) * inv_ds;
            self.mark(Phase::PositionPass);
            if !(residual.is_finite() && nan_probe.is_finite()) {
                return Err(StepError::NonFinite);
            }
            if !changed && residual <= tol {
                done = Some((iter, res_len * inv_ds));
                break;
            }
            // Rows and columns at the current iterate.
            self.solve_at_new()?;
            // x_i += w_i (dlambda_i e_i - dlambda_{i-1} e_{i-1} + dmu_i n_i). An inactive
            // contact has no column: its summed multiplier is set back to 0, and the
            // displacement its pushes made is taken back (as SHAKE, which rebuilds the
            // positions from the summed multipliers, drops it).
            let mut f_prev = Vec2::zeros();
            for i in 0..n {
                let dl = self.sys.rhs[i];
                let f_len = dl.y * self.e_new[i];
                let w = self.inv_mass[i];
                self.x_new[i] += w * (f_len - f_prev);
                if self.active[i] {
                    let p = w * dl.x * self.n_new[i];
                    self.x_new[i] += p;
                    self.push[i] += p;
                } else if self.push[i] != Vec2::zeros() {
                    self.x_new[i] -= self.push[i];
                    self.push[i] = Vec2::zeros();
                }
                f_prev = f_len;
                self.mult[i] += dl;
            }
            if free_end {
                self.x_new[n] -= self.inv_mass[n] * f_prev;
            }
        }
        let Some(report) = done else {
            return Err(StepError::NewtonStalled { residual });
        };
        // Velocities from the positions; forces: the summed multipliers over h^2, at t_{n+1};
        // those reported for t_n are the previous step's (this one's at the first step).
        let (inv_h, inv_h2) = (1.0 / h, 1.0 / (h * h));
        for i in 0..n {
            self.v_new[i] = (self.x_new[i] - self.x[i]) * inv_h;
        }
        self.v_new[n] = if free_end {
            (self.x_new[n] - self.x[n]) * inv_h
        } else {
            self.v_end(t1)
        };
        self.contact_new.copy_from_slice(&self.active);
        let mut t_max_now = 0.0f64;
        let mut finite = true;
        for i in 0..n {
            let f = self.mult[i] * inv_h2;
            finite &= f.x.is_finite() && f.y.is_finite();
            self.force_work[i] = if self.have_force_vel {
                self.force_vel[i]
            } else {
                f
            };
            t_max_now = max_of(t_max_now, f.y);
            self.force_vel[i] = f;
        }
        if !finite {
            return Err(StepError::NonFinite);
        }
        self.tension_max_vel = t_max_now;
        self.have_force_vel = true;
        Ok(report)
    }

    fn velocity_stage(&mut self, h: f64, t1: f64) -> Result<(), StepError> {
        let n = self.n_segments();
        let gvec = Vec2::new(0.0, -self.gravity);
        // v_tilde = (x_new - x)/h + h/2 g, kept in x_tilde (no longer needed); the pulled
        // end's is its prescribed velocity, or its own with its free acceleration.
        let inv_h = 1.0 / h;
        let (free_end, a_end, v_end) = (
            self.end_is_free(),
            Vec2::new(0.0, -self.end_accel),
            self.v_end(t1),
        );
        {
            let (x_new, x) = (&self.x_new[..n + 1], &self.x[..n + 1]);
            let v_tilde = &mut self.x_tilde[..n + 1];
            for i in 0..n {
                v_tilde[i] = (x_new[i] - x[i]) * inv_h + 0.5 * h * gvec;
            }
            v_tilde[n] = if free_end {
                (x_new[n] - x[n]) * inv_h + 0.5 * h * a_end
            } else {
                v_end
            };
        }
        if self.bending > 0.0 {
            self.mark(Phase::VelocityStage);
            // v_tilde += h/2 M^-1 F_bend(x_{n+1}).
            self.add_bending(true, 0.5 * h, Scratch::XTilde);
        }
        if self.friction > 0.0 {
            self.mark(Phase::VelocityStage);
            // A stuck node is at rest; the contact columns at x_{n+1}.
            for i in 0..n {
                if self.pinned[i] {
                    self.x_tilde[i] = Vec2::zeros();
                }
                let nrm = self.n_new[i];
                self.n_col[i] = column_at(nrm, self.fric[i]);
            }
            self.mark(Phase::Friction);
        }
        // Candidates for velocity contact: the nodes on the disk after the position stage.
        // `mult.x` carries nothing over between passes; the set does.
        for pass in 0..MAX_VELOCITY_PASSES {
            let v_tilde = &self.x_tilde[..n + 1];
            let (e, nrm, active) = (&self.e_new[..n], &self.n_new[..n], &self.active[..n]);
            let rhs = &mut self.sys.rhs[..n];
            for i in 0..n {
                let v_next = v_tilde[i + 1];
                let r_con = if active[i] {
                    nrm[i].dot(&v_tilde[i])
                } else {
                    0.0
                };
                rhs[i] = -Vec2::new(r_con, e[i].dot(&(v_next - v_tilde[i])));
            }
            self.mark(Phase::VelocityStage);
            self.solve_at_new()?;
            std::mem::swap(&mut self.mult, &mut self.sys.rhs);
            self.velocities_from_multipliers();
            if pass + 1 == MAX_VELOCITY_PASSES {
                break;
            }
            // A contact may only push: release pulling ones. Nodes on the disk moving
            // inwards are caught by the next position stage.
            if !release_pulling(&mut self.active[..n], &self.mult[..n]) {
                break;
            }
        }
        // The forces the steps applied at t_n (second order, module docs) before this stage's
        // replace the last.
        let scale = 0.5 * h;
        let mut t_max_vel = 0.0f64;
        let inv_scale = 1.0 / scale;
        let (mult, force_pos) = (&self.mult[..n], &self.force_pos[..n]);
        let (force_vel, force_work) = (&mut self.force_vel[..n], &mut self.force_work[..n]);
        let mut finite = true;
        for i in 0..n {
            force_work[i] = if self.have_force_vel {
                0.5 * (force_vel[i] + force_pos[i])
            } else {
                force_pos[i]
            };
            let f = mult[i] * inv_scale;
            finite &= f.x.is_finite() && f.y.is_finite();
            t_max_vel = max_of(t_max_vel, f.y);
            force_vel[i] = f;
        }
        if !finite {
            return Err(StepError::NonFinite);
        }
        if self.friction > 0.0 {
            let mut forces = std::mem::take(&mut self.force_vel);
            self.hold_stuck(&mut forces[..n], (&self.e_new, &self.x_new), true);
            self.force_vel = forces;
        }
        self.tension_max_vel = t_max_vel;
        self.have_force_vel = true;
        self.mark(Phase::VelocityStage);
        Ok(())
    }
}

/// Releases the active contacts whose multiplier `mult[i].x` pulls (is negative); whether
/// any was released. The velocity stage and the constraint accelerations call it after each
/// solve.
fn release_pulling(active: &mut [bool], mult: &[Vec2]) -> bool {
    let mut changed = false;
    for (a, m) in active.iter_mut().zip(mult) {
        if *a && m.x < 0.0 {
            *a = false;
            changed = true;
        }
    }
    changed
}

/// The length residuals of the segments whose squared lengths are `len2`, in the squared
/// form [`length_residual`], into `rhs[i].y` (negated, as the Newton step's right-hand side),
/// with their largest magnitude and their sum (for the NaN check). Four segments at a time,
/// with partial maxima and sums: the maximum is exact in any order; the sum only tells whether
/// every residual is finite. Without a square root since the squared form, this loop apart
/// still pays: the residuals taken inline in the pass, with one running maximum and sum carried
/// from node to node, made the position pass 34.4 to 34.5 cycles per node-step against 31.0
/// to 31.1 before the lift-off (`bench --breakdown`, two alternations).
#[inline(always)]
fn length_residuals(len2: &[f64], ds: f64, rhs: &mut [Vec2]) -> (f64, f64) {
    const W: usize = 4;
    let n = len2.len();
    let rhs = &mut rhs[..n];
    let (ds2, half_inv_ds) = (ds * ds, 0.5 / ds);
    let (mut max, mut sum) = ([0.0f64; W], [0.0f64; W]);
    let body = n - n % W;
    for (l2, r) in len2[..body]
        .chunks_exact(W)
        .zip(rhs[..body].chunks_exact_mut(W))
    {
        let mut res = [0.0; W];
        for j in 0..W {
            res[j] = length_residual(l2[j], ds2, half_inv_ds);
        }
        for j in 0..W {
            max[j] = max_of(max[j], res[j].abs());
            sum[j] += res[j];
            r[j].y = -res[j];
        }
    }
    let (mut max_all, mut sum_all) = (0.0f64, 0.0f64);
    for j in 0..W {
        max_all = max_of(max_all, max[j]);
        sum_all += sum[j];
    }
    for i in body..n {
        let res = length_residual(len2[i], ds2, half_inv_ds);
        max_all = max_of(max_all, res.abs());
        sum_all += res;
        rhs[i].y = -res;
    }
    (max_all, sum_all)
}

/// A segment's length residual in the squared form `(|d|^2 - ds^2) / (2 ds)`, from its squared
/// length `len2` (`ds2 = ds^2`, `half_inv_ds = 1 / (2 ds)`). Its gradient in `d` is `d / ds`,
/// the row direction the Jacobian takes, so Newton on it is exact (on `|d| - ds` those rows
/// are exact only up to the residual); it equals `|d| - ds` up to a factor `1 + (|d| - ds) /
/// (2 ds)`, one to round-off at convergence, and needs no square root. Twin of the length
/// residual of `newton_pass` in kernels/step.wgsl.
#[inline(always)]
pub fn length_residual(len2: f64, ds2: f64, half_inv_ds: f64) -> f64 {
    (len2 - ds2) * half_inv_ds
}

/// Sticks every stretch of sliding contacts held at both ends by stuck nodes (`slip`,
/// `contact`: the nodes on the disk at the step's start). Such a stretch cannot slide: its `m`
/// nodes on the disk between two held ones are bound by `m + 1` lengths and `m` contacts, one
/// more constraint than their `2 m` coordinates, and the stage's system is singular (measured:
/// a falling mass held at `mu = 0.5` at 50 per L failed its second step so, two nodes sliding
/// back between stuck ones). It is at rest, as a stuck stretch is. Twin of `lock_islands` in
/// kernels/step.wgsl.
fn lock_islands(slip: &mut [Slip], contact: &[bool]) {
    let n = slip.len();
    let mut i = 0;
    while i < n {
        if !contact[i] || slip[i] == Slip::Stuck {
            i += 1;
            continue;
        }
        let start = i;
        while i < n && contact[i] && slip[i] != Slip::Stuck {
            i += 1;
        }
        // Sliding contacts start..i; a stuck node is on the disk.
        if start > 0 && slip[start - 1] == Slip::Stuck && i < n && slip[i] == Slip::Stuck {
            slip[start..i].fill(Slip::Stuck);
        }
    }
}

/// Sets the tensions of the segments between two stuck nodes in `forces` (`.y`). A stuck
/// stretch's tension is statically indeterminate (any distribution within the friction
/// bounds holds it) and moves nothing (its nodes are held), so its rows in the solve are
/// placeholders (`lambda = rhs`, [`assemble`]). The engine reports the distribution that
/// would mobilise the same share of the friction at each node of a weightless arc: geometric
/// between the tensions of
/// the segments that bound the stretch (linear where one of them is not positive). It is the
/// warm start of the slide that may follow.
fn stuck_stretch_tensions(forces: &mut [Vec2], pinned: &[bool]) {
    let n = forces.len();
    let mut i0 = 0;
    while i0 < n {
        if !pinned[i0] {
            i0 += 1;
            continue;
        }
        let mut i1 = i0;
        while i1 + 1 < n && pinned[i1 + 1] {
            i1 += 1;
        }
        // Segments i0..i1 join two stuck nodes; i0 - 1 and i1 bound the stretch.
        let left = if i0 > 0 { forces[i0 - 1].y } else { 0.0 };
        let right = forces[i1].y;
        let m = (i1 - i0 + 1) as f64;
        for k in i0..i1 {
            let u = (k - i0 + 1) as f64 / m;
            forces[k].y = if left > 0.0 && right > 0.0 {
                left * (right / left).powf(u)
            } else {
                left + (right - left) * u
            };
        }
        i0 = i1 + 1;
    }
}

/// Assembles the constraint Jacobian `d(constraint rows)/d(multipliers)`.
///
/// Rows are the constraints with gradients at the current configuration (`e_row` unit
/// segment tangents, `n_row` unit disk normals); columns are the force directions of the
/// multipliers (`e_col`, `n_col`): at the old configuration for SHAKE, at the current one
/// for the velocity stage. Inactive contacts get the row `mu_i = value` and no column; for
/// such a decoupled row only the entries the solve's scalar path reads are written.
fn assemble(
    sys: &mut BlockTridiagonal,
    e_row: &[Vec2],
    n_row: &[Vec2],
    e_col: &[Vec2],
    n_col: &[Vec2],
    inv_mass: &[f64],
    active: &[bool],
) {
    let n = e_row.len();
    let (n_row, e_col, n_col) = (&n_row[..n], &e_col[..n], &n_col[..n]);
    let (inv_mass, active) = (&inv_mass[..n + 1], &active[..n]);
    let (lower_out, diag_out, upper_out) =
        (&mut sys.lower[..n], &mut sys.diag[..n], &mut sys.upper[..n]);
    for i in 0..n {
        let (w, w1) = (inv_mass[i], inv_mass[i + 1]);
        let (er, nr) = (e_row[i], n_row[i]);
        let e_prev = if i > 0 { e_col[i - 1] } else { Vec2::zeros() };
        // Row 1: length of segment i; its coupling to mu_{i+1} only if that contact acts
        // (an inactive contact's column is left out: its mu is 0 once set).
        let l11 = w * er.dot(&e_prev);
        // Both ends held (two stuck nodes, friction only): the row is `lambda_i = rhs`.
        let d11 = if w + w1 == 0.0 {
            1.0
        } else {
            -(w + w1) * er.dot(&e_col[i])
        };
        let (u10, u11) = if i + 1 < n {
            (
                if active[i + 1] {
                    w1 * er.dot(&n_col[i + 1])
                } else {
                    0.0
                },
                w1 * er.dot(&e_col[i + 1]),
            )
        } else {
            (0.0, 0.0)
        };
        if !active[i] {
            // Row 0 is `mu_i = value`: a decoupled row, of which the solve reads only these.
            lower_out[i][(1, 1)] = l11;
            diag_out[i][(1, 1)] = d11;
            upper_out[i][(1, 0)] = u10;
            upper_out[i][(1, 1)] = u11;
            continue;
        }
        // Row 0: contact of node i (gap |x_i| - R).
        let lower = Mat2::new(0.0, -w * nr.dot(&e_prev), 0.0, l11);
        let diag = Mat2::new(
            w * nr.dot(&n_col[i]),
            w * nr.dot(&e_col[i]),
            -w * er.dot(&n_col[i]),
            d11,
        );
        let upper = Mat2::new(0.0, 0.0, u10, u11);
        lower_out[i] = lower;
        diag_out[i] = diag;
        upper_out[i] = upper;
    }
}
