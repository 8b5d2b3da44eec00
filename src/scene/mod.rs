//! Scene files (TOML) and `--set key=value` overrides, validated into a [`Scene`].
//!
//! ```toml
//! [chain]
//! pi2 = 0.15915494309189535   # R / L, > 0
//! pi3 = 0.0                   # g / a, >= 0
//! pulled_length = 1.0         # pulled-side length / L (default 1)
//! bending = 0.0               # bending stiffness B / (rho a L^3), in [0, 1] (default 0: a string)
//!
//! [drive]
//! mass_ratio = 0.0            # pi1 = rho L / M of a falling mass at the pulled end, in [0, 1];
//!                             # 0 (the default): the end is moved at the acceleration a
//!
//! [contact]
//! friction = 0.0              # Coulomb coefficient mu of the pulley, in [0, 1] (default 0);
//!                             # needs scheme = "shake"
//!
//! [numerics]
//! segments_per_length = 400   # segments per L
//! scheme = "shake"            # "shake" (second order, default) or "fast_projection"
//! cfl = 0.5                   # c dt / ds with c = sqrt(max T / rho) (default DEFAULT_CFL)
//! # dt = 2e-4                 # or a fixed step (units of sqrt(L/a)): exactly one of cfl, dt
//! t_end = 1.2                 # in units of sqrt(L/a)
//! t_lo_rtol = 1e-2            # requested relative accuracy of t_LO (default 1e-2)
//! # t_star_rtol = 2e-2        # requested relative accuracy of t_star (default: none)
//! stop = "events"             # end once every requested event is measured, or "t_end"
//!
//! [output]
//! events = ["lift_off", "snap"]   # the events measured (default both)
//! ```
//!
//! Every error names where the value came from (file and line, or the `--set` flag), the
//! key and the allowed range. Unknown keys are errors.

pub mod chain;
pub mod parse;

pub use parse::{InputError, Origin, Override, SceneError, line_of, read_input};

/// Default CFL number `c dt / ds`. In the first stability study (docs/results.md; reference
/// scene to `tbar = 1.75`, 200 to 1600 segments per L) 0.5 and 0.6 ran through, 0.7 stalled
/// after lift-off from 800 segments per L on; 0.5 leaves margin for the tension growth.
pub const DEFAULT_CFL: f64 = 0.5;
/// Largest CFL number a scene may ask for. Measured on the reference scene (pi2 = 1/(2 pi),
/// pi3 = 0, to t = 1.5; docs/results.md): 0.6 snaps at every mesh from 100 to 8000 per L with
/// t* within the mesh's error of its value at cfl 0.5; 0.7 diverges before the snap at 4000 per L
/// and at 100 per L gives a snap 5 % early (t_kpeak 1.31 against 1.42), numbers that look valid
/// but are not; 0.8 diverges at 400 per L and 1000 per L. Above the bound the run is refused
/// rather than trusted to end `unstable`: on coarse meshes the instability may not grow before
/// `t_end`.
pub const CFL_STABLE_MAX: f64 = 0.6;
/// Default requested accuracy of `t_lo`.
pub const DEFAULT_T_LO_RTOL: f64 = 1e-2;
/// Default end time (units of `sqrt(L/a)`): past the snap of the reference scenes.
pub const DEFAULT_T_END: f64 = 2.0;
/// Default resolution (segments per `L`).
pub const DEFAULT_SEGMENTS_PER_LENGTH: u32 = 200;
/// Most nodes one run may have (memory and step cost bound: about 1 KB per node).
pub const MAX_NODES: u64 = 2_000_000;

