//! The exact solution before lift-off (docs/model.md, "Exact solution before lift-off").
//!
//! Dimensionless units: `L = a = rho = 1`, so `R = pi2`, `g = pi3`, times are `tbar` and
//! arc lengths `sbar`, measured from the free end. Valid for `0 <= t <= t_lo()` only.

use std::f64::consts::PI;

/// The exact pre-lift-off motion of one scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exact {
    /// Pulley radius `R / L`.
    pub pi2: f64,
    /// Gravity over pull acceleration `g / a`.
    pub pi3: f64,
}

impl Exact {
    /// Lift-off time `tbar_LO = sqrt(2 (1 + pi3) / (3 + pi3))`.
    pub fn t_lo(&self) -> f64 {
        (2.0 * (1.0 + self.pi3) / (3.0 + self.pi3)).sqrt()
    }

    /// Hanging free-side length at lift-off, `2 / (3 + pi3)` (units of `L`).
    pub fn s_c_lo(&self) -> f64 {
        2.0 / (3.0 + self.pi3)
    }

    /// Time the pulled end's tension `T_end(t) = (2 + pi R) - g t^2` vanishes (the default
    /// pulled length `L`): `sqrt((2 + pi R) / g)`, infinite without gravity. The pulled side
    /// compresses there if that comes before [`Exact::t_lo`].
    pub fn t_compress(&self) -> f64 {
        ((2.0 + PI * self.pi2) / self.pi3).sqrt()
    }

    /// Whether the pulled side compresses before lift-off ([`Exact::t_compress`] before
    /// [`Exact::t_lo`]).
    pub fn compresses_before_lift_off(&self) -> bool {
        self.t_compress() < self.t_lo()
    }

    /// The `pi3` above which a pulley of radius `pi2` compresses before lift-off: the positive
    /// root of `2 g^2 - pi R g - 3 (2 + pi R) = 0` (`t_compress = t_lo`).
    pub fn compression_boundary(pi2: f64) -> f64 {
        let b = PI * pi2;
        (b + (b * b + 24.0 * (2.0 + b)).sqrt()) / 4.0
    }

    /// Arc length of the first contact point C, `1 - t^2 / 2`.
    pub fn s_c(&self, t: f64) -> f64 {
        1.0 - 0.5 * t * t
    }

    /// Common sliding speed of every point, `t` (units of `sqrt(a L)`).
    pub fn speed(&self, t: f64) -> f64 {
        t
    }

    /// Tension at arc length `s` (units of `rho a L`): free side, arc, then pulled side.
    pub fn tension(&self, s: f64, t: f64) -> f64 {
        let (r, g) = (self.pi2, self.pi3);
        let sc = self.s_c(t);
        if s <= sc {
            (1.0 + g) * s
        } else if s <= sc + PI * r {
            let phi = (s - sc) / r;
            s + g * r * phi.sin() + g * sc
        } else {
            s + g * sc - g * (s - sc - PI * r)
        }
    }

    /// Contact pressure on the arc at arc length `s` in `[s_c, s_c + pi R]` (units of `rho a`).
    pub fn pressure(&self, s: f64, t: f64) -> f64 {
        let (r, g) = (self.pi2, self.pi3);
        let sc = self.s_c(t);
        let phi = (s - sc) / r;
        -t * t / r + 2.0 * g * phi.sin() + (s + g * sc) / r
    }

    /// Minimum contact pressure (at C), `[(1 + g) - t^2 (3 + g) / 2] / R`.
    pub fn pressure_min(&self, t: f64) -> f64 {
        let g = self.pi3;
        ((1.0 + g) - 0.5 * t * t * (3.0 + g)) / self.pi2
    }
}

