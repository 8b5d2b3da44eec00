//! The small linear algebra every part of the engine shares: 2-vectors and 2×2 blocks (node
//! positions, velocities, the blocks of the constraint solve), and the one least-squares
//! routine of the fits.
//!
//! [`lsq_solve`] is written operation for operation as `lsq_solve` in kernels/common.wgsl,
//! which both kernels call: the CPU fits and the device fits take the same steps, so they
//! agree by construction (up to the order in which the device sums the normal equations).

use nalgebra::{Matrix2, Vector2};

/// A 2×2 block (f64).
pub type Mat2 = Matrix2<f64>;
/// A 2-vector (f64): a node position or velocity, or the multipliers of one block row.
pub type Vec2 = Vector2<f64>;

/// Most unknowns of a least-squares fit ([`NormalEquations`]).
pub const LSQ_MAX_UNKNOWNS: usize = 4;
/// Index of the right-hand side in the packed normal equations (after the 10 entries of the
/// upper triangle of a 4×4 matrix).
pub const LSQ_RHS_AT: usize = 10;

/// The normal equations `A^T A c = A^T b` of a least-squares fit with `m <= 4` unknowns,
/// packed as kernels/common.wgsl packs them: the upper triangle of `A^T A` row by row
/// (`m (m + 1) / 2` entries), then `A^T b` from index [`LSQ_RHS_AT`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalEquations {
    /// Unknowns.
    pub m: usize,
    /// Packed entries.
    pub packed: [f64; LSQ_RHS_AT + LSQ_MAX_UNKNOWNS],
}

impl NormalEquations {
    /// Empty normal equations of `m` unknowns (`1 <= m <= 4`).
    pub fn new(m: usize) -> Self {
        assert!((1..=LSQ_MAX_UNKNOWNS).contains(&m), "1 to 4 unknowns");
        Self {
            m,
            packed: [0.0; LSQ_RHS_AT + LSQ_MAX_UNKNOWNS],
        }
    }

    /// Adds the observation `y` with basis values `row` (`m` of them).
    pub fn add(&mut self, row: &[f64], y: f64) {
        match self.m {
            1 => self.add_fixed::<1>(row[..1].try_into().unwrap(), y),
            2 => self.add_fixed::<2>(row[..2].try_into().unwrap(), y),
            3 => self.add_fixed::<3>(row[..3].try_into().unwrap(), y),
            _ => self.add_fixed::<4>(row[..4].try_into().unwrap(), y),
        }
    }

    /// [`Self::add`] for a basis of `M` values known at compile time: the same sums in the
    /// same order, unrolled, so that a fit's accumulators can stay in registers (the lift-off
    /// fit adds one row per node on the arc, every step).
    #[inline(always)]
    pub fn add_fixed<const M: usize>(&mut self, row: &[f64; M], y: f64) {
        debug_assert_eq!(self.m, M);
        let mut k = 0;
        for r in 0..M {
            for c in r..M {
                self.packed[k] += row[r] * row[c];
                k += 1;
            }
            self.packed[LSQ_RHS_AT + r] += row[r] * y;
        }
    }

    /// The coefficients, or `None` where the system is singular ([`lsq_solve`]).
    pub fn solve(&self) -> Option<[f64; LSQ_MAX_UNKNOWNS]> {
        let (x, singular) = lsq_solve(&self.packed, self.m);
        (!singular).then_some(x)
    }
}

/// Solves packed normal equations of `m <= 4` unknowns ([`NormalEquations`]) by Gaussian
/// elimination with partial pivoting on the augmented matrix, then back substitution. Returns
/// the solution and whether the system was singular (an exactly zero pivot, replaced by 1 so
/// that the arithmetic goes on: the solution is then not to be used). Twin of `lsq_solve` in
/// kernels/common.wgsl, step for step.
pub fn lsq_solve(
    packed: &[f64; LSQ_RHS_AT + LSQ_MAX_UNKNOWNS],
    m: usize,
) -> ([f64; LSQ_MAX_UNKNOWNS], bool) {
    const W: usize = LSQ_MAX_UNKNOWNS + 1;
    let mut a = [[0.0f64; W]; LSQ_MAX_UNKNOWNS];
    let mut k = 0;
    for r in 0..m {
        for c in r..m {
            a[r][c] = packed[k];
            a[c][r] = packed[k];
            k += 1;
        }
    }
    for r in 0..m {
        a[r][LSQ_MAX_UNKNOWNS] = packed[LSQ_RHS_AT + r];
    }
    let mut singular = false;
    for c in 0..m {
        let mut p = c;
        for r in c + 1..m {
            if a[r][c].abs() > a[p][c].abs() {
                p = r;
            }
        }
        if a[p][c] == 0.0 {
            singular = true;
            a[p][c] = 1.0;
        }
        if p != c {
            a.swap(p, c);
        }
        for r in c + 1..m {
            let f = a[r][c] / a[c][c];
            for j in c..W {
                a[r][j] -= f * a[c][j];
            }
        }
    }
    let mut x = [0.0f64; LSQ_MAX_UNKNOWNS];
    for r in (0..m).rev() {
        let mut s = a[r][LSQ_MAX_UNKNOWNS];
        for j in r + 1..m {
            s -= a[r][j] * x[j];
        }
        x[r] = s / a[r][r];
    }
    (x, singular)
}