/// A validated, dimensionless scene (`L = a = rho = 1`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Scene {
    /// Pulley radius over chain half-length, `R / L`.
    pub pi2: f64,
    /// Gravity over pull acceleration, `g / a`.
    pub pi3: f64,
    /// Pulled-side hanging length at rest (units of `L`).
    pub pulled_length: f64,
    /// Chain mass per `L` over the pulled mass, `pi1 = rho L / M` (`drive.mass_ratio`): the
    /// pulled end carries a mass `M` on which the constant force `M a` acts. 0: the end is
    /// moved at the acceleration `a` (the prescribed drive, the limit `M -> infinity`).
    pub mass_ratio: f64,
    /// Bending stiffness over `rho a L^3`, `B / (rho a L^3)` (`chain.bending`; 0: the ideal
    /// string). Discrete-elastic-rod forces on the turning angles ([`crate::cpu::bending`]).
    pub bending: f64,
    /// Coulomb friction coefficient of the pulley, `mu` (`contact.friction`; 0: frictionless).
    /// Sliding and sticking in the contact's active set ([`crate::cpu::step`]); CPU path, SHAKE.
    pub friction: f64,
    /// Segments per `L`.
    pub segments_per_length: u32,
    /// CFL number `c dt / ds`, `c = sqrt(max T / rho)` (the step follows the tension; unused
    /// with a fixed `dt`).
    pub cfl: f64,
    /// A fixed step (units of `sqrt(L/a)`), instead of the CFL rule (`numerics.dt`).
    pub dt: Option<f64>,
    /// The time-stepping scheme (`numerics.scheme`).
    pub scheme: Scheme,
    /// End time (units of `sqrt(L/a)`).
    pub t_end: f64,
    /// Requested relative accuracy of the lift-off time; a run whose pulley has too few
    /// segments across its radius for it ends `under_resolved`
    /// ([`crate::summary::record::min_segments_per_radius`]).
    pub t_lo_rtol: f64,
    /// Requested relative accuracy of the snap time `t_star` (`numerics.t_star_rtol`; none by
    /// default): `"auto"` resolution then gives the mesh the snap needs, and a run after
    /// lift-off on a coarser one ends `under_resolved`
    /// ([`crate::summary::record::snap_segments_per_length`]).
    pub t_star_rtol: Option<f64>,
    /// What the run records beyond its summary (`[output]`).
    pub output: Output,
    /// The events the run measures (`output.events`).
    pub events: Events,
    /// When the run ends (`numerics.stop`).
    pub stop: Stop,
    /// How `segments_per_length` was chosen (`numerics.resolution`).
    pub resolution: Resolution,
    /// Whether the run is repeated at half the resolution for error bars
    /// (`numerics.error_estimate`; [`crate::summary::error`]).
    pub error_estimate: bool,
}

/// How a scene's resolution is chosen (`numerics.resolution`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Resolution {
    /// `"fixed"` (the default): `numerics.segments_per_length` as given.
    Fixed,
    /// `"auto"`: the segments per `L` the pulley needs for `t_lo_rtol`
    /// ([`auto_segments_per_length`]), at least `numerics.segments_per_length`.
    Auto,
}

/// The segments per `L` that `numerics.resolution = "auto"` gives a pulley of radius `pi2`:
/// enough segments across the radius for `t_lo_rtol`
/// ([`crate::summary::record::min_segments_per_radius`]) and, where asked, enough for
/// `t_star_rtol` ([`crate::summary::record::snap_segments_per_length`]), twice that with
/// `error_estimate` (so that the run at half the resolution is resolved too), at least
/// `floor`, rounded up to an even count (the half-resolution run has exactly half).
pub fn auto_segments_per_length(
    pi2: f64,
    t_lo_rtol: f64,
    t_star_rtol: Option<f64>,
    error_estimate: bool,
    floor: u32,
) -> u32 {
    let lift_off = crate::summary::record::min_segments_per_radius(t_lo_rtol) / pi2;
    let snap = t_star_rtol.map_or(0.0, |r| {
        crate::summary::record::snap_segments_per_length(pi2, r)
    });
    let levels = if error_estimate { 2.0 } else { 1.0 };
    let need = (levels * lift_off.max(snap)).ceil().max(floor as f64);
    let n = need.min(u32::MAX as f64 - 1.0) as u32;
    n + n % 2
}

