//! Where a CPU run's time goes: the cost breakdown of `atwood bench --breakdown`
//! (docs/benchmarks.md).
//!
//! A [`Profile`] attributes the time between two marks to the phase named by the second mark:
//! the stepper and the run loop call [`Profile::mark`] at the end of each phase (through
//! `Stepper::mark`, a no-op without a profile: one branch per phase and step). Time is read
//! from the processor's time-stamp counter on x86-64 (reference cycles at the nominal clock),
//! elsewhere from [`std::time::Instant`] in nanoseconds. Two banks split a run at its lift-off.

/// One phase of a step or of the run loop around it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// The free update of the position stage and its warm start (`free_update_node`).
    FreeUpdate,
    /// The SHAKE map from multipliers to positions, the contact active set, the residuals
    /// and the row directions: one pass per Newton iterate (the projection's pass for
    /// `fast_projection`).
    PositionPass,
    /// Assembling the constraint matrix (`assemble`).
    Assembly,
    /// Elimination and substitution of a new matrix (`BlockTridiagonal::solve`).
    Factorisation,
    /// Substitution with a kept factorisation (`BlockTridiagonal::solve_again`): chord
    /// iterates and the forces of the new state.
    Substitution,
    /// The velocity stage without its assembly and solves: right-hand sides, velocities from
    /// the multipliers, the contact releases, the forces the step applied.
    VelocityStage,
    /// The forces of the new state at the acceleration level, without assembly and solves.
    AccelerationForces,
    /// The tension window and the shift of the state.
    Window,
    /// The lift-off rule's observation (contact pressure near C).
    LiftOff,
    /// The snap's curvature sums and history.
    Curvature,
    /// The step size, the series, the tension and energy checks, the step statistics.
    Bookkeeping,
    /// The bending forces and their passes (`chain.bending` only).
    Bending,
    /// The friction's sliding checks and its passes (`contact.friction` only).
    Friction,
}

impl Phase {
    /// Every phase, in the order of a step.
    pub const ALL: [Phase; 13] = [
        Phase::FreeUpdate,
        Phase::PositionPass,
        Phase::Assembly,
        Phase::Factorisation,
        Phase::Substitution,
        Phase::VelocityStage,
        Phase::AccelerationForces,
        Phase::Window,
        Phase::LiftOff,
        Phase::Curvature,
        Phase::Bookkeeping,
        Phase::Bending,
        Phase::Friction,
    ];

    /// The phase's name in the breakdown.
    pub fn name(self) -> &'static str {
        match self {
            Phase::FreeUpdate => "free update",
            Phase::PositionPass => "position pass (map, active set, residuals)",
            Phase::Assembly => "assembly",
            Phase::Factorisation => "factorisation + substitution",
            Phase::Substitution => "substitution (kept factorisation)",
            Phase::VelocityStage => "velocity stage (rest)",
            Phase::AccelerationForces => "acceleration forces (rest)",
            Phase::Window => "tension window, shift",
            Phase::LiftOff => "lift-off observation",
            Phase::Curvature => "curvature sums",
            Phase::Bookkeeping => "step size, checks, statistics",
            Phase::Bending => "bending forces and passes",
            Phase::Friction => "friction checks and passes",
        }
    }
}

/// Counts of one bank: ticks per phase, calls of the two solves, steps.
#[derive(Debug, Clone, Default)]
pub struct Bank {
    /// Ticks per phase, indexed as [`Phase::ALL`].
    pub ticks: [u64; Phase::ALL.len()],
    /// Calls of [`Phase::Factorisation`].
    pub factorisations: u64,
    /// Calls of [`Phase::Substitution`].
    pub substitutions: u64,
    /// Steps taken.
    pub steps: u64,
}

/// The breakdown of one run (module docs).
#[derive(Debug, Clone)]
pub struct Profile {
    /// Before lift-off (0) and after (1).
    pub banks: [Bank; 2],
    /// The bank being filled.
    pub bank: usize,
    last: u64,
    origin: std::time::Instant,
}

impl Default for Profile {
    fn default() -> Self {
        Self::new()
    }
}

impl Profile {
    /// An empty profile whose clock starts now.
    pub fn new() -> Self {
        let origin = std::time::Instant::now();
        let mut p = Self {
            banks: Default::default(),
            bank: 0,
            last: 0,
            origin,
        };
        p.last = p.now();
        p
    }

    /// Whether ticks are time-stamp-counter cycles (else nanoseconds).
    pub const CYCLES: bool = cfg!(target_arch = "x86_64");

    #[inline]
    fn now(&self) -> u64 {
        #[cfg(target_arch = "x86_64")]
        {
            // SAFETY: `rdtsc` has no preconditions on x86-64.
            unsafe { std::arch::x86_64::_rdtsc() }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            self.origin.elapsed().as_nanos() as u64
        }
    }

    /// Ticks since the last mark or lap, and starts the next interval (a stopwatch, for
    /// timings outside the phases).
    #[inline]
    pub fn lap(&mut self) -> u64 {
        let t = self.now();
        let dt = t.wrapping_sub(self.last);
        self.last = t;
        dt
    }

    /// Books the time since the last mark to `phase`.
    #[inline]
    pub fn mark(&mut self, phase: Phase) {
        let dt = self.lap();
        let b = &mut self.banks[self.bank];
        b.ticks[phase as usize] += dt;
        match phase {
            Phase::Factorisation => b.factorisations += 1,
            Phase::Substitution => b.substitutions += 1,
            _ => {}
        }
    }

    /// Wall time since the profile started.
    pub fn elapsed(&self) -> std::time::Duration {
        self.origin.elapsed()
    }
}
