//! Bending stiffness (`chain.bending`, `B / (rho a L^3)`): the discrete-elastic-rod energy on
//! the chain's turning angles and its forces. Twin of `bending_force` and `bending_energy` in
//! kernels/step.wgsl.
//!
//! Node `i` in `1..n` (`n` the pulled end) joins segments `a = x_i - x_{i-1}` and
//! `b = x_{i+1} - x_i` and turns by the angle `theta_i` the snap diagnostics read
//! (`kappa_i = theta_i / ds`). Its discrete curvature is the discrete-elastic-rod one,
//! `kappa_i ds = 2 tan(theta_i / 2)`, written without a transcendental as
//!
//! ```text
//! k_i = 2 (a x b) / (ds^2 + a . b)        (= 2 tan(theta_i / 2) where |a| = |b| = ds)
//! E   = sum_i B / (2 ds) k_i^2            (-> B/2 int kappa^2 ds as ds -> 0)
//! ```
//!
//! (the segments are `ds` long to the constraint's round-off, so `ds^2` stands for `|a| |b|`;
//! with it `E` is a function of `a x b` and `a . b` alone and its gradient is exact and
//! rational). The free end and the pulled end carry no angle: both are hinges, free of moment.
//! The forces are `F = -grad E` on every node, the pulled end's included (its work enters the
//! energy ledger; a falling mass feels it).
//!
//! The stiffest mode of the linearised operator, `ds y'' = -(B / ds^3) D^T D y` with `D` the
//! second difference (`|D^T D| <= 16`, the half mass of the free end included), has
//! `omega_max^2 <= 16 B / ds^4`, next to the tension's `4 T / ds^2`. Away from straight the
//! stiffness of an angle grows: `d^2 E_i / d theta_i^2 = (B / ds) (1 + k^2/4) (1 + 3 k^2/4)`
//! ([`stiffening`], 2.7 at `theta = 1.05`). The step rule's wave speed is
//! `sqrt(T + 4 B S / ds^2)` with `S` the largest stiffening of the state
//! ([`wave_speed_squared`]).

use crate::math::Vec2;

