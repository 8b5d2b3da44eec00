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
//! - Block row `i` (one per dynamic node `i = 0..n_segments`) holds `(mu_i, lambda_i)`:
//!   `mu_i >= 0` pushes node `i` out along the disk normal (contact force, units `rho a L`),
//!   `lambda_i` is the tension of segment `i` (units `rho a L`).
//! - Position stage (SHAKE): `x_{n+1} = x_n + h v_n + h^2/2 (g + M^-1 F(Lambda_p))` with the
//!   constraint directions taken at `x_n`, solved for `Lambda_p` by exact Newton on the
//!   banded system (its Jacobian uses the directions at the current iterate) and a
//!   primal-dual active set for contact (node `i` active while `q_mu - m_i gap_i > 0`).
//! - Velocity stage (RATTLE): `v_{n+1} = (x_{n+1} - x_n)/h + h/2 (g + M^-1 F(Lambda_v))`
//!   with `G(x_{n+1}) v_{n+1}` matching the pulled end, contact again an active set.
//! - Forces reported for time `t_n` are `(Lambda_v of step n-1 + Lambda_p of step n) / 2`:
//!   `Lambda_p` approximates the force at `t_n + h/3` and `Lambda_v` that at `t_n - h/3`,
//!   so their mean is second order, where either alone is first order.

use super::solve::{BlockTridiagonal, Mat2, SingularBlock, Vec2};

/// Newton on the position constraints stops once every relative length residual
/// `| |x_{k+1} - x_k| - ds | / ds` and contact gap over `ds` is below
/// `NEWTON_EPS_FACTOR * eps * x_scale / ds`: the round-off floor of a length computed
/// from coordinates of size `x_scale` (MODEL.md: a fixed absolute tolerance fails at fine
/// meshes). 64 leaves room for the summation over a few terms per entry.
pub const NEWTON_EPS_FACTOR: f64 = 64.0;
/// Newton iterations allowed per step before the step is declared stalled.
pub const MAX_NEWTON_ITERS: usize = 40;
/// After this many Newton iterations the contact active set is frozen, so that a node
/// grazing the disk cannot make the primal-dual active set cycle forever.
pub const FREEZE_ACTIVE_SET_AFTER: usize = 16;
/// Passes of the velocity-stage active set (each pass is one linear solve).
pub const MAX_VELOCITY_PASSES: usize = 6;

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
    /// Lumped node masses (units of `rho L`); the prescribed end's entry is unused.
    pub mass: Vec<f64>,
    /// Inverse masses; 0 for the prescribed pulled end.
    pub inv_mass: Vec<f64>,
    /// Initial position of the pulled end.
    pub x_end0: Vec2,
    /// Size of the coordinates, for the round-off floor of the Newton tolerance.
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
    /// `(contact force mu_i, tension lambda_i)` at `t_obs`, second order (module docs).
    pub force_obs: Vec<Vec2>,

    force_pos: Vec<Vec2>,
    force_vel: Vec<Vec2>,
    have_force_vel: bool,
    e_old: Vec<Vec2>,
    n_old: Vec<Vec2>,
    e_new: Vec<Vec2>,
    n_new: Vec<Vec2>,
    x_tilde: Vec<Vec2>,
    x_new: Vec<Vec2>,
    v_new: Vec<Vec2>,
    mult: Vec<Vec2>,
    active: Vec<bool>,
    contact_new: Vec<bool>,
    sys: BlockTridiagonal,
}

#[inline]
fn unit(d: Vec2) -> Vec2 {
    d / d.norm()
}

