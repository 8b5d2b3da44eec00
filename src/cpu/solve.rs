//! Block-tridiagonal solve with 2×2 blocks: the global constraint solve of every step.
//!
//! Block row `i` holds the two multipliers of dynamic node `i` in the order
//! `(contact mu_i, length lambda_i)` (see [`crate::cpu::step`]), so the constraint system
//! `lower[i] u[i-1] + diag[i] u[i] + upper[i] u[i+1] = rhs[i]` is block tridiagonal
//! (pentadiagonal once expanded).
//!
//! Gaussian elimination without pivoting (the chain matrices are diagonally dominant), run
//! from both ends at once: a *top* front eliminates `lower` going down rows `0..m`, a
//! *bottom* front eliminates `upper` going up rows `m..n`, the two meet in one 4×4 (two
//! block rows) solve, and back substitution runs outwards from the middle. This is the
//! two-chunk case of the partitioned solve the WGSL twin splits across a workgroup (each
//! invocation eliminates its own chunk, a reduced system on the chunk boundaries is solved,
//! each chunk back-substitutes); on the CPU the two fronts are independent dependency
//! chains that the processor overlaps, which halves the latency of the sweep.
//!
//! Rows whose contact is inactive (`coupled[i] = false`) are eliminated with scalar work.

use crate::math::{Mat2, Vec2};

/// The eliminated block had no inverse: the system is singular at `row`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingularBlock {
    /// Block row whose pivot block could not be inverted.
    pub row: usize,
}

/// Storage of one block-tridiagonal system and its factorisation, allocated once.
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
    /// Factorisation: eliminated off-diagonal blocks (`upper` in the top rows, `lower` in
    /// the bottom rows).
    fac: Vec<Mat2>,
    /// Factorisation: inverses of the eliminated pivot blocks.
    pivot_inv: Vec<Mat2>,
    /// Factorisation: inverse of the meeting block `I - fac[m-1] fac[m]`.
    meet_inv: Mat2,
}