/// The events a scene asks to measure (`output.events`). Lift-off is watched in every run
/// (the snapping history starts there); the snap's curvature history is recorded only where
/// the snap is asked for or a series needs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Events {
    /// `"lift_off"`: `t_lo`, `s_c_lo` and their window.
    pub lift_off: bool,
    /// `"snap"`: `t_star`, `alpha`, `t_kpeak`, `t_reversal`, the local exponents, `beta`.
    /// Without it no snap history is recorded (a series may still measure the curvature).
    pub snap: bool,
}

impl Events {
    /// Both events (the default).
    pub const ALL: Events = Events {
        lift_off: true,
        snap: true,
    };

    /// The names of the requested events, as in scene files.
    pub fn names(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        if self.lift_off {
            v.push("lift_off");
        }
        if self.snap {
            v.push("snap");
        }
        v
    }
}

/// The time-stepping scheme (`numerics.scheme`). Both share the constraint solve, the contact
/// active set and every diagnostic; only the step differs (src/cpu/step.rs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// `"shake"` (the default): RATTLE, velocity Verlet with SHAKE positions, second order.
    Shake,
    /// `"fast_projection"`: a symplectic-Euler free step, then a Newton-like projection onto
    /// the length and active contact constraints with the gradients at the current iterate,
    /// velocity `(x_new - x_old) / dt`; first order (Goldenthal et al. 2007).
    FastProjection,
}

impl Scheme {
    /// Every scheme, the default first.
    pub const ALL: [Scheme; 2] = [Scheme::Shake, Scheme::FastProjection];

    /// The name in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Shake => "shake",
            Scheme::FastProjection => "fast_projection",
        }
    }

    /// The scheme of that name.
    pub fn named(name: &str) -> Option<Scheme> {
        Scheme::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// When a run ends (`numerics.stop`), unless it fails first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stop {
    /// `"events"` (the default): once every requested event is measured, or at `t_end`.
    Events,
    /// `"t_end"`: at `t_end` whatever was measured.
    TEnd,
}

/// A time series (or profile set) a scene may ask for in `[output] series = [...]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Series {
    /// `Kbar_6(t)`, the curvature norm.
    Kbar,
    /// `<sbar>(t)`, the curvature-weighted position of the peak.
    SMean,
    /// Speed of the straight free-side part (region I).
    VHang,
    /// Speed of the free end.
    VFreeEnd,
    /// Length of chain off the pulley between C and C*.
    DeltaS,
    /// Angle between C and C* at the centre.
    ThetaStar,
    /// Excess length `Delta s - R theta*`.
    DeltaL,
    /// Largest tension.
    TensionMax,
    /// Node positions at every `shape_interval`.
    Shape,
    /// `kappabar / Kbar` against `stilde = (sbar - <sbar>) Kbar` near `t*`.
    Collapse,
    /// Mean downward acceleration of the pulled end since the previous sample: 1 for the
    /// prescribed drive, the falling mass's own with `drive.mass_ratio`.
    DriveAccel,
}

impl Series {
    /// Every series, in the order of the docs.
    pub const ALL: [Series; 11] = [
        Series::Kbar,
        Series::SMean,
        Series::VHang,
        Series::VFreeEnd,
        Series::DeltaS,
        Series::ThetaStar,
        Series::DeltaL,
        Series::TensionMax,
        Series::Shape,
        Series::Collapse,
        Series::DriveAccel,
    ];

    /// The name used in scene files and HDF5.
    pub fn name(self) -> &'static str {
        match self {
            Series::Kbar => "kbar",
            Series::SMean => "s_mean",
            Series::VHang => "v_hang",
            Series::VFreeEnd => "v_free_end",
            Series::DeltaS => "delta_s",
            Series::ThetaStar => "theta_star",
            Series::DeltaL => "delta_l",
            Series::TensionMax => "tension_max",
            Series::Shape => "shape",
            Series::Collapse => "collapse",
            Series::DriveAccel => "drive_accel",
        }
    }
}