/// The exact pre-lift-off motion with a finite pulled mass `M` (issue 20's
/// `drive.mass_ratio = pi1 = rho L / M`): the pulled end carries `M`, on which the constant
/// force `M a` acts (its weight when `a = g`, the experiments' `pi3 = 1`), instead of being
/// moved at the acceleration `a`. Units as [`Exact`]; `pulled` is the pulled-side length at
/// rest (units of `L`), so the chain is `L_end = 1 + pi pi2 + pulled` long.
///
/// While the chain keeps contact it still moves as one body along itself, now with the mass:
/// if `x(t)` is the length pulled over the pulley, `s_C = 1 - x` and the pulled side is
/// `pulled + x`. Along the path, gravity pulls the pulled side forward and the free side
/// back (the arc's ends are at the same height, so it adds nothing), and the pressure does
/// no work:
///
/// ```text
/// (1/pi1 + L_end) x'' = 1/pi1 + g (pulled - 1) + 2 g x
/// x'' = A + k^2 x,   A = (1 + pi1 g (pulled - 1)) / (1 + pi1 L_end),   k^2 = 2 pi1 g / (1 + pi1 L_end)
/// x = (A / k^2)(cosh(k t) - 1),   v = x' = (A / k) sinh(k t),   x'' = A cosh(k t)
/// ```
///
/// (`A t^2 / 2`, `A t` and `A` as `k -> 0`, computed without cancellation). The tension is
/// [`Exact::tension`]'s with the acceleration `x''` in place of 1, and the pressure at C is
/// `(T_C - v^2) / R = ((x'' + g) s_C - v^2) / R`, the smallest on the arc while `x'' >= 0`.
/// It vanishes at the lift-off time, the first root of `(x'' + g)(1 - x) = v^2`. For `g = 0`:
/// `t_LO = sqrt(2 (1 + pi1 L_end) / 3)` with `s_C = 2/3`, as without the mass; a heavier
/// chain only slows the clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FallingMass {
    /// Chain mass over pulled mass `rho L / M` (0: the prescribed drive, [`Exact`]).
    pub pi1: f64,
    /// Pulley radius `R / L`.
    pub pi2: f64,
    /// Gravity over the pull's acceleration `g / a`.
    pub pi3: f64,
    /// Pulled-side length at rest / `L`.
    pub pulled: f64,
}

impl FallingMass {
    /// Length of the chain, `1 + pi pi2 + pulled`.
    pub fn l_end(&self) -> f64 {
        1.0 + PI * self.pi2 + self.pulled
    }

    /// The rate `k` of the motion `x'' = A + k^2 x`, `sqrt(2 pi1 g / (1 + pi1 L_end))` (units
    /// of `1 / sqrt(L/a)`): the lift-off rule's clock
    /// ([`crate::events::liftoff::pulled_clock`]).
    pub fn clock_rate(&self) -> f64 {
        self.a_k().1
    }

    /// `A` and `k` of the motion `x'' = A + k^2 x`.
    fn a_k(&self) -> (f64, f64) {
        let d = 1.0 + self.pi1 * self.l_end();
        let a = (1.0 + self.pi1 * self.pi3 * (self.pulled - 1.0)) / d;
        (a, (2.0 * self.pi1 * self.pi3 / d).sqrt())
    }

    /// Length pulled over the pulley by time `t`, `x(t)`.
    pub fn pulled_in(&self, t: f64) -> f64 {
        let (a, k) = self.a_k();
        let u = 0.5 * k * t;
        let shape = if u == 0.0 { 1.0 } else { u.sinh() / u };
        0.5 * a * t * t * shape * shape
    }

    /// Common sliding speed of every point, `x'(t)` (units of `sqrt(a L)`).
    pub fn speed(&self, t: f64) -> f64 {
        let (a, k) = self.a_k();
        let u = k * t;
        a * t * if u == 0.0 { 1.0 } else { u.sinh() / u }
    }

    /// Acceleration of the pulled end (and of every point along the chain), `x''(t)` (units
    /// of `a`): the drive's acceleration history before lift-off.
    pub fn acceleration(&self, t: f64) -> f64 {
        let (a, k) = self.a_k();
        a * (k * t).cosh()
    }

    /// Arc length of the first contact point C, `1 - x(t)`.
    pub fn s_c(&self, t: f64) -> f64 {
        1.0 - self.pulled_in(t)
    }

    /// Tension at arc length `s` (units of `rho a L`): free side, arc, then pulled side.
    pub fn tension(&self, s: f64, t: f64) -> f64 {
        let (r, g, acc) = (self.pi2, self.pi3, self.acceleration(t));
        let sc = self.s_c(t);
        if s <= sc {
            (acc + g) * s
        } else if s <= sc + PI * r {
            acc * s + g * r * ((s - sc) / r).sin() + g * sc
        } else {
            acc * s + g * sc - g * (s - sc - PI * r)
        }
    }