impl Stepper {
    /// A run at rest in configuration `x` (node 0 the free end, the last node the pulled end),
    /// segments of length `ds`, nodes with `|x| - R <= contact_tol` starting in contact.
    pub fn new(x: Vec<Vec2>, ds: f64, radius: f64, gravity: f64) -> Self {
        let n_nodes = x.len();
        assert!(n_nodes >= 3, "a chain needs at least two segments");
        let n_dyn = n_nodes - 1;
        let mut mass = vec![ds; n_nodes];
        mass[0] = 0.5 * ds;
        let mut inv_mass: Vec<f64> = mass.iter().map(|m| 1.0 / m).collect();
        inv_mass[n_nodes - 1] = 0.0;
        let contact: Vec<bool> = x[..n_dyn]
            .iter()
            .map(|p| p.norm() - radius <= 1e-12 * radius.max(ds))
            .collect();
        let x_scale = x.iter().map(|p| p.norm()).fold(radius, f64::max);
        let zeros = vec![Vec2::zeros(); n_nodes];
        Self {
            ds,
            radius,
            gravity,
            mass,
            inv_mass,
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
            force_pos: vec![Vec2::zeros(); n_dyn],
            force_vel: vec![Vec2::zeros(); n_dyn],
            have_force_vel: false,
            e_old: vec![Vec2::zeros(); n_dyn],
            n_old: vec![Vec2::zeros(); n_dyn],
            e_new: vec![Vec2::zeros(); n_dyn],
            n_new: vec![Vec2::zeros(); n_dyn],
            x_tilde: zeros.clone(),
            x_new: zeros.clone(),
            v_new: zeros,
            mult: vec![Vec2::zeros(); n_dyn],
            contact_new: contact.clone(),
            active: contact,
            sys: BlockTridiagonal::new(n_dyn),
            x,
        }
    }

    /// Number of nodes, `n_segments + 1`.
    pub fn n_nodes(&self) -> usize {
        self.x.len()
    }

