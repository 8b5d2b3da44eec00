//! The block-tridiagonal solve of [`crate::cpu::solve`] for `LANES` independent systems at
//! once, one per SIMD lane: the first piece of runs stepped side by side (issue 16).
//!
//! One run's elimination is a serial chain from row to row (docs/benchmarks.md, "Where the
//! time goes"); `LANES` systems of the same size step through their rows together, so that
//! the processor works on `LANES` independent chains and the compiler vectorises each
//! operation across them. Each entry is stored as `[f64; LANES]` (structure of arrays over the
//! lanes), the order of operations is that of `BlockTridiagonal::solve` on its general path
//! (every row coupled), two fronts meeting in the middle, so each lane's solution is that
//! solve's bit for bit (tested). A singular pivot in one lane is reported for that lane; the
//! other lanes' solutions stay valid.

/// Lanes per system batch: eight `f64`, one AVX-512 register or two AVX2 or four SSE2 ones.
pub const LANES: usize = 8;

/// One value per lane.
pub type Lane = [f64; LANES];
/// A 2x2 block per lane, entries `[a00, a01, a10, a11]`.
pub type LaneMat = [Lane; 4];
/// A 2-vector per lane.
pub type LaneVec = [Lane; 2];

/// `LANES` block-tridiagonal systems of `n_rows` rows, with storage for their factorisation.
#[derive(Debug, Clone)]
pub struct LaneSystem {
    /// Sub-diagonal blocks (`lower[0]` unused).
    pub lower: Vec<LaneMat>,
    /// Diagonal blocks.
    pub diag: Vec<LaneMat>,
    /// Super-diagonal blocks (`upper[n - 1]` unused).
    pub upper: Vec<LaneMat>,
    /// Right-hand sides on entry to [`LaneSystem::solve`], the solutions on exit.
    pub rhs: Vec<LaneVec>,
    fac: Vec<LaneMat>,
}

/// `a b` for 2x2 blocks, lane by lane (plain loops over the lanes, which the compiler
/// vectorises).
#[inline(always)]
fn mat_mul(a: &LaneMat, b: &LaneMat) -> LaneMat {
    let mut o = [[0.0; LANES]; 4];
    for l in 0..LANES {
        o[0][l] = a[0][l] * b[0][l] + a[1][l] * b[2][l];
        o[1][l] = a[0][l] * b[1][l] + a[1][l] * b[3][l];
        o[2][l] = a[2][l] * b[0][l] + a[3][l] * b[2][l];
        o[3][l] = a[2][l] * b[1][l] + a[3][l] * b[3][l];
    }
    o
}

/// `a v`, lane by lane.
#[inline(always)]
fn mat_vec(a: &LaneMat, v: &LaneVec) -> LaneVec {
    let mut o = [[0.0; LANES]; 2];
    for l in 0..LANES {
        o[0][l] = a[0][l] * v[0][l] + a[1][l] * v[1][l];
        o[1][l] = a[2][l] * v[0][l] + a[3][l] * v[1][l];
    }
    o
}

#[inline(always)]
fn mat_sub(a: &LaneMat, b: &LaneMat) -> LaneMat {
    let mut o = [[0.0; LANES]; 4];
    for k in 0..4 {
        for l in 0..LANES {
            o[k][l] = a[k][l] - b[k][l];
        }
    }
    o
}

#[inline(always)]
fn vec_sub(a: &LaneVec, b: &LaneVec) -> LaneVec {
    let mut o = [[0.0; LANES]; 2];
    for k in 0..2 {
        for l in 0..LANES {
            o[k][l] = a[k][l] - b[k][l];
        }
    }
    o
}

/// The inverse of each lane's 2x2 block as nalgebra computes it (determinant, then each
/// entry divided by it), and whether any lane's determinant is zero.
#[inline(always)]
fn inverse(m: &LaneMat) -> (LaneMat, bool) {
    let mut det = [0.0; LANES];
    let mut any_zero = false;
    for l in 0..LANES {
        det[l] = m[0][l] * m[3][l] - m[2][l] * m[1][l];
        any_zero |= det[l] == 0.0;
    }
    let mut o = [[0.0; LANES]; 4];
    for l in 0..LANES {
        o[0][l] = m[3][l] / det[l];
        o[1][l] = -m[1][l] / det[l];
        o[2][l] = -m[2][l] / det[l];
        o[3][l] = m[0][l] / det[l];
    }
    (o, any_zero)
}