/// What a run records beyond its summary. A scene that asks for nothing pays nothing.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Output {
    /// Bit `k` set: `Series::ALL[k]` requested.
    series: u16,
    /// Time between two samples of the time series (units of `sqrt(L/a)`); 0: every step.
    pub interval: f64,
    /// Time between two shape snapshots (units of `sqrt(L/a)`).
    pub shape_interval: f64,
}

/// Default time between shape snapshots.
pub const DEFAULT_SHAPE_INTERVAL: f64 = 0.05;

impl Output {
    /// Whether `s` was requested.
    pub fn wants(&self, s: Series) -> bool {
        let k = Series::ALL.iter().position(|&x| x == s).expect("listed");
        self.series & (1 << k) != 0
    }

    /// The requested series as bits: bit `k` for `Series::ALL[k]`.
    pub fn mask(&self) -> u16 {
        self.series
    }

    /// Whether any series was requested.
    pub fn any(&self) -> bool {
        self.series != 0
    }

    /// Requests `s`.
    pub fn request(&mut self, s: Series) {
        let k = Series::ALL.iter().position(|&x| x == s).expect("listed");
        self.series |= 1 << k;
    }

    /// The requested series, in the order of [`Series::ALL`].
    pub fn requested(&self) -> Vec<Series> {
        Series::ALL.into_iter().filter(|&s| self.wants(s)).collect()
    }
}

impl Scene {
    /// A scene with every numerics key at its default and a pulled side of `L`.
    pub fn with_defaults(pi2: f64, pi3: f64, segments_per_length: u32) -> Scene {
        Scene {
            pi2,
            pi3,
            pulled_length: 1.0,
            mass_ratio: 0.0,
            bending: 0.0,
            friction: 0.0,
            segments_per_length,
            cfl: DEFAULT_CFL,
            t_end: DEFAULT_T_END,
            t_lo_rtol: DEFAULT_T_LO_RTOL,
            t_star_rtol: None,
            output: Output {
                series: 0,
                interval: 0.0,
                shape_interval: DEFAULT_SHAPE_INTERVAL,
            },
            events: Events::ALL,
            stop: Stop::Events,
            dt: None,
            scheme: Scheme::Shake,
            resolution: Resolution::Fixed,
            error_estimate: false,
        }
    }
}

/// Largest tension (units of `rho a L`) before lift-off, from the exact solution
/// ([`crate::exact::Exact::tension`]) over the chain of length `1 + pi pi2 + pulled_length`:
/// at `t = 0` (the tension does not grow before lift-off: `s_C` shrinks), the largest of the
/// arc's ends, the pulled end, and, with `pi3 > 1`, the arc's interior maximum at
/// `cos phi = -1 / pi3`.
pub fn tension_max_before_lift_off(pi2: f64, pi3: f64, pulled_length: f64) -> f64 {
    let exact = crate::exact::Exact { pi2, pi3 };
    let pi = std::f64::consts::PI;
    let s_c = exact.s_c(0.0);
    let mut at = vec![s_c, s_c + pi * pi2, s_c + pi * pi2 + pulled_length];
    if pi3 > 1.0 {
        at.push(s_c + pi2 * (-1.0 / pi3).acos());
    }
    at.into_iter()
        .map(|s| exact.tension(s, 0.0))
        .fold(0.0, f64::max)
}

/// Times and arc points sampled for the largest tension of a falling mass or a pulley with
/// friction before lift-off: the tension is then not largest at rest everywhere (the mass's
/// pull changes as it speeds up), and 32 times by 16 arc angles and the pulled end bound it to
/// a fraction of a per cent on the issue's scenes, well inside the margin of `CFL_STABLE_MAX`.
const TENSION_MAX_SAMPLES: (usize, usize) = (32, 16);

