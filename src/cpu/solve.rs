//! Block-tridiagonal solve with 2×2 blocks: the global constraint solve of every step.
//!
//! Block row `i` holds the two multipliers of dynamic node `i` in the order
//! `(contact mu_i, length lambda_i)` (see [`crate::cpu::step`]), so the constraint system
//! `lower[i] u[i-1] + diag[i] u[i] + upper[i] u[i+1] = rhs[i]` is block tridiagonal
//! (pentadiagonal once expanded).
//!
//! The solve is block Thomas (Gaussian elimination without pivoting, exact for the
//! diagonally dominant chain matrices): a forward sweep that eliminates `lower`, then a
//! backward sweep. It is written over a contiguous range of rows with all scratch passed in,
//! so that the partitioned form that the WGSL twin needs (each invocation eliminates its own
//! chunk of rows with this sweep, a small reduced system on the chunk boundaries is solved
//! in workgroup memory, then each chunk back-substitutes) reuses it chunk by chunk.

use nalgebra::{Matrix2, Vector2};

/// A 2×2 block (f64).
pub type Mat2 = Matrix2<f64>;
/// A 2-vector (f64): a node position or velocity, or the multipliers of one block row.
pub type Vec2 = Vector2<f64>;

/// The eliminated block had no inverse: the system is singular at `row`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingularBlock {
    /// Block row whose pivot block could not be inverted.
    pub row: usize,
}

/// Storage of one block-tridiagonal system and its elimination scratch, allocated once.
#[derive(Debug, Clone)]
pub struct BlockTridiagonal {
    /// Sub-diagonal blocks (`lower[0]` is unused).
    pub lower: Vec<Mat2>,
    /// Diagonal blocks.
    pub diag: Vec<Mat2>,
    /// Super-diagonal blocks (`upper[n - 1]` is unused).
    pub upper: Vec<Mat2>,
    /// Right-hand side on entry to [`BlockTridiagonal::solve`], the solution on exit.
    pub rhs: Vec<Vec2>,
    /// Scratch: eliminated super-diagonal blocks.
    c_prime: Vec<Mat2>,
}

impl BlockTridiagonal {
    /// A system of `n_rows` block rows, all blocks zero.
    pub fn new(n_rows: usize) -> Self {
        Self {
            lower: vec![Mat2::zeros(); n_rows],
            diag: vec![Mat2::zeros(); n_rows],
            upper: vec![Mat2::zeros(); n_rows],
            rhs: vec![Vec2::zeros(); n_rows],
            c_prime: vec![Mat2::zeros(); n_rows],
        }
    }

    /// Number of block rows.
    pub fn n_rows(&self) -> usize {
        self.diag.len()
    }

    /// Solves the system in place: on success `rhs` holds the solution.
    pub fn solve(&mut self) -> Result<(), SingularBlock> {
        let n = self.n_rows();
        forward_sweep(
            &self.lower,
            &self.diag,
            &self.upper,
            &mut self.rhs,
            &mut self.c_prime,
            0..n,
        )?;
        backward_sweep(&self.c_prime, &mut self.rhs, 0..n);
        Ok(())
    }
}

/// Forward elimination over `rows`: afterwards row `i` reads `u[i] + c_prime[i] u[i+1] = rhs[i]`.
/// The first row of the range is treated as having no lower neighbour.
pub fn forward_sweep(
    lower: &[Mat2],
    diag: &[Mat2],
    upper: &[Mat2],
    rhs: &mut [Vec2],
    c_prime: &mut [Mat2],
    rows: std::ops::Range<usize>,
) -> Result<(), SingularBlock> {
    let first = rows.start;
    for i in rows {
        let (pivot, r) = if i == first {
            (diag[i], rhs[i])
        } else {
            (
                diag[i] - lower[i] * c_prime[i - 1],
                rhs[i] - lower[i] * rhs[i - 1],
            )
        };
        let inv = pivot.try_inverse().ok_or(SingularBlock { row: i })?;
        c_prime[i] = inv * upper[i];
        rhs[i] = inv * r;
    }
    Ok(())
}

/// Back substitution over `rows` after [`forward_sweep`]; the last row of the range is
/// taken as having no upper neighbour.
pub fn backward_sweep(c_prime: &[Mat2], rhs: &mut [Vec2], rows: std::ops::Range<usize>) {
    let last = rows.end - 1;
    for i in rows.rev() {
        if i != last {
            let next = rhs[i + 1];
            rhs[i] -= c_prime[i] * next;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Round-off bound for a well-conditioned 2×2-block system of a few hundred rows.
    const SOLVE_RTOL: f64 = 1e-12;

    #[test]
    fn solves_a_random_diagonally_dominant_system() {
        let n = 300;
        let mut sys = BlockTridiagonal::new(n);
        // Deterministic pseudo-random entries (an LCG), diagonally dominant by construction.
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let mut exact = vec![Vec2::zeros(); n];
        for i in 0..n {
            sys.lower[i] = Mat2::new(rnd(), rnd(), rnd(), rnd());
            sys.upper[i] = Mat2::new(rnd(), rnd(), rnd(), rnd());
            sys.diag[i] = Mat2::new(4.0 + rnd(), rnd(), rnd(), 4.0 + rnd());
            exact[i] = Vec2::new(rnd(), rnd());
        }
        for i in 0..n {
            let mut r = sys.diag[i] * exact[i];
            if i > 0 {
                r += sys.lower[i] * exact[i - 1];
            }
            if i + 1 < n {
                r += sys.upper[i] * exact[i + 1];
            }
            sys.rhs[i] = r;
        }
        sys.solve().unwrap();
        for i in 0..n {
            let err = (sys.rhs[i] - exact[i]).norm();
            assert!(err <= SOLVE_RTOL, "row {i}: error {err:e}");
        }
    }

    #[test]
    fn reports_a_singular_pivot() {
        let mut sys = BlockTridiagonal::new(3);
        sys.diag[0] = Mat2::identity();
        sys.diag[1] = Mat2::zeros();
        sys.diag[2] = Mat2::identity();
        assert_eq!(sys.solve(), Err(SingularBlock { row: 1 }));
    }
}