/// Books `row` as the first failure of each lane whose block `m` is singular (the slow path
/// of a zero determinant).
#[cold]
fn note_singular(m: &LaneMat, row: usize, failed: &mut [Option<usize>; LANES]) {
    for l in 0..LANES {
        if m[0][l] * m[3][l] - m[2][l] * m[1][l] == 0.0 && failed[l].is_none() {
            failed[l] = Some(row);
        }
    }
}

impl LaneSystem {
    /// `LANES` systems of `n_rows` block rows, all blocks zero.
    pub fn new(n_rows: usize) -> Self {
        assert!(
            n_rows >= 2,
            "block-tridiagonal systems of at least two rows"
        );
        let zm = [[0.0; LANES]; 4];
        Self {
            lower: vec![zm; n_rows],
            diag: vec![zm; n_rows],
            upper: vec![zm; n_rows],
            rhs: vec![[[0.0; LANES]; 2]; n_rows],
            fac: vec![zm; n_rows],
        }
    }

    /// Number of block rows.
    pub fn n_rows(&self) -> usize {
        self.diag.len()
    }

    /// Sets lane `l` to the blocks and right-hand side of `sys` (of as many rows).
    pub fn set_lane(&mut self, l: usize, sys: &crate::cpu::solve::BlockTridiagonal) {
        assert_eq!(sys.n_rows(), self.n_rows(), "systems of one size");
        for i in 0..self.n_rows() {
            for (k, (r, c)) in [(0, 0), (0, 1), (1, 0), (1, 1)].into_iter().enumerate() {
                self.lower[i][k][l] = sys.lower[i][(r, c)];
                self.diag[i][k][l] = sys.diag[i][(r, c)];
                self.upper[i][k][l] = sys.upper[i][(r, c)];
            }
            self.rhs[i][0][l] = sys.rhs[i].x;
            self.rhs[i][1][l] = sys.rhs[i].y;
        }
    }