    /// Contact pressure on the arc at arc length `s` in `[s_c, s_c + pi R]` (units of `rho
    /// a`): `(T - v^2) / R + g sin(phi)`, `phi = (s - s_C) / R`, the tension's form on the arc.
    pub fn pressure(&self, s: f64, t: f64) -> f64 {
        let (r, g) = (self.pi2, self.pi3);
        let (sc, v) = (self.s_c(t), self.speed(t));
        let phi = (s - sc) / r;
        (self.acceleration(t) * s + g * sc - v * v) / r + 2.0 * g * phi.sin()
    }

    /// Contact pressure at C, `((x'' + g) s_C - v^2) / R` (units of `rho a`).
    pub fn pressure_min(&self, t: f64) -> f64 {
        let v = self.speed(t);
        ((self.acceleration(t) + self.pi3) * self.s_c(t) - v * v) / self.pi2
    }

    /// Lift-off time: the first zero of [`FallingMass::pressure_min`], by bisection to the
    /// last bit (the pressure falls from `(A + g) / R > 0` at rest and is negative once C
    /// would reach the free end).
    pub fn t_lo(&self) -> f64 {
        first_zero(|t| self.pressure_min(t), 1.0)
    }

    /// Hanging free-side length at lift-off, `s_C(t_LO)` (units of `L`).
    pub fn s_c_lo(&self) -> f64 {
        self.s_c(self.t_lo())
    }
}

