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

#[cfg(test)]
mod tests {
    use super::*;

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