    /// Solves the `LANES` systems in place. Returns, per lane, the first row whose pivot was
    /// singular (that lane's `rhs` is then not a solution), or `None`.
    ///
    /// Eight lanes of `f64` need the wide registers: with only SSE2's sixteen 2-lane registers
    /// (the baseline x86-64 build) each 2x2 block takes sixteen of them and the loop spills.
    /// The solve is therefore compiled a second time for AVX-512 and chosen at run time where
    /// the processor has it (the same IEEE operations in the same order: the same results).
    pub fn solve(&mut self) -> [Option<usize>; LANES] {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the processor has AVX-512F (checked above).
                return unsafe { self.solve_avx512() };
            }
        }
        self.solve_portable()
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn solve_avx512(&mut self) -> [Option<usize>; LANES] {
        self.solve_portable()
    }

    #[inline(always)]
    fn solve_portable(&mut self) -> [Option<usize>; LANES] {
        let n = self.n_rows();
        let m = n / 2;
        let (lower, diag, upper) = (&self.lower[..n], &self.diag[..n], &self.upper[..n]);
        let (rhs, fac) = (&mut self.rhs[..n], &mut self.fac[..n]);
        let mut failed = [None; LANES];
        // The inverse of a pivot block, its row booked where a lane's is singular.
        let mut inv_at = |m: &LaneMat, row: usize| {
            let (inv, any_zero) = inverse(m);
            if any_zero {
                note_singular(m, row, &mut failed);
            }
            inv
        };
        // Row 0 and row n-1 have no eliminated neighbour. The two fronts are those of
        // `BlockTridiagonal::solve`, with the same operations row by row; the lanes give the
        // parallelism, so here they run one after the other (interleaved, their live blocks
        // would not fit the registers).
        let inv = inv_at(&diag[0], 0);
        let mut top = (mat_mul(&inv, &upper[0]), mat_vec(&inv, &rhs[0]));
        (fac[0], rhs[0]) = top;
        for i in 1..m {
            let pivot = mat_sub(&diag[i], &mat_mul(&lower[i], &top.0));
            let r = vec_sub(&rhs[i], &mat_vec(&lower[i], &top.1));
            let inv = inv_at(&pivot, i);
            top = (mat_mul(&inv, &upper[i]), mat_vec(&inv, &r));
            (fac[i], rhs[i]) = top;
        }
        let last = n - 1;
        let inv = inv_at(&diag[last], last);
        let mut bottom = (mat_mul(&inv, &lower[last]), mat_vec(&inv, &rhs[last]));
        (fac[last], rhs[last]) = bottom;
        for j in (m..last).rev() {
            let pivot = mat_sub(&diag[j], &mat_mul(&upper[j], &bottom.0));
            let r = vec_sub(&rhs[j], &mat_vec(&upper[j], &bottom.1));
            let inv = inv_at(&pivot, j);
            bottom = (mat_mul(&inv, &lower[j]), mat_vec(&inv, &r));
            (fac[j], rhs[j]) = bottom;
        }
        // Meeting: u_a + F_a u_b = d_a (top), u_b + F_b u_a = g_b (bottom).
        let (a, b) = (m - 1, m);
        let one = [1.0; LANES];
        let zero = [0.0; LANES];
        let meet = mat_sub(&[one, zero, zero, one], &mat_mul(&fac[a], &fac[b]));
        let meet_inv = inv_at(&meet, a);
        let ua = mat_vec(&meet_inv, &vec_sub(&rhs[a], &mat_vec(&fac[a], &rhs[b])));
        let ub = vec_sub(&rhs[b], &mat_vec(&fac[b], &ua));
        (rhs[a], rhs[b]) = (ua, ub);
        let mut next = ua;
        for i in (0..a).rev() {
            next = vec_sub(&rhs[i], &mat_vec(&fac[i], &next));
            rhs[i] = next;
        }
        let mut prev = ub;
        for j in b + 1..n {
            prev = vec_sub(&rhs[j], &mat_vec(&fac[j], &prev));
            rhs[j] = prev;
        }
        failed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::solve::{BlockTridiagonal, lcg, random_dominant};

    /// Eight different diagonally dominant systems solved side by side give, lane by lane,
    /// the scalar solve's solution bit for bit.
    #[test]
    fn each_lane_is_the_scalar_solve() {
        let n = 301;
        let mut rnd = lcg(99);
        let mut lanes = LaneSystem::new(n);
        let mut scalar: Vec<BlockTridiagonal> =
            (0..LANES).map(|_| random_dominant(n, &mut rnd)).collect();
        for (l, sys) in scalar.iter().enumerate() {
            lanes.set_lane(l, sys);
        }
        assert_eq!(lanes.solve(), [None; LANES]);
        for (l, sys) in scalar.iter_mut().enumerate() {
            sys.solve(&vec![true; n]).unwrap();
            for i in 0..n {
                assert_eq!(
                    [lanes.rhs[i][0][l], lanes.rhs[i][1][l]],
                    [sys.rhs[i].x, sys.rhs[i].y],
                    "lane {l} row {i}"
                );
            }
        }
    }

    /// A singular pivot in one lane is that lane's failure only.
    #[test]
    fn a_singular_lane_fails_alone() {
        let mut lanes = LaneSystem::new(3);
        for i in 0..3 {
            for l in 0..LANES {
                lanes.diag[i][0][l] = 2.0;
                lanes.diag[i][3][l] = 2.0;
                lanes.rhs[i][0][l] = 1.0;
            }
        }
        lanes.diag[1][0][3] = 0.0;
        lanes.diag[1][3][3] = 0.0;
        let failed = lanes.solve();
        for (l, f) in failed.iter().enumerate() {
            assert_eq!(*f, (l == 3).then_some(1), "lane {l}");
        }
        assert_eq!(lanes.rhs[0][0][0], 0.5);
    }
}