/// The first zero of a pressure `f(t)` that is positive at rest and negative once C would reach
/// the free end: doubling from `t = 1` to a negative value, then bisection down to `ulps` units
/// in the last place (or until the midpoint repeats).
fn first_zero(f: impl Fn(f64) -> f64, ulps: f64) -> f64 {
    let mut hi = 1.0;
    while f(hi) > 0.0 {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    while hi - lo > ulps * f64::EPSILON * hi {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if f(mid) > 0.0 { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// The exact pre-lift-off state of either drive, as the verification against it reads it
/// ([`crate::report::verify`]): the contact point, the common speed, and the tension and arc
/// pressure at arc length `s` from the free end, at time `t`.
pub trait PreLiftOff {
    /// Arc length of C (units of `L`).
    fn s_c(&self, t: f64) -> f64;
    /// Common sliding speed (units of `sqrt(a L)`).
    fn speed(&self, t: f64) -> f64;
    /// Tension (units of `rho a L`).
    fn tension(&self, s: f64, t: f64) -> f64;
    /// Contact pressure on the arc (units of `rho a`).
    fn pressure(&self, s: f64, t: f64) -> f64;
}

macro_rules! pre_lift_off {
    ($t:ty) => {
        impl PreLiftOff for $t {
            fn s_c(&self, t: f64) -> f64 {
                <$t>::s_c(self, t)
            }
            fn speed(&self, t: f64) -> f64 {
                <$t>::speed(self, t)
            }
            fn tension(&self, s: f64, t: f64) -> f64 {
                <$t>::tension(self, s, t)
            }
            fn pressure(&self, s: f64, t: f64) -> f64 {
                <$t>::pressure(self, s, t)
            }
        }
    };
}
pre_lift_off!(Exact);
pre_lift_off!(FallingMass);
pre_lift_off!(Friction);

/// RK4 steps per unit time of [`Friction`]'s one-body motion with a falling mass: its
/// truncation error, `O(h^4)` with `h = 1/8192` on a motion of rates of order 1, is below 1e-14
/// (checked against the frictionless closed form [`FallingMass`] in the tests).
pub const FRICTION_RK4_STEPS_PER_TIME: f64 = 8192.0;

/// `expm1(z) / z`, 1 at `z = 0` (no cancellation: `expm1` is exact near 0).
fn expm1c(z: f64) -> f64 {
    if z == 0.0 { 1.0 } else { z.exp_m1() / z }
}

/// The exact pre-lift-off motion with Coulomb friction `mu` on the pulley (issue 20's
/// `contact.friction`), for the prescribed drive (`pi1 = 0`) or a falling mass. Units as
/// [`Exact`].
///
/// While the chain slides over the whole half circle every point moves along it with the
/// common speed `v` and acceleration `A` (1 for the prescribed drive), and the friction
/// `mu P` per length opposes the slide. Along the arc, at the tangent's angle `phi` from C,
/// the tangential and normal balances are `dT/ds = A + g cos(phi) + mu P` and
/// `P = T/R + g sin(phi) - v^2/R`, so that `dT/dphi - mu T = R (A + g cos phi) + mu (g R sin
/// phi - v^2)`, with `T(0) = T_1 = (A + g) s_C` from the free side:
///
/// ```text
/// T(phi) = e^(mu phi) T_1 + (R A - mu v^2) (e^(mu phi) - 1) / mu
///          + g R [(1 - mu^2) sin phi - 2 mu cos phi + 2 mu e^(mu phi)] / (1 + mu^2)
/// ```
///
/// (the frictionless `T_1 + R A phi + g R sin phi` at `mu = 0`; at rest and without the arc's
/// weight the capstan `T(pi) = e^(mu pi) T_1`). The pressure at C is `(T_1 - v^2)/R`, as
/// without friction, and the smallest on the arc (friction only raises `T` along it): **for
/// the prescribed drive lift-off does not depend on `mu`**. With a falling mass, `M A = M a -
/// T_end` and `T_end = T(pi) + (A - g) l_p` (the pulled side `l_p = pulled + x`) give, with
/// `x` the length pulled in (`s_C = 1 - x`), `e = e^(mu pi)`, `E = (e - 1)/mu` and
/// `G = 2 mu (1 + e) / (1 + mu^2)`:
///
/// ```text
/// A = [1 + pi1 (g l_p - e g s_C - g R G + mu E v^2)] / [1 + pi1 (e s_C + R E + l_p)]
/// ```
///
/// a one-body ODE `x'' = A(x, x')` with no closed form (the friction's `v^2` term), integrated
/// here by RK4 ([`FRICTION_RK4_STEPS_PER_TIME`]). At rest the slide starts only if `A(0, 0) > 0`:
/// `1/pi1 + g pulled > e g + g R G`, the capstan bound with the arc's weight. Otherwise the
/// friction holds the chain ([`Friction::holds`]) and nothing moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Friction {
    /// Chain mass over pulled mass `rho L / M` (0: the prescribed drive).
    pub pi1: f64,
    /// Pulley radius `R / L`.
    pub pi2: f64,
    /// Gravity over the pull's acceleration `g / a`.
    pub pi3: f64,
    /// Pulled-side length at rest / `L`.
    pub pulled: f64,
    /// Coulomb coefficient `mu`.
    pub mu: f64,
}

impl Friction {
    /// The exact motion of `scene` (either drive, its friction) on a pulled side of length
    /// `pulled` (the discretised one, where a run compares with it).
    pub fn of(scene: &crate::scene::Scene, pulled: f64) -> Self {
        Self {
            pi1: scene.mass_ratio,
            pi2: scene.pi2,
            pi3: scene.pi3,
            pulled,
            mu: scene.friction,
        }
    }

    /// `(e^(mu pi), (e^(mu pi) - 1) / mu, 2 mu (1 + e^(mu pi)) / (1 + mu^2))`.
    fn factors(&self) -> (f64, f64, f64) {
        let mu = self.mu;
        let e = (mu * PI).exp();
        (
            e,
            PI * expm1c(mu * PI),
            2.0 * mu * (1.0 + e) / (1.0 + mu * mu),
        )
    }

    /// The common acceleration `A` with `x` pulled in at speed `v` (units of `a`).
    fn accel(&self, x: f64, v: f64) -> f64 {
        if self.pi1 == 0.0 {
            return 1.0;
        }
        let (g, r, p1) = (self.pi3, self.pi2, self.pi1);
        let (e, big_e, big_g) = self.factors();
        let (sc, lp) = (1.0 - x, self.pulled + x);
        let num = 1.0 + p1 * (g * lp - e * g * sc - g * r * big_g + self.mu * big_e * v * v);
        let den = 1.0 + p1 * (e * sc + r * big_e + lp);
        num / den
    }

    /// Whether the friction holds the chain at rest: a falling mass that cannot start the
    /// slide, `A(0, 0) <= 0` (the prescribed drive always slides).
    pub fn holds(&self) -> bool {
        self.pi1 > 0.0 && self.accel(0.0, 0.0) <= 0.0
    }

    /// `(x, v, A)` at `t`: the length pulled in, the speed and the acceleration. With a
    /// falling mass each call integrates from rest; the last result is kept per thread, as the
    /// verification asks for every node at one time.
    pub fn motion(&self, t: f64) -> (f64, f64, f64) {
        type Last = std::cell::Cell<Option<(Friction, f64, (f64, f64, f64))>>;
        thread_local! { static LAST: Last = const { std::cell::Cell::new(None) }; }
        if self.pi1 == 0.0 {
            return (0.5 * t * t, t, 1.0);
        }
        if self.holds() {
            return (0.0, 0.0, 0.0);
        }
        if let Some((f, t_last, m)) = LAST.get()
            && f == *self
            && t_last == t
        {
            return m;
        }
        let m = self.integrate(t);
        LAST.set(Some((*self, t, m)));
        m
    }

    /// [`Friction::motion`] by RK4 from rest.
    fn integrate(&self, t: f64) -> (f64, f64, f64) {
        let steps = (t * FRICTION_RK4_STEPS_PER_TIME).ceil().max(1.0) as usize;
        let h = t / steps as f64;
        let f = |x: f64, v: f64| (v, self.accel(x, v));
        let (mut x, mut v) = (0.0, 0.0);
        for _ in 0..steps {
            let (k1x, k1v) = f(x, v);
            let (k2x, k2v) = f(x + 0.5 * h * k1x, v + 0.5 * h * k1v);
            let (k3x, k3v) = f(x + 0.5 * h * k2x, v + 0.5 * h * k2v);
            let (k4x, k4v) = f(x + h * k3x, v + h * k3v);
            x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
            v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        }
        (x, v, self.accel(x, v))
    }

    /// Arc length of C, `1 - x(t)`.
    pub fn s_c(&self, t: f64) -> f64 {
        1.0 - self.motion(t).0
    }

    /// Common sliding speed (units of `sqrt(a L)`).
    pub fn speed(&self, t: f64) -> f64 {
        self.motion(t).1
    }

    /// Acceleration of every point along the chain (units of `a`).
    pub fn acceleration(&self, t: f64) -> f64 {
        self.motion(t).2
    }

    /// The tension on the arc at the angle `phi` from C (type docs), in the state `(x, v, A)`.
    fn arc_tension(&self, phi: f64, (x, v, acc): (f64, f64, f64)) -> f64 {
        let (g, r, mu) = (self.pi3, self.pi2, self.mu);
        let t1 = (acc + g) * (1.0 - x);
        let em = (mu * phi).exp();
        em * t1
            + (r * acc - mu * v * v) * phi * expm1c(mu * phi)
            + g * r * ((1.0 - mu * mu) * phi.sin() - 2.0 * mu * phi.cos() + 2.0 * mu * em)
                / (1.0 + mu * mu)
    }

    /// Tension at arc length `s` (units of `rho a L`): free side, arc, then pulled side.
    pub fn tension(&self, s: f64, t: f64) -> f64 {
        let m = self.motion(t);
        let (g, r, acc) = (self.pi3, self.pi2, m.2);
        let sc = 1.0 - m.0;
        if s <= sc {
            (acc + g) * s
        } else if s <= sc + PI * r {
            self.arc_tension((s - sc) / r, m)
        } else {
            self.arc_tension(PI, m) + (acc - g) * (s - sc - PI * r)
        }
    }

    /// Contact pressure on the arc at arc length `s` in `[s_c, s_c + pi R]` (units of `rho a`).
    pub fn pressure(&self, s: f64, t: f64) -> f64 {
        let m = self.motion(t);
        let phi = (s - (1.0 - m.0)) / self.pi2;
        (self.arc_tension(phi, m) - m.1 * m.1) / self.pi2 + self.pi3 * phi.sin()
    }

    /// Contact pressure at C, `((A + g) s_C - v^2) / R` (units of `rho a`).
    pub fn pressure_min(&self, t: f64) -> f64 {
        let (x, v, acc) = self.motion(t);
        ((acc + self.pi3) * (1.0 - x) - v * v) / self.pi2
    }

    /// Lift-off time: the first zero of [`Friction::pressure_min`] by bisection (NaN where
    /// the friction holds the chain: it never lifts off).
    pub fn t_lo(&self) -> f64 {
        if self.holds() {
            return f64::NAN;
        }
        first_zero(|t| self.pressure_min(t), 4.0)
    }

    /// Hanging free-side length at lift-off (NaN where the chain is held).
    pub fn s_c_lo(&self) -> f64 {
        let t = self.t_lo();
        if t.is_nan() { t } else { self.s_c(t) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn friction_zero_is_the_frictionless_solution() {
        for (pi1, pi2, pi3, pulled) in [
            (0.0, 0.2, 1.0, 1.0),
            (0.1, 0.1592, 1.0, 1.0),
            (0.3, 0.3, 2.0, 1.5),
        ] {
            let f = Friction {
                pi1,
                pi2,
                pi3,
                pulled,
                mu: 0.0,
            };
            let m = FallingMass {
                pi1,
                pi2,
                pi3,
                pulled,
            };
            let e = Exact { pi2, pi3 };
            for t in [0.1, 0.5, 0.8] {
                let (sc, v) = if pi1 > 0.0 {
                    (m.s_c(t), m.speed(t))
                } else {
                    (e.s_c(t), e.speed(t))
                };
                assert!((f.s_c(t) - sc).abs() < 1e-13, "{pi1} {t}");
                assert!((f.speed(t) - v).abs() < 1e-13);
                for s in [0.3 * sc, sc + 0.5 * PI * pi2, sc + PI * pi2 + 0.3] {
                    let want = if pi1 > 0.0 {
                        m.tension(s, t)
                    } else {
                        e.tension(s, t)
                    };
                    assert!((f.tension(s, t) - want).abs() < 1e-12, "{pi1} {t} {s}");
                }
            }
            let want = if pi1 > 0.0 { m.t_lo() } else { e.t_lo() };
            assert!(
                (f.t_lo() - want).abs() < 1e-12,
                "{pi1}: {} {want}",
                f.t_lo()
            );
        }
    }

    #[test]
    fn the_friction_tension_solves_its_balance() {
        // dT/dphi = mu T + R (A + g cos phi) + mu (g R sin phi - v^2), by central differences.
        let f = Friction {
            pi1: 0.2,
            pi2: 0.15,
            pi3: 1.0,
            pulled: 1.0,
            mu: 0.3,
        };
        let t = 0.6;
        let m = f.motion(t);
        let (r, g, mu) = (f.pi2, f.pi3, f.mu);
        for phi in [0.3, 1.5, 2.9] {
            let d = 1e-5;
            let dt = (f.arc_tension(phi + d, m) - f.arc_tension(phi - d, m)) / (2.0 * d);
            let rhs = mu * f.arc_tension(phi, m)
                + r * (m.2 + g * phi.cos())
                + mu * (g * r * phi.sin() - m.1 * m.1);
            assert!((dt - rhs).abs() < 1e-8, "{phi}: {dt} {rhs}");
        }
        // The tension at the pulled end is what accelerates the mass: M (a - A) = T_end.
        let l_end = 1.0 + PI * f.pi2 + f.pulled;
        let t_end = f.tension(l_end, t);
        assert!(((1.0 - m.2) / f.pi1 - t_end).abs() < 1e-12, "{t_end}");
        // The prescribed drive's lift-off is the frictionless one, for any mu.
        for mu in [0.1, 0.3, 1.0] {
            let p = Friction {
                pi1: 0.0,
                pi2: 0.2,
                pi3: 1.0,
                pulled: 1.0,
                mu,
            };
            assert!((p.t_lo() - 1.0).abs() < 1e-13);
        }
        // A falling mass: friction slows the slide and delays lift-off.
        let slow = |mu| {
            Friction {
                pi1: 0.1,
                pi2: 0.2,
                pi3: 1.0,
                pulled: 1.0,
                mu,
            }
            .t_lo()
        };
        assert!(slow(0.1) > slow(0.0) && slow(0.3) > slow(0.1));
    }

    #[test]
    fn a_mass_is_held_below_the_capstan_bound() {
        // At rest, held iff 1/pi1 + g pulled <= e^(mu pi) g + g R G; as R -> 0 this is the
        // capstan T2 = T1 e^(mu pi) with T1 = g (the free side) and T2 = 1/pi1 + g.
        let held = |mu: f64, pi2: f64| {
            Friction {
                pi1: 0.3,
                pi2,
                pi3: 1.0,
                pulled: 1.0,
                mu,
            }
            .holds()
        };
        let capstan = ((1.0 / 0.3 + 1.0f64).ln()) / PI;
        assert!(held(1.0001 * capstan, 1e-9) && !held(0.9999 * capstan, 1e-9));
        // The arc's weight helps hold it.
        assert!(held(0.98 * capstan, 0.1));
        assert!(
            Friction {
                pi1: 0.3,
                pi2: 0.1,
                pi3: 1.0,
                pulled: 1.0,
                mu: 0.6
            }
            .t_lo()
            .is_nan()
        );
    }

    #[test]
    fn the_pulled_end_goes_slack_at_t_compress() {
        for (pi2, pi3) in [(0.0928, 2.5), (0.5, 4.0), (2.0, 6.0)] {
            let e = Exact { pi2, pi3 };
            let t = e.t_compress();
            let l_end = 2.0 + PI * pi2;
            assert!(e.tension(l_end, t).abs() < 1e-12);
            assert!(e.tension(l_end, 0.99 * t) > 0.0);
        }
        // On the boundary both times agree; either side compresses first or does not.
        for pi2 in [0.02, 0.0928, 0.5, 2.0] {
            let g = Exact::compression_boundary(pi2);
            let on = Exact { pi2, pi3: g };
            assert!((on.t_compress() - on.t_lo()).abs() < 1e-12, "{pi2}");
            assert!(Exact { pi2, pi3: 1.01 * g }.compresses_before_lift_off());
            assert!(!Exact { pi2, pi3: 0.99 * g }.compresses_before_lift_off());
        }
        assert!((Exact::compression_boundary(0.0928) - 1.9285).abs() < 1e-3);
    }

    #[test]
    fn pressure_at_c_vanishes_at_lift_off() {
        for (pi2, pi3) in [(0.5 / PI, 0.0), (0.5, 1.0), (0.1, 2.5)] {
            let e = Exact { pi2, pi3 };
            let t = e.t_lo();
            assert!(e.pressure_min(t).abs() < 1e-12);
            assert!((e.pressure(e.s_c(t), t) - e.pressure_min(t)).abs() < 1e-12);
            assert!((e.s_c(t) - e.s_c_lo()).abs() < 1e-12);
        }
        assert!((Exact { pi2: 0.3, pi3: 0.0 }.t_lo() - (2.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert!((Exact { pi2: 0.3, pi3: 1.0 }.t_lo() - 1.0).abs() < 1e-15);
    }

    /// Cases of [`FallingMass`]: light and heavy chains, with and without gravity, the
    /// default and a longer pulled side.
    fn falling() -> impl Iterator<Item = FallingMass> {
        [
            (0.05, 0.1592, 1.0, 1.0),
            (0.3, 0.1592, 1.0, 1.0),
            (0.3, 0.5, 0.0, 1.0),
            (0.1, 0.0928, 2.5, 1.0),
            (0.2, 0.3, 1.0, 2.0),
            (1e-9, 0.2, 1.0, 1.0),
        ]
        .into_iter()
        .map(|(pi1, pi2, pi3, pulled)| FallingMass {
            pi1,
            pi2,
            pi3,
            pulled,
        })
    }

    #[test]
    fn without_the_mass_the_falling_mass_is_the_prescribed_drive() {
        for (pi2, pi3, pulled) in [(0.1592, 0.0, 1.0), (0.5, 1.0, 1.0), (0.1, 2.5, 1.5)] {
            let (e, m) = (
                Exact { pi2, pi3 },
                FallingMass {
                    pi1: 0.0,
                    pi2,
                    pi3,
                    pulled,
                },
            );
            assert!(
                (m.t_lo() - e.t_lo()).abs() < 4.0 * f64::EPSILON,
                "{pi2} {pi3}"
            );
            assert!((m.s_c_lo() - e.s_c_lo()).abs() < 1e-15);
            for t in [0.0, 0.3, 0.7] {
                assert_eq!(m.speed(t), e.speed(t));
                assert!((m.s_c(t) - e.s_c(t)).abs() < 1e-15);
                for phi in [0.0, 0.4, 2.0, PI] {
                    let s = e.s_c(t) + phi * pi2;
                    let d = m.pressure(s, t) - e.pressure(s, t);
                    assert!(
                        d.abs() < 1e-13 * e.pressure(s, t).abs().max(1.0),
                        "{phi}: {d}"
                    );
                }
                for s in [0.1, 0.9, 1.0 + pi2, 1.5 + PI * pi2] {
                    let d = m.tension(s, t) - e.tension(s, t);
                    assert!(d.abs() < 1e-14, "{s} {t}: {d}");
                }
            }
        }
        // A vanishing mass ratio tends to it smoothly.
        let m = FallingMass {
            pi1: 1e-9,
            pi2: 0.2,
            pi3: 1.0,
            pulled: 1.0,
        };
        assert!((m.t_lo() - 1.0).abs() < 1e-8);
    }

    #[test]
    fn the_falling_mass_solves_its_equation_of_motion() {
        // x'' = A + k^2 x from rest, by RK4 with 2^14 steps, against the closed form.
        for m in falling() {
            let (a, k) = m.a_k();
            let t_end = m.t_lo();
            let n = 1 << 14;
            let h = t_end / n as f64;
            let (mut x, mut v) = (0.0f64, 0.0f64);
            let f = |x: f64| a + k * k * x;
            for _ in 0..n {
                let (k1x, k1v) = (v, f(x));
                let (k2x, k2v) = (v + 0.5 * h * k1v, f(x + 0.5 * h * k1x));
                let (k3x, k3v) = (v + 0.5 * h * k2v, f(x + 0.5 * h * k2x));
                let (k4x, k4v) = (v + h * k3v, f(x + h * k3x));
                x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
                v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            }
            assert!((x - m.pulled_in(t_end)).abs() < 1e-12, "{m:?}: x");
            assert!((v - m.speed(t_end)).abs() < 1e-12, "{m:?}: v");
            // The derivatives agree with each other (central differences).
            let (t, dt) = (0.5 * t_end, 1e-5);
            let dx = (m.pulled_in(t + dt) - m.pulled_in(t - dt)) / (2.0 * dt);
            let dv = (m.speed(t + dt) - m.speed(t - dt)) / (2.0 * dt);
            assert!((dx - m.speed(t)).abs() < 1e-9 && (dv - m.acceleration(t)).abs() < 1e-9);
        }
    }

    #[test]
    fn the_chains_tension_at_the_pulled_end_is_what_accelerates_the_mass() {
        // Two routes to T_end: the chain's tension at s = L_end, and the mass's own
        // equation M x'' = M a - T_end, i.e. T_end = (1 - x'') / pi1.
        for m in falling() {
            for t in [0.0, 0.4 * m.t_lo(), m.t_lo()] {
                let chain = m.tension(m.l_end(), t);
                let mass = (1.0 - m.acceleration(t)) / m.pi1;
                assert!(
                    (chain - mass).abs() < 1e-6 * mass.abs().max(1.0),
                    "{m:?} {t}"
                );
            }
        }
    }

    #[test]
    fn the_falling_mass_lifts_off_where_the_pressure_at_c_vanishes() {
        for m in falling() {
            let t = m.t_lo();
            assert!(m.pressure_min(t).abs() < 1e-12, "{m:?}");
            assert!(m.pressure_min(0.999 * t) > 0.0 && m.pressure_min(1.001 * t) < 0.0);
            // The arc's pressure at C is the pressure at C, and the smallest on the arc.
            let tm = 0.5 * t;
            assert!((m.pressure(m.s_c(tm), tm) - m.pressure_min(tm)).abs() < 1e-12);
            for phi in [0.3, 1.5, 3.0] {
                assert!(m.pressure(m.s_c(tm) + phi * m.pi2, tm) > m.pressure_min(tm));
            }
            // Tension continuous across the arc's ends.
            let sc = m.s_c(0.5 * t);
            for s in [sc, sc + PI * m.pi2] {
                let jump = m.tension(s + 1e-9, 0.5 * t) - m.tension(s - 1e-9, 0.5 * t);
                assert!(jump.abs() < 1e-7);
            }
        }
        // Without gravity the closed form: t_LO = sqrt(2 (1 + pi1 L_end) / 3), s_C = 2/3.
        let m = FallingMass {
            pi1: 0.3,
            pi2: 0.5,
            pi3: 0.0,
            pulled: 1.0,
        };
        let closed = (2.0 * (1.0 + 0.3 * m.l_end()) / 3.0).sqrt();
        assert!((m.t_lo() - closed).abs() < 4.0 * f64::EPSILON * closed);
        assert!((m.s_c_lo() - 2.0 / 3.0).abs() < 1e-15);
    }

    #[test]
    fn tension_is_continuous_at_both_ends_of_the_arc() {
        let e = Exact { pi2: 0.4, pi3: 1.3 };
        let t = 0.5;
        let sc = e.s_c(t);
        for s in [sc, sc + PI * e.pi2] {
            let jump = e.tension(s + 1e-9, t) - e.tension(s - 1e-9, t);
            assert!(jump.abs() < 1e-7, "jump {jump} at s = {s}");
        }
    }
}