/// `a x b`, the 2-D cross product.
#[inline]
fn cross(a: Vec2, b: Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// The squared wave speed of the step rule (units of `a L`): the tension `t_max` (units of
/// `rho a L`) plus the bending term `4 B S / ds^2`, `S` the largest [`stiffening`] of the
/// state's angles, so that `cfl ds / sqrt(..)` bounds `h omega_max` by `2 cfl` for both waves
/// together (module docs). With `bending = 0` it is `t_max` exactly.
#[inline]
pub fn wave_speed_squared(t_max: f64, bending: f64, ds: f64, stiffening: f64) -> f64 {
    if bending > 0.0 {
        t_max + 4.0 * bending * stiffening / (ds * ds)
    } else {
        t_max
    }
}

/// How much stiffer an angle of curvature `k = 2 tan(theta / 2)` is than a straight one:
/// `(d^2 E / d theta^2) / (B / ds) = (1 + k^2/4) (1 + 3 k^2/4)` (with `dk/dtheta = 1 + k^2/4`).
/// Twin of `stiffening` in kernels/step.wgsl.
#[inline]
pub fn stiffening(k: f64) -> f64 {
    let k2 = k * k;
    (1.0 + 0.25 * k2) * (1.0 + 0.75 * k2)
}

/// The discrete curvature `k = 2 (a x b) / (ds^2 + a . b)` of the angle between segments `a`
/// and `b`, and its derivatives `dk/da`, `dk/db`. `None` where the chain folds back on itself
/// (`ds^2 + a . b <= 0`, an infinite energy).
#[inline]
fn angle_gradient(a: Vec2, b: Vec2, ds2: f64) -> Option<(f64, Vec2, Vec2)> {
    let den = ds2 + a.dot(&b);
    if den.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let inv = 2.0 / den;
    let k = cross(a, b) * inv;
    let half_k = 0.5 * k;
    // d(a x b)/da = (b.y, -b.x), d(a x b)/db = (-a.y, a.x); d(a . b)/da = b, /db = a.
    let dk_da = inv * (Vec2::new(b.y, -b.x) - half_k * b);
    let dk_db = inv * (Vec2::new(-a.y, a.x) - half_k * a);
    Some((k, dk_da, dk_db))
}

/// The bending forces `-grad E` (units of `rho a L`) of configuration `x` into `force` (one
/// per node, the pulled end's last), for stiffness `bending`, and the largest [`stiffening`]
/// of its angles (at least 1). `None` where the chain folds back at some node (the forces are
/// then left not finite). One pass over the angles, each adding to its three nodes.
pub fn bending_forces(x: &[Vec2], ds: f64, bending: f64, force: &mut [Vec2]) -> Option<f64> {
    let n = x.len() - 1;
    let force = &mut force[..n + 1];
    force.fill(Vec2::zeros());
    let ds2 = ds * ds;
    let c = bending / ds;
    let mut a = x[1] - x[0];
    let mut s_max = 1.0f64;
    for i in 1..n {
        let b = x[i + 1] - x[i];
        let Some((k, dk_da, dk_db)) = angle_gradient(a, b, ds2) else {
            force.fill(Vec2::new(f64::NAN, f64::NAN));
            return None;
        };
        s_max = s_max.max(stiffening(k));
        // dE/dk = (B / ds) k; a = x_i - x_{i-1}, b = x_{i+1} - x_i.
        let s = c * k;
        force[i - 1] += s * dk_da;
        force[i] -= s * (dk_da - dk_db);
        force[i + 1] -= s * dk_db;
        a = b;
    }
    Some(s_max)
}

/// The bending energy `E = sum_i B / (2 ds) k_i^2` of configuration `x` (units of
/// `rho a L^2`; infinite where the chain folds back).
pub fn bending_energy(x: &[Vec2], ds: f64, bending: f64) -> f64 {
    let n = x.len() - 1;
    let ds2 = ds * ds;
    let mut e = 0.0;
    for i in 1..n {
        let (a, b) = (x[i] - x[i - 1], x[i + 1] - x[i]);
        let den = ds2 + a.dot(&b);
        if den.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return f64::INFINITY;
        }
        let k = 2.0 * cross(a, b) / den;
        e += k * k;
    }
    0.5 * bending / ds * e
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chain of `n` segments of length `ds` turning by the angles `theta(i)`.
    fn chain(n: usize, ds: f64, theta: impl Fn(usize) -> f64) -> Vec<Vec2> {
        let mut x = vec![Vec2::new(0.3, -0.2)];
        let mut phi = 0.4;
        for i in 0..n {
            if i > 0 {
                phi += theta(i);
            }
            x.push(x[i] + ds * Vec2::new(phi.cos(), phi.sin()));
        }
        x
    }

    #[test]
    fn the_curvature_is_twice_the_tangent_of_half_the_turning_angle() {
        let ds = 0.01;
        for theta in [1e-3, 0.3, -1.1, 2.5] {
            let x = chain(2, ds, |_| theta);
            let e = bending_energy(&x, ds, 1.0);
            let k = 2.0 * (0.5 * theta).tan();
            assert!(
                (e - 0.5 / ds * k * k).abs() <= 1e-12 * e,
                "theta {theta}: {e}"
            );
        }
    }

    #[test]
    fn the_forces_are_minus_the_gradient_of_the_energy() {
        // Central differences of E against the forces, node by node and coordinate by
        // coordinate, on a chain whose segments are not exactly ds (the energy's gradient is
        // exact for any segments).
        let (ds, b) = (0.05, 0.7);
        let mut x = chain(9, ds, |i| 0.3 * (i as f64).sin());
        x[4] += Vec2::new(1e-3, -2e-3);
        let mut f = vec![Vec2::zeros(); x.len()];
        assert!(bending_forces(&x, ds, b, &mut f).is_some());
        let step = 1e-6;
        let scale = f.iter().map(|v| v.norm()).fold(0.0, f64::max);
        for j in 0..x.len() {
            for c in 0..2 {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[j][c] += step;
                xm[j][c] -= step;
                let g = (bending_energy(&xp, ds, b) - bending_energy(&xm, ds, b)) / (2.0 * step);
                assert!(
                    (f[j][c] + g).abs() <= 1e-6 * scale,
                    "node {j}, coordinate {c}: force {} against -dE/dx {}",
                    f[j][c],
                    -g
                );
            }
        }
        // Internal forces: no net force and no net torque.
        let net: Vec2 = f.iter().sum();
        let torque: f64 = x.iter().zip(&f).map(|(p, q)| cross(*p, *q)).sum();
        assert!(net.norm() <= 1e-12 * scale && torque.abs() <= 1e-12 * scale);
    }

    #[test]
    fn a_straight_chain_has_no_bending_force_and_a_folded_one_is_refused() {
        let ds = 0.1;
        let x = chain(5, ds, |_| 0.0);
        let mut f = vec![Vec2::new(1.0, 1.0); x.len()];
        assert_eq!(bending_forces(&x, ds, 1.0, &mut f), Some(1.0));
        // Round-off of the coordinates (1e-17) over ds^3 (the force's scale B / ds^3 = 1e3).
        assert!(f.iter().all(|v| v.norm() < 1e-11), "{f:?}");
        // Segments 0 and 1 exactly opposite: ds^2 + a . b = 0.
        let folded = vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(ds, 0.0),
            Vec2::new(0.0, 0.0),
            Vec2::new(0.0, ds),
        ];
        assert!(bending_forces(&folded, ds, 1.0, &mut f).is_none());
        assert!(f[..folded.len()].iter().all(|v| v.x.is_nan()));
        assert_eq!(bending_energy(&folded, ds, 1.0), f64::INFINITY);
        assert_eq!(wave_speed_squared(2.5, 0.0, ds, 3.0), 2.5);
        assert!((wave_speed_squared(2.5, 1e-3, ds, 2.0) - 3.3).abs() < 1e-14);
    }

    #[test]
    fn the_stiffening_is_the_angle_energys_second_derivative() {
        // d^2/dtheta^2 of k^2 / 2 with k = 2 tan(theta / 2), by central differences.
        let e = |t: f64| 0.5 * (2.0 * (0.5 * t).tan()).powi(2);
        for theta in [0.0, 0.3, 1.05, -2.0] {
            let h = 1e-4;
            let d2 = (e(theta + h) - 2.0 * e(theta) + e(theta - h)) / (h * h);
            let s = stiffening(2.0 * (0.5 * theta).tan());
            assert!((d2 - s).abs() < 1e-6 * s, "theta {theta}: {d2} against {s}");
        }
        // The largest of a chain's angles.
        let ds = 0.1;
        let x = chain(4, ds, |i| if i == 2 { 1.05 } else { 0.1 });
        let mut f = vec![Vec2::zeros(); x.len()];
        let s = bending_forces(&x, ds, 1.0, &mut f).unwrap();
        assert!((s - stiffening(2.0 * 0.525f64.tan())).abs() < 1e-12);
    }
}