/// The largest tension before lift-off: [`tension_max_before_lift_off`] for the
/// prescribed drive without friction; with a falling mass or friction, the largest of the
/// exact solution ([`crate::exact::Friction`], which is the falling mass's at `mu = 0`) over
/// [`TENSION_MAX_SAMPLES`] (at rest only, for a chain the friction holds).
fn tension_max_of(scene: &Scene) -> f64 {
    if scene.mass_ratio == 0.0 && scene.friction == 0.0 {
        return tension_max_before_lift_off(scene.pi2, scene.pi3, scene.pulled_length);
    }
    let exact = crate::exact::Friction::of(scene, scene.pulled_length);
    let t_lo = exact.t_lo();
    let t_top = if t_lo.is_nan() { 0.0 } else { t_lo };
    let (n_t, n_phi) = TENSION_MAX_SAMPLES;
    let pi = std::f64::consts::PI;
    let l_end = 1.0 + pi * scene.pi2 + scene.pulled_length;
    let mut t_max = 0.0f64;
    for k in 0..=n_t {
        let t = t_top * k as f64 / n_t as f64;
        let s_c = exact.s_c(t);
        for j in 0..=n_phi {
            let s = s_c + pi * scene.pi2 * j as f64 / n_phi as f64;
            t_max = t_max.max(exact.tension(s, t));
        }
        t_max = t_max.max(exact.tension(l_end, t));
    }
    t_max
}

/// The largest fixed step the engine knows to be stable for a scene: `CFL_STABLE_MAX ds /
/// sqrt(T)` with `T` the largest tension before lift-off ([`tension_max_before_lift_off`]).
/// After lift-off the tension grows (about 10 times by the snap on the reference scene), so a
/// step within this bound may still be too large there: that part of the bound is only
/// empirical ([`Scene::warnings`]).
pub fn dt_stable_max(scene: &Scene) -> f64 {
    dt_bound(scene).0
}

/// [`dt_stable_max`] of a chain, and the wave speed `c = sqrt(max T + 4 B S / ds^2)` it comes
/// from (the bending wave's term only with bending: [`crate::cpu::bending::wave_speed_squared`],
/// with `S` the stiffening of the arc's turning `2 asin(ds / 2R)` at rest).
fn dt_bound(scene: &Scene) -> (f64, f64) {
    let (pi2, bending, segments_per_length) = (scene.pi2, scene.bending, scene.segments_per_length);
    let ds = 1.0 / segments_per_length as f64;
    let t_max = tension_max_of(scene);
    // k = 2 tan(dtheta / 2) with dtheta = 2 asin(ds / 2R).
    let arc_k = 2.0 * (ds / (2.0 * pi2)).min(1.0).asin().tan();
    let s = crate::cpu::bending::stiffening(arc_k);
    let c = crate::cpu::bending::wave_speed_squared(t_max, bending, ds, s).sqrt();
    (CFL_STABLE_MAX / segments_per_length as f64 / c, c)
}

impl Scene {
    /// What a user should know about an accepted scene before it runs (printed by the CLI).
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if let (Some(dt), Scheme::FastProjection) = (self.dt, self.scheme) {
            w.push(format!(
                "numerics.dt = {dt:e} with scheme \"fast_projection\": no stability bound is known for this scheme (the cfl limit {CFL_STABLE_MAX} was measured for \"shake\"); it dissipates about 2 % of the pull's work, which can hide a gain of that size from the energy check"
            ));
        } else if let Some(dt) = self.dt {
            w.push(format!(
                "numerics.dt = {dt:e} is a fixed step: within the bound known before lift-off (dt <= {:.3e}: c dt/ds <= {CFL_STABLE_MAX}), but past lift-off the tension grows (about 10 times by the snap, so c dt/ds about 3 times): a step above about a third of the bound may pass the limit before t*, and a fixed step takes no rotation limit; the status reason says when c dt/ds passed the limit, if it did",
                dt_stable_max(self)
            ));
        }
        w
    }
}

/// The distinct warnings of `scenes`, each once, in the order they first appear.
pub fn distinct_warnings(scenes: &[Scene]) -> Vec<String> {
    let mut seen = std::collections::BTreeSet::new();
    scenes
        .iter()
        .flat_map(Scene::warnings)
        .filter(|w| seen.insert(w.clone()))
        .collect()
}