/// Least-squares line `y = a + b x` through points, centred on their means for conditioning:
/// `(a, b)`, or `None` for fewer than two points or a degenerate `x`. Twin of `line_fit` in
/// kernels/snap_fit.wgsl (which takes the same centred sums).
pub fn line_fit(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let xm = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let ym = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for &(x, y) in pts {
        sxx += (x - xm) * (x - xm);
        sxy += (x - xm) * (y - ym);
    }
    if sxx.is_nan() || sxx <= 0.0 || !sxy.is_finite() {
        return None;
    }
    let b = sxy / sxx;
    Some((ym - b * xm, b))
}

/// The larger of the running maximum `m` and `x`, for the reductions of the hot loops: one
/// `maxsd`, where `f64::max`'s NaN rule compiles to a chain of four dependent instructions
/// that the loop carries from node to node (measured: the position pass's largest cost). With
/// `m` never NaN (the loops start it finite or infinite) the result is `f64::max`'s: a NaN `x`
/// is dropped, and the loops detect NaN separately.
#[inline(always)]
pub fn max_of(m: f64, x: f64) -> f64 {
    if x > m { x } else { m }
}

/// The smaller of the running minimum `m` and `x`: [`max_of`]'s twin.
#[inline(always)]
pub fn min_of(m: f64, x: f64) -> f64 {
    if x < m { x } else { m }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn least_squares_recovers_an_exact_cubic() {
        // y = 1 - 2 u + 0.5 u^2 + 3 u^3 sampled exactly: the fit returns its coefficients.
        let mut ne = NormalEquations::new(4);
        for k in 0..9 {
            let u = -1.0 + 0.25 * k as f64;
            let y = 1.0 - 2.0 * u + 0.5 * u * u + 3.0 * u * u * u;
            ne.add(&[1.0, u, u * u, u * u * u], y);
        }
        let c = ne.solve().expect("regular");
        for (got, want) in c.iter().zip([1.0, -2.0, 0.5, 3.0]) {
            assert!((got - want).abs() < 1e-13, "{c:?}");
        }
    }

    #[test]
    fn a_singular_system_is_reported() {
        // Two unknowns, every row the same: A^T A has rank 1.
        let mut ne = NormalEquations::new(2);
        for _ in 0..3 {
            ne.add(&[1.0, 1.0], 2.0);
        }
        assert_eq!(ne.solve(), None);
        assert_eq!(NormalEquations::new(3).solve(), None);
    }

    #[test]
    fn line_fit_is_exact_on_a_line() {
        let pts: Vec<(f64, f64)> = (0..10).map(|i| (i as f64, 2.0 - 0.5 * i as f64)).collect();
        let (a, b) = line_fit(&pts).unwrap();
        assert!((a - 2.0).abs() < 1e-14 && (b + 0.5).abs() < 1e-15);
        assert_eq!(line_fit(&pts[..1]), None);
        assert_eq!(line_fit(&[(1.0, 0.0), (1.0, 2.0)]), None);
    }

    /// `max_of` and `min_of` give `f64::max` and `f64::min` for every running value that is
    /// not NaN, NaN inputs included.
    #[test]
    fn fast_max_and_min_are_f64s_where_the_running_value_is_not_nan() {
        let vals = [
            0.5,
            -3.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            1e-300,
            7.25,
        ];
        for m in vals.into_iter().filter(|v| !v.is_nan()) {
            for x in vals {
                assert_eq!(max_of(m, x).to_bits(), m.max(x).to_bits(), "max {m} {x}");
                assert_eq!(min_of(m, x).to_bits(), m.min(x).to_bits(), "min {m} {x}");
            }
        }
    }
}