impl BlockTridiagonal {
    /// A system of `n_rows` block rows, all blocks zero.
    pub fn new(n_rows: usize) -> Self {
        assert!(
            n_rows >= 2,
            "a block-tridiagonal system of at least two rows"
        );
        Self {
            lower: vec![Mat2::zeros(); n_rows],
            diag: vec![Mat2::zeros(); n_rows],
            upper: vec![Mat2::zeros(); n_rows],
            rhs: vec![Vec2::zeros(); n_rows],
            fac: vec![Mat2::zeros(); n_rows],
            pivot_inv: vec![Mat2::zeros(); n_rows],
            meet_inv: Mat2::zeros(),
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
    /// as the general path's (see the test). Column 0 of every `lower` block must be zero
    /// (no row couples to the first unknown of the row above), as it is for the chain.
    pub fn solve(&mut self, coupled: &[bool]) -> Result<(), SingularBlock> {
        let n = self.n_rows();
        let m = n / 2;
        let (lower, diag, upper) = (&self.lower[..n], &self.diag[..n], &self.upper[..n]);
        let (rhs, fac, pinv) = (
            &mut self.rhs[..n],
            &mut self.fac[..n],
            &mut self.pivot_inv[..n],
        );
        let coupled = &coupled[..n];
        // Both fronts in one loop: independent chains the processor overlaps. Each front
        // carries its last row's `(fac, rhs, scalar pivot)` in registers (the scalar pivot
        // and kept coupling of a decoupled row) rather than reading back what it just stored.
        let first_top = eliminate(
            diag[0],
            lower[0],
            upper[0],
            rhs[0],
            None,
            coupled[0],
            Front::Top,
        )
        .ok_or(SingularBlock { row: 0 })?;
        (fac[0], pinv[0], rhs[0]) = (first_top.0, first_top.1, first_top.2);
        let mut top = (first_top.0, first_top.2, first_top.3);
        let last = n - 1;
        let first_bottom = eliminate(
            diag[last],
            upper[last],
            lower[last],
            rhs[last],
            None,
            coupled[last],
            Front::Bottom,
        )
        .ok_or(SingularBlock { row: last })?;
        (fac[last], pinv[last], rhs[last]) = (first_bottom.0, first_bottom.1, first_bottom.2);
        let mut bottom = (first_bottom.0, first_bottom.2, first_bottom.3);
        for k in 1..n - m {
            if k < m {
                let i = k;
                let (f, p, r, sc) = eliminate(
                    diag[i],
                    lower[i],
                    upper[i],
                    rhs[i],
                    Some(top),
                    coupled[i],
                    Front::Top,
                )
                .ok_or(SingularBlock { row: i })?;
                (fac[i], pinv[i], rhs[i]) = (f, p, r);
                top = (f, r, sc);
            }
            let j = n - 1 - k;
            let (f, p, r, sc) = eliminate(
                diag[j],
                upper[j],
                lower[j],
                rhs[j],
                Some(bottom),
                coupled[j],
                Front::Bottom,
            )
            .ok_or(SingularBlock { row: j })?;
            (fac[j], pinv[j], rhs[j]) = (f, p, r);
            bottom = (f, r, sc);
        }
        // Meeting: u_a + F_a u_b = d_a (top), u_b + F_b u_a = g_b (bottom).
        let (a, b) = (m - 1, m);
        self.meet_inv = (Mat2::identity() - fac[a] * fac[b])
            .try_inverse()
            .ok_or(SingularBlock { row: a })?;
        meet_and_back_substitute(rhs, fac, self.meet_inv, m);
        Ok(())
    }

    /// Solves for a new `rhs` with the factorisation of the last [`BlockTridiagonal::solve`]
    /// (the blocks must not have changed since): the chord iterations of a Newton solve.
    pub fn solve_again(&mut self, coupled: &[bool]) {
        let n = self.n_rows();
        let m = n / 2;
        let (lower, upper) = (&self.lower[..n], &self.upper[..n]);
        let (rhs, fac, pinv) = (&mut self.rhs[..n], &self.fac[..n], &self.pivot_inv[..n]);
        let coupled = &coupled[..n];
        // Each front carries its last solved row in a register, as in `solve`.
        let last = n - 1;
        let mut top = apply_pivot_inv(pinv[0], rhs[0], coupled[0]);
        rhs[0] = top;
        let mut bottom = apply_pivot_inv(pinv[last], rhs[last], coupled[last]);
        rhs[last] = bottom;
        for k in 1..n - m {
            if k < m {
                let i = k;
                let r = subtract_coupling(rhs[i], lower[i], top, coupled[i], Front::Top);
                top = apply_pivot_inv(pinv[i], r, coupled[i]);
                rhs[i] = top;
            }
            let j = n - 1 - k;
            let r = subtract_coupling(rhs[j], upper[j], bottom, coupled[j], Front::Bottom);
            bottom = apply_pivot_inv(pinv[j], r, coupled[j]);
            rhs[j] = bottom;
        }
        meet_and_back_substitute(rhs, fac, self.meet_inv, m);
    }
}

/// Which way an elimination front runs.
#[derive(Clone, Copy, PartialEq)]
enum Front {
    /// Down from row 0: eliminates `lower`, keeps `upper`.
    Top,
    /// Up from row n-1: eliminates `upper`, keeps `lower`.
    Bottom,
}

/// `r - coupling * neighbour`, the right-hand side of one row once its already eliminated
/// neighbour is taken out. For a decoupled row only the second component couples: to both
/// components of the row below (`upper`, bottom front) or to the second of the row above
/// (`lower`, top front; column 0 of `lower` is zero).
#[inline(always)]
fn subtract_coupling(
    r: Vec2,
    coupling: Mat2,
    neighbour: Vec2,
    coupled: bool,
    front: Front,
) -> Vec2 {
    if coupled {
        r - coupling * neighbour
    } else {
        let c = match front {
            Front::Top => coupling[(1, 1)] * neighbour.y,
            Front::Bottom => coupling[(1, 0)] * neighbour.x + coupling[(1, 1)] * neighbour.y,
        };
        Vec2::new(r.x, r.y - c)
    }
}

#[inline(always)]
fn apply_pivot_inv(pinv: Mat2, r: Vec2, coupled: bool) -> Vec2 {
    if coupled {
        pinv * r
    } else {
        Vec2::new(r.x, pinv[(1, 1)] * r.y)
    }
}

/// What a decoupled row hands its next row: its pivot `p` and the `(1,1)` entry of its kept
/// coupling, so that the next pivot is `d - drop11 keep11 / p`: one division on the
/// dependency chain from pivot to pivot instead of a division and two products.
type ScalarPivot = Option<(f64, f64)>;

/// Eliminates one row. `keep` is the off-diagonal block toward the rows not yet eliminated,
/// `drop` the one toward the eliminated neighbour, whose `(fac, rhs, scalar pivot)` is
/// `neighbour`. Returns `(fac, pivot inverse, eliminated rhs, scalar pivot)`, or `None` for
/// a singular pivot.
#[inline(always)]
fn eliminate(
    diag: Mat2,
    drop: Mat2,
    keep: Mat2,
    rhs: Vec2,
    neighbour: Option<(Mat2, Vec2, ScalarPivot)>,
    coupled: bool,
    front: Front,
) -> Option<(Mat2, Mat2, Vec2, ScalarPivot)> {
    if !coupled {
        // Pivot [[1, 0], [0, p]]: only the second unknown couples to the neighbours.
        let (mut p, mut r) = (diag[(1, 1)], rhs);
        if let Some((f, g, scalar)) = neighbour {
            // drop * f: row 1 of drop times column 1 of f (column 0 of f is zero for the
            // top front, whose drop is `lower`; for the bottom front drop is `upper`).
            p -= match scalar {
                Some((p_nb, keep11_nb)) => drop[(1, 1)] * keep11_nb / p_nb,
                None => drop[(1, 0)] * f[(0, 1)] + drop[(1, 1)] * f[(1, 1)],
            };
            r = subtract_coupling(rhs, drop, g, false, front);
        }
        if p == 0.0 {
            return None;
        }
        let inv_p = 1.0 / p;
        // keep's row 0 is zero for a decoupled row.
        let f = Mat2::new(0.0, 0.0, keep[(1, 0)] * inv_p, keep[(1, 1)] * inv_p);
        return Some((
            f,
            Mat2::new(1.0, 0.0, 0.0, inv_p),
            Vec2::new(r.x, r.y * inv_p),
            Some((p, keep[(1, 1)])),
        ));
    }
    let (pivot, r) = match neighbour {
        Some((f, g, _)) => (diag - drop * f, rhs - drop * g),
        None => (diag, rhs),
    };
    let inv = pivot.try_inverse()?;
    Some((inv * keep, inv, inv * r, None))
}

/// Solves the meeting rows `m-1`, `m` and substitutes outwards from them.
#[inline(always)]
fn meet_and_back_substitute(rhs: &mut [Vec2], fac: &[Mat2], meet_inv: Mat2, m: usize) {
    let n = rhs.len();
    let (a, b) = (m - 1, m);
    let ua = meet_inv * (rhs[a] - fac[a] * rhs[b]);
    let ub = rhs[b] - fac[b] * ua;
    (rhs[a], rhs[b]) = (ua, ub);
    // Each side carries the row it just solved in a register.
    let (mut next, mut prev) = (ua, ub);
    for k in 1..n - m {
        if k <= a {
            let i = a - k;
            next = rhs[i] - fac[i] * next;
            rhs[i] = next;
        }
        let j = b + k;
        prev = rhs[j] - fac[j] * prev;
        rhs[j] = prev;
    }
}

/// A deterministic pseudo-random source (an LCG) of values in `[-0.5, 0.5)`, for the
/// solve's tests and benchmark.
pub fn lcg(mut seed: u64) -> impl FnMut() -> f64 {
    move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    }
}

/// A system of `n_rows` rows with entries from `rnd`, diagonally dominant by construction
/// (diagonal entries near 4, others below 0.5), and a right-hand side from `rnd`.
pub fn random_dominant(n_rows: usize, rnd: &mut impl FnMut() -> f64) -> BlockTridiagonal {
    let mut sys = BlockTridiagonal::new(n_rows);
    for i in 0..n_rows {
        sys.lower[i] = Mat2::new(rnd(), rnd(), rnd(), rnd());
        sys.upper[i] = Mat2::new(rnd(), rnd(), rnd(), rnd());
        sys.diag[i] = Mat2::new(4.0 + rnd(), rnd(), rnd(), 4.0 + rnd());
        sys.rhs[i] = Vec2::new(rnd(), rnd());
    }
    sys
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Round-off bound for a well-conditioned 2×2-block system of a few hundred rows.
    const SOLVE_RTOL: f64 = 1e-12;

    #[test]
    fn solves_a_random_diagonally_dominant_system() {
        let n = 300;
        let mut rnd = lcg(12345);
        let mut sys = random_dominant(n, &mut rnd);
        let exact: Vec<Vec2> = (0..n).map(|_| Vec2::new(rnd(), rnd())).collect();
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
