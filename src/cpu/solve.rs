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
    /// Factorisation: eliminated super-diagonal blocks.
    c_prime: Vec<Mat2>,
    /// Factorisation: inverses of the eliminated pivot blocks.
    pivot_inv: Vec<Mat2>,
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
            pivot_inv: vec![Mat2::zeros(); n_rows],
        }
    }

    /// Number of block rows.
    pub fn n_rows(&self) -> usize {
        self.diag.len()
    }

    /// Solves the system in place: on success `rhs` holds the solution.
    ///
    /// `coupled[i] = false` may be given for a row whose first unknown is fixed by its own
    /// equation alone (row 0 of `diag[i]` is `[1, 0]`, row 0 of `lower[i]` and `upper[i]`
    /// zero) and appears in no other row (column 0 of `diag[i]`, `upper[i-1]` and `lower[i+1]`
    /// zero): an inactive contact. Such rows are eliminated with scalar work only, reading
    /// only `diag[i][(1,1)]`, `lower[i][(1,1)]` and row 1 of `upper[i]`; the result is the same
    /// as the general path's (see the test).
    pub fn solve(&mut self, coupled: &[bool]) -> Result<(), SingularBlock> {
        let n = self.n_rows();
        self.forward_sweep(coupled, 0..n)?;
        self.backward_sweep(coupled, 0..n);
        Ok(())
    }

    /// Solves for a new `rhs` with the factorisation of the last [`BlockTridiagonal::solve`]
    /// (the blocks must not have changed since): the chord iterations of a Newton solve.
    pub fn solve_again(&mut self, coupled: &[bool]) {
        let n = self.n_rows();
        self.forward_substitute(coupled, 0..n);
        self.backward_sweep(coupled, 0..n);
    }

    /// Forward elimination over `rows`: afterwards row `i` reads
    /// `u[i] + c_prime[i] u[i+1] = rhs[i]`. The first row of the range is treated as having
    /// no lower neighbour. `coupled` as in [`BlockTridiagonal::solve`].
    pub fn forward_sweep(
        &mut self,
        coupled: &[bool],
        rows: std::ops::Range<usize>,
    ) -> Result<(), SingularBlock> {
        let Self {
            lower,
            diag,
            upper,
            rhs,
            c_prime,
            pivot_inv,
        } = self;
        let first = rows.start;
        for i in rows {
            if !coupled[i] {
                // Pivot [[1, 0], [0, p]]: only the second unknown couples to the neighbours.
                let (mut p, mut r1) = (diag[i][(1, 1)], rhs[i].y);
                if i != first {
                    let l = lower[i][(1, 1)];
                    p -= l * c_prime[i - 1][(1, 1)];
                    r1 -= l * rhs[i - 1].y;
                }
                if p == 0.0 {
                    return Err(SingularBlock { row: i });
                }
                let inv_p = 1.0 / p;
                // Row 0 of c_prime is zero here; the backward sweep skips it for this row and
                // the next row reads only row 1 (column 0 of every lower block is zero).
                c_prime[i][(1, 0)] = upper[i][(1, 0)] * inv_p;
                c_prime[i][(1, 1)] = upper[i][(1, 1)] * inv_p;
                rhs[i].y = r1 * inv_p;
                pivot_inv[i][(1, 1)] = inv_p;
                continue;
            }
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
            pivot_inv[i] = inv;
        }
        Ok(())
    }

    /// The right-hand side part of [`BlockTridiagonal::forward_sweep`], with its stored
    /// pivot inverses.
    pub fn forward_substitute(&mut self, coupled: &[bool], rows: std::ops::Range<usize>) {
        let (lower, pivot_inv, rhs) = (&self.lower, &self.pivot_inv, &mut self.rhs);
        let first = rows.start;
        for i in rows {
            if !coupled[i] {
                let mut r1 = rhs[i].y;
                if i != first {
                    r1 -= lower[i][(1, 1)] * rhs[i - 1].y;
                }
                rhs[i].y = r1 * pivot_inv[i][(1, 1)];
                continue;
            }
            let r = if i == first {
                rhs[i]
            } else {
                rhs[i] - lower[i] * rhs[i - 1]
            };
            rhs[i] = pivot_inv[i] * r;
        }
    }

    /// Back substitution over `rows` after [`BlockTridiagonal::forward_sweep`]; the last row
    /// of the range is taken as having no upper neighbour.
    pub fn backward_sweep(&mut self, coupled: &[bool], rows: std::ops::Range<usize>) {
        let (c_prime, rhs) = (&self.c_prime, &mut self.rhs);
        let last = rows.end - 1;
        for i in rows.rev() {
            if i != last {
                let next = rhs[i + 1];
                if coupled[i] {
                    rhs[i] -= c_prime[i] * next;
                } else {
                    rhs[i].y -= c_prime[i][(1, 0)] * next.x + c_prime[i][(1, 1)] * next.y;
                }
            }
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
        sys.solve(&vec![true; n]).unwrap();
        for i in 0..n {
            let err = (sys.rhs[i] - exact[i]).norm();
            assert!(err <= SOLVE_RTOL, "row {i}: error {err:e}");
        }
    }

    #[test]
    fn decoupled_rows_give_the_general_solution() {
        // A chain-like system where every third row has a decoupled first unknown.
        let n = 90;
        let mut sys = BlockTridiagonal::new(n);
        let coupled: Vec<bool> = (0..n).map(|i| i % 3 == 0).collect();
        for i in 0..n {
            let k = i as f64;
            sys.diag[i] = Mat2::new(1.5 + 0.01 * k, 0.2, 0.3, -2.0 - 0.001 * k);
            sys.lower[i] = Mat2::new(0.0, -0.4, 0.0, 0.9);
            sys.upper[i] = Mat2::new(0.0, 0.0, 0.1, 1.1);
            sys.rhs[i] = Vec2::new((0.3 * k).sin(), (0.7 * k).cos());
        }
        for i in 0..n {
            if !coupled[i] {
                sys.diag[i] = Mat2::new(1.0, 0.0, 0.0, sys.diag[i][(1, 1)]);
                sys.lower[i][(0, 1)] = 0.0;
                if i > 0 {
                    sys.upper[i - 1][(1, 0)] = 0.0;
                }
            }
        }
        let mut general = sys.clone();
        let rhs = sys.rhs.clone();
        general.solve(&vec![true; n]).unwrap();
        sys.solve(&coupled).unwrap();
        for i in 0..n {
            let d = (sys.rhs[i] - general.rhs[i]).norm();
            assert!(
                d <= SOLVE_RTOL * general.rhs[i].norm().max(1.0),
                "row {i}: {d:e}"
            );
        }
        // The stored factorisation solves the same right-hand side again.
        let first = sys.rhs.clone();
        sys.rhs.copy_from_slice(&rhs);
        sys.solve_again(&coupled);
        assert_eq!(sys.rhs, first);
    }

    #[test]
    fn reports_a_singular_pivot() {
        let mut sys = BlockTridiagonal::new(3);
        sys.diag[0] = Mat2::identity();
        sys.diag[1] = Mat2::zeros();
        sys.diag[2] = Mat2::identity();
        assert_eq!(sys.solve(&[true; 3]), Err(SingularBlock { row: 1 }));
    }
}