    /// Number of segments (= dynamic nodes = block rows).
    pub fn n_segments(&self) -> usize {
        self.x.len() - 1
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
    /// Largest tension of the latest velocity stage (or `None` before the first step).
    pub fn tension_max_latest(&self) -> Option<f64> {
        self.have_force_vel
            .then(|| self.force_vel.iter().map(|f| f.y).fold(0.0, f64::max))
    }

    /// Largest rate of rotation of a segment at `t`, `|e_k x (v_{k+1} - v_k)| / ds` (1/time).
    pub fn rotation_rate_max(&self) -> f64 {
        let mut w_max = 0.0f64;
        for k in 0..self.n_segments() {
            let d = self.x[k + 1] - self.x[k];
            let dv = self.v[k + 1] - self.v[k];
            let w = (d.x * dv.y - d.y * dv.x).abs() / (self.ds * d.norm());
            w_max = w_max.max(w);
        }
        w_max
    }

    /// Advances the run by `h`. On success the observation fields hold the state and the
    /// forces at the old time.
    pub fn step(&mut self, h: f64) -> Result<StepReport, StepError> {
        let t1 = self.t + h;
        let newton_iters = self.position_stage(h, t1)?;
        // The position stage's active set is the geometric contact at t_{n+1}; the
        // velocity stage works on its own copy.
        self.contact_new.copy_from_slice(&self.active);
        // Forces at t_n (second order), see the module docs.
        for i in 0..self.n_segments() {
            self.force_obs[i] = if self.have_force_vel {
                0.5 * (self.force_vel[i] + self.force_pos[i])
            } else {
                self.force_pos[i]
            };
        }
        self.velocity_stage(h, t1)?;
        let length_residual = self.length_residual(&self.x_new);
        if !length_residual.is_finite() {
            return Err(StepError::NonFinite);
        }
        // Shift: the old state becomes the observation, the new one the current state.
        std::mem::swap(&mut self.x_obs, &mut self.x);
        std::mem::swap(&mut self.x, &mut self.x_new);
        std::mem::swap(&mut self.v_obs, &mut self.v);
        std::mem::swap(&mut self.v, &mut self.v_new);
        std::mem::swap(&mut self.contact_obs, &mut self.contact);
        std::mem::swap(&mut self.contact, &mut self.contact_new);
        self.t_obs = self.t;
        self.t = t1;
        Ok(StepReport {
            newton_iters,
            length_residual,
        })
    }

    /// Largest relative length residual `| |x_{k+1} - x_k| - ds | / ds` of a configuration.
    pub fn length_residual(&self, x: &[Vec2]) -> f64 {
        let mut r = 0.0f64;
        for k in 0..self.n_segments() {
            let e = ((x[k + 1] - x[k]).norm() - self.ds).abs() / self.ds;
            // NaN-propagating max: a NaN residual must not hide behind a finite one.
            r = if e.is_nan() { e } else { r.max(e) };
        }
        r
    }

    /// Positions `x_new` from the scaled multipliers `mult = h^2/2 Lambda` (SHAKE map).
    fn positions_from_multipliers(&mut self, x_end: Vec2) {
        let n = self.n_segments();
        for i in 0..n {
            let mut f = self.mult[i].y * self.e_old[i] + self.mult[i].x * self.n_old[i];
            if i > 0 {
                f -= self.mult[i - 1].y * self.e_old[i - 1];
            }
            self.x_new[i] = self.x_tilde[i] + self.inv_mass[i] * f;
        }
        self.x_new[n] = x_end;
    }

    /// Velocities `v_new` from `mult = h/2 Lambda`, starting from `v_tilde` (held in `x_tilde`).
    fn velocities_from_multipliers(&mut self, v_end: Vec2) {
        let n = self.n_segments();
        for i in 0..n {
            let mut f = self.mult[i].y * self.e_new[i] + self.mult[i].x * self.n_new[i];
            if i > 0 {
                f -= self.mult[i - 1].y * self.e_new[i - 1];
            }
            self.v_new[i] = self.x_tilde[i] + self.inv_mass[i] * f;
        }
        self.v_new[n] = v_end;
    }

    fn position_stage(&mut self, h: f64, t1: f64) -> Result<usize, StepError> {
        let n = self.n_segments();
        let gvec = Vec2::new(0.0, -self.gravity);
        for i in 0..n {
            self.e_old[i] = unit(self.x[i + 1] - self.x[i]);
            self.n_old[i] = unit(self.x[i]);
            self.x_tilde[i] = self.x[i] + h * self.v[i] + 0.5 * h * h * gvec;
        }
        let x_end = self.x_end(t1);
        // Warm start from the previous step's forces and active set.
        let scale = 0.5 * h * h;
        for i in 0..n {
            self.mult[i] = scale * self.force_pos[i];
            self.active[i] = self.contact[i];
        }
        let tol = NEWTON_EPS_FACTOR * f64::EPSILON * self.x_scale / self.ds;
        let mut residual = f64::INFINITY;
        for iter in 0..MAX_NEWTON_ITERS {
            self.positions_from_multipliers(x_end);
            // Primal-dual active set: active while q_mu - m gap > 0.
            let mut changed = false;
            if iter < FREEZE_ACTIVE_SET_AFTER {
                for i in 0..n {
                    let gap = self.x_new[i].norm() - self.radius;
                    let want = self.mult[i].x - self.mass[i] * gap > 0.0;
                    if want != self.active[i] {
                        self.active[i] = want;
                        changed = true;
                    }
                }
            }
            residual = 0.0;
            for i in 0..n {
                let len = (self.x_new[i + 1] - self.x_new[i]).norm() - self.ds;
                let gap = if self.active[i] {
                    self.x_new[i].norm() - self.radius
                } else {
                    0.0
                };
                let r = len.abs().max(gap.abs()) / self.ds;
                residual = if r.is_nan() { r } else { residual.max(r) };
                self.e_new[i] = unit(self.x_new[i + 1] - self.x_new[i]);
                self.n_new[i] = unit(self.x_new[i]);
                self.sys.rhs[i] =
                    -Vec2::new(if self.active[i] { gap } else { self.mult[i].x }, len);
            }
            if !residual.is_finite() {
                return Err(StepError::NonFinite);
            }
            if !changed && residual <= tol {
                for i in 0..n {
                    self.force_pos[i] = self.mult[i] / scale;
                }
                return Ok(iter);
            }
            assemble(
                &mut self.sys,
                &self.e_new,
                &self.n_new,
                &self.e_old,
                &self.n_old,
                &self.inv_mass,
                &self.active,
            );
            self.sys.solve().map_err(StepError::Singular)?;
            for i in 0..n {
                self.mult[i] += self.sys.rhs[i];
            }
        }
        Err(StepError::NewtonStalled { residual })
    }

    fn velocity_stage(&mut self, h: f64, t1: f64) -> Result<(), StepError> {
        let n = self.n_segments();
        let gvec = Vec2::new(0.0, -self.gravity);
        let v_end = self.v_end(t1);
        // v_tilde = (x_new - x)/h + h/2 g, kept in x_tilde (no longer needed).
        for i in 0..n {
            self.x_tilde[i] = (self.x_new[i] - self.x[i]) / h + 0.5 * h * gvec;
        }
        // Candidates for velocity contact: the nodes on the disk after the position stage.
        // `mult.x` carries nothing over between passes; the set does.
        for pass in 0..MAX_VELOCITY_PASSES {
            for i in 0..n {
                let dv = if i + 1 < n {
                    self.x_tilde[i + 1] - self.x_tilde[i]
                } else {
                    v_end - self.x_tilde[i]
                };
                let r_con = if self.active[i] {
                    self.n_new[i].dot(&self.x_tilde[i])
                } else {
                    0.0
                };
                self.sys.rhs[i] = -Vec2::new(r_con, self.e_new[i].dot(&dv));
            }
            assemble(
                &mut self.sys,
                &self.e_new,
                &self.n_new,
                &self.e_new,
                &self.n_new,
                &self.inv_mass,
                &self.active,
            );
            self.sys.solve().map_err(StepError::Singular)?;
            self.mult.copy_from_slice(&self.sys.rhs);
            self.velocities_from_multipliers(v_end);
            if pass + 1 == MAX_VELOCITY_PASSES {
                break;
            }
            // A contact may only push: release pulling ones. Nodes on the disk moving
            // inwards are caught by the next position stage.
            let mut changed = false;
            for i in 0..n {
                if self.active[i] && self.mult[i].x < 0.0 {
                    self.active[i] = false;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        let scale = 0.5 * h;
        for i in 0..n {
            self.force_vel[i] = self.mult[i] / scale;
            if !(self.force_vel[i].x.is_finite() && self.force_vel[i].y.is_finite()) {
                return Err(StepError::NonFinite);
            }
        }
        self.have_force_vel = true;
        Ok(())
    }
}

/// Assembles the constraint Jacobian `d(constraint rows)/d(multipliers)`.
///
/// Rows are the constraints with gradients at the current configuration (`e_row` unit
/// segment tangents, `n_row` unit disk normals); columns are the force directions of the
/// multipliers (`e_col`, `n_col`): at the old configuration for SHAKE, at the current one
/// for the velocity stage. Inactive contacts get the row `mu_i = value`.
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
    for i in 0..n {
        let (w, w1) = (inv_mass[i], inv_mass[i + 1]);
        let (er, nr) = (e_row[i], n_row[i]);
        let e_prev = if i > 0 { e_col[i - 1] } else { Vec2::zeros() };
        // Row 0: contact of node i (gap |x_i| - R). Row 1: length of segment i.
        let mut lower = Mat2::zeros();
        let mut diag = Mat2::zeros();
        let mut upper = Mat2::zeros();
        if active[i] {
            lower[(0, 1)] = -w * nr.dot(&e_prev);
            diag[(0, 0)] = w * nr.dot(&n_col[i]);
            diag[(0, 1)] = w * nr.dot(&e_col[i]);
        } else {
            diag[(0, 0)] = 1.0;
        }
        lower[(1, 1)] = w * er.dot(&e_prev);
        diag[(1, 0)] = -w * er.dot(&n_col[i]);
        diag[(1, 1)] = -(w + w1) * er.dot(&e_col[i]);
        if i + 1 < n {
            upper[(1, 0)] = w1 * er.dot(&n_col[i + 1]);
            upper[(1, 1)] = w1 * er.dot(&e_col[i + 1]);
        }
        sys.lower[i] = lower;
        sys.diag[i] = diag;
        sys.upper[i] = upper;
    }
}
