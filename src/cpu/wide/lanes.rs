//! The block-tridiagonal solve of [`crate::cpu::solve`] for `LANES` independent systems at
//! once, one per SIMD lane: the first piece of runs stepped side by side (issue 16).
//!
//! One run's elimination is a serial chain from row to row (docs/benchmarks.md, "Where the
//! time goes"); `LANES` systems of the same size step through their rows together, so that
//! the processor works on `LANES` independent chains and the compiler vectorises each
//! operation across them. Each entry is stored as `[f64; LANES]` (structure of arrays over the
//! lanes). Each lane takes the path `BlockTridiagonal::solve` takes for it: its own decoupled
//! rows (inactive contacts, the scalar pivot chain), and either a new factorisation or the one
//! it kept (a Newton chord step, `solve_again`), in that solve's order of operations, two
//! fronts meeting in the middle; so each lane's solution is the scalar solve's bit for bit
//! (tested). The lanes compute both a row's paths and keep the one each lane asks for. A
//! singular pivot in one lane is reported for that lane; the other lanes' solutions stay
//! valid.

pub use super::LANES;

/// One value per lane.
pub type Lane = [f64; LANES];
/// A 2x2 block per lane, entries `[a00, a01, a10, a11]`.
pub type LaneMat = [Lane; 4];
/// A 2-vector per lane.
pub type LaneVec = [Lane; 2];
/// A flag per lane.
pub type Mask = [bool; LANES];
/// A flag per lane as a bit mask (all ones or all zeros), for selects.
type Bits = [u64; LANES];

lane_aligned! {
    /// A value on a register's boundary (32 bytes for four lanes, 64 for eight): one lane
    /// value is one register, and an unaligned register's load or store crosses a cache line
    /// every other time.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct Aligned<T>(pub T);
}

impl<T> std::ops::Deref for Aligned<T> {
    type Target = T;
    #[inline(always)]
    fn deref(&self) -> &T {
        &self.0
    }
}

impl<T> std::ops::DerefMut for Aligned<T> {
    #[inline(always)]
    fn deref_mut(&mut self) -> &mut T {
        &mut self.0
    }
}

/// `LANES` block-tridiagonal systems of `n_rows` rows, with storage for their factorisation.
#[derive(Debug, Clone)]
pub struct LaneSystem {
    /// Sub-diagonal blocks (`lower[0]` unused).
    pub lower: Vec<Aligned<LaneMat>>,
    /// Diagonal blocks.
    pub diag: Vec<Aligned<LaneMat>>,
    /// Super-diagonal blocks (`upper[n - 1]` unused).
    pub upper: Vec<Aligned<LaneMat>>,
    /// Right-hand sides on entry to [`LaneSystem::solve`], the solutions on exit.
    pub rhs: Vec<Aligned<LaneVec>>,
    /// Factorisation, as in `BlockTridiagonal`: the eliminated off-diagonal blocks, the
    /// pivot blocks' inverses and the meeting block's inverse.
    fac: Vec<Aligned<LaneMat>>,
    pivot_inv: Vec<Aligned<LaneMat>>,
    meet_inv: LaneMat,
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
/// entry divided by it), and the determinants (a lane's block is singular where it is zero).
#[inline(always)]
fn inverse(m: &LaneMat) -> (LaneMat, Lane) {
    let mut det = [0.0; LANES];
    for l in 0..LANES {
        det[l] = m[0][l] * m[3][l] - m[2][l] * m[1][l];
    }
    let mut o = [[0.0; LANES]; 4];
    for l in 0..LANES {
        o[0][l] = m[3][l] / det[l];
        o[1][l] = -m[1][l] / det[l];
        o[2][l] = -m[2][l] / det[l];
        o[3][l] = m[0][l] / det[l];
    }
    (o, det)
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
            lower: vec![Aligned(zm); n_rows],
            diag: vec![Aligned(zm); n_rows],
            upper: vec![Aligned(zm); n_rows],
            rhs: vec![Aligned([[0.0; LANES]; 2]); n_rows],
            fac: vec![Aligned(zm); n_rows],
            pivot_inv: vec![Aligned(zm); n_rows],
            meet_inv: zm,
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

    /// Solves the `LANES` systems in place, each lane on the path the scalar solve takes for
    /// it: `coupled[i][l]` is row `i`'s `coupled` flag in lane `l` (a decoupled row is
    /// eliminated with [`BlockTridiagonal::solve`]'s scalar work, reading only the entries it
    /// reads), and a lane outside `factor` solves its new right-hand side with the
    /// factorisation it kept from its last solve ([`BlockTridiagonal::solve_again`]: the
    /// Newton iterations' chord steps). Each lane's solution is that of the scalar solve of
    /// its system bit for bit (tested). Returns, per lane of `factor`, the first row whose
    /// pivot was singular (that lane's `rhs` is then not a solution), or `None`.
    ///
    /// `LANES` lanes of `f64` are one register of the width's instructions (AVX2 for four,
    /// AVX-512 for eight); the baseline x86-64 build has only SSE2's 2-lane registers (each
    /// value two or four of them: the loop spills). The solve is therefore compiled a second
    /// time for those instructions and chosen at run time where the processor has them (the
    /// same IEEE operations in the same order: the same results). A row that no lane
    /// couples takes the decoupled path alone, and a solve where no lane factorises only
    /// substitutes.
    ///
    /// [`BlockTridiagonal::solve`]: crate::cpu::solve::BlockTridiagonal::solve
    /// [`BlockTridiagonal::solve_again`]: crate::cpu::solve::BlockTridiagonal::solve_again
    pub fn solve(&mut self, coupled: &[Mask], factor: Mask) -> [Option<usize>; LANES] {
        #[cfg(target_arch = "x86_64")]
        {
            if super::isa() {
                // SAFETY: the processor has the lanes' instructions (checked above).
                return unsafe { self.solve_simd(coupled, factor) };
            }
        }
        self.solve_portable(coupled, factor)
    }

    lane_isa! {
        unsafe fn solve_simd(&mut self, coupled: &[Mask], factor: Mask) -> [Option<usize>; LANES] {
            self.solve_portable(coupled, factor)
        }
    }

    #[inline(always)]
    fn solve_portable(&mut self, coupled: &[Mask], factor: Mask) -> [Option<usize>; LANES] {
        let n = self.n_rows();
        let m = n / 2;
        let (lower, diag, upper) = (&self.lower[..n], &self.diag[..n], &self.upper[..n]);
        let (rhs, fac, pinv) = (
            &mut self.rhs[..n],
            &mut self.fac[..n],
            &mut self.pivot_inv[..n],
        );
        let coupled = &coupled[..n];
        let mut failed = [None; LANES];
        if !factor.iter().any(|&f| f) {
            // Every lane substitutes with its kept factorisation (the chord steps of Newton
            // and the lanes that have converged): no pivots to compute.
            // The two fronts in one loop, in `BlockTridiagonal::solve`'s order: independent
            // chains that the processor overlaps.
            let last = n - 1;
            let mut top = substitute_row(
                &lower[0],
                &pinv[0],
                &mut rhs[0],
                None,
                bits(coupled[0]),
                Front::Top,
            );
            let mut bottom = substitute_row(
                &upper[last],
                &pinv[last],
                &mut rhs[last],
                None,
                bits(coupled[last]),
                Front::Bottom,
            );
            for k in 1..n - m {
                if k < m {
                    top = substitute_row(
                        &lower[k],
                        &pinv[k],
                        &mut rhs[k],
                        Some(&top),
                        bits(coupled[k]),
                        Front::Top,
                    );
                }
                let j = last - k;
                bottom = substitute_row(
                    &upper[j],
                    &pinv[j],
                    &mut rhs[j],
                    Some(&bottom),
                    bits(coupled[j]),
                    Front::Bottom,
                );
            }
            self.meet_and_substitute_back(None);
            return failed;
        }
        let lanes = Factorising::of(factor);
        // Row 0 and row n-1 have no eliminated neighbour. The two fronts are those of
        // `BlockTridiagonal::solve`, with the same operations row by row; the lanes give the
        // parallelism, so here they run one after the other (interleaved, their live blocks
        // would not fit the registers).
        let mut top = eliminate(
            (&diag[0], &lower[0], &upper[0]),
            None,
            (&mut fac[0], &mut pinv[0], &mut rhs[0]),
            coupled[0],
            &lanes,
            Front::Top,
            0,
            &mut failed,
        );
        for i in 1..m {
            top = eliminate(
                (&diag[i], &lower[i], &upper[i]),
                Some(&top),
                (&mut fac[i], &mut pinv[i], &mut rhs[i]),
                coupled[i],
                &lanes,
                Front::Top,
                i,
                &mut failed,
            );
        }
        let last = n - 1;
        let mut bottom = eliminate(
            (&diag[last], &upper[last], &lower[last]),
            None,
            (&mut fac[last], &mut pinv[last], &mut rhs[last]),
            coupled[last],
            &lanes,
            Front::Bottom,
            last,
            &mut failed,
        );
        for j in (m..last).rev() {
            bottom = eliminate(
                (&diag[j], &upper[j], &lower[j]),
                Some(&bottom),
                (&mut fac[j], &mut pinv[j], &mut rhs[j]),
                coupled[j],
                &lanes,
                Front::Bottom,
                j,
                &mut failed,
            );
        }
        // Meeting: u_a + F_a u_b = d_a (top), u_b + F_b u_a = g_b (bottom).
        let (a, b) = (m - 1, m);
        let one = [1.0; LANES];
        let zero = [0.0; LANES];
        let meet = mat_sub(&[one, zero, zero, one], &mat_mul(&fac[a], &fac[b]));
        let (inv, det) = inverse(&meet);
        for l in 0..LANES {
            if factor[l] && det[l] == 0.0 && failed[l].is_none() {
                failed[l] = Some(a);
            }
        }
        self.meet_and_substitute_back(Some((&inv, factor)));
        failed
    }

    /// The meeting of the two fronts and the back substitution, with the meeting block's
    /// inverse `inv` for the lanes of `factor` (`None`: every lane keeps its own).
    #[inline(always)]
    fn meet_and_substitute_back(&mut self, new_meet: Option<(&LaneMat, Mask)>) {
        let n = self.n_rows();
        let m = n / 2;
        let (rhs, fac) = (&mut self.rhs[..n], &self.fac[..n]);
        let (a, b) = (m - 1, m);
        if let Some((inv, factor)) = new_meet {
            let fm = bits(factor);
            for k in 0..4 {
                self.meet_inv[k] = select(&fm, &inv[k], &self.meet_inv[k]);
            }
        }
        let ua = mat_vec(
            &self.meet_inv,
            &vec_sub(&rhs[a], &mat_vec(&fac[a], &rhs[b])),
        );
        let ub = vec_sub(&rhs[b], &mat_vec(&fac[b], &ua));
        (*rhs[a], *rhs[b]) = (ua, ub);
        // The two back substitutions, up from the meeting and down from it, are independent
        // chains: one loop, as in `meet_and_back_substitute` of cpu/solve.rs, so that the
        // processor overlaps them (each chain's operations are those of its own loop).
        let (mut next, mut prev) = (ua, ub);
        for k in 1..n - m {
            if k <= a {
                let i = a - k;
                next = vec_sub(&rhs[i], &mat_vec(&fac[i], &next));
                *rhs[i] = next;
            }
            let j = b + k;
            prev = vec_sub(&rhs[j], &mat_vec(&fac[j], &prev));
            *rhs[j] = prev;
        }
    }
}

/// What an eliminated row hands the next row of its front: its `fac` block, its eliminated
/// right-hand side, its coupled flags, and, for the lanes where it was decoupled, its scalar
/// pivot `p` and the `(1,1)` entry of its kept coupling (`BlockTridiagonal::solve`'s scalar
/// pivot chain).
struct Carry {
    fac: LaneMat,
    rhs: LaneVec,
    coupled: Bits,
    p: Lane,
    keep11: Lane,
}

/// The lanes that factorise in a solve, as flags and bits, and whether that is every lane:
/// computed once per solve, not once per row (at eight lanes the row's array comparison
/// reloaded the bits from the stack and stalled).
struct Factorising {
    mask: Mask,
    bits: Bits,
    all: bool,
}

impl Factorising {
    #[inline(always)]
    fn of(mask: Mask) -> Factorising {
        Factorising {
            mask,
            bits: bits(mask),
            all: mask.iter().all(|&f| f),
        }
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

/// Eliminates one row in every lane, as `eliminate` and `subtract_coupling` of
/// `cpu/solve.rs` do for that lane's `coupled` flag (lanes of `factor`), or substitutes with
/// the kept `fac` and pivot inverse as `solve_again` does (the other lanes): `blocks` are
/// `(diag, drop, keep)`, `store` the row's `(fac, pivot inverse, rhs)`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn eliminate(
    blocks: (&LaneMat, &LaneMat, &LaneMat),
    neighbour: Option<&Carry>,
    store: (&mut LaneMat, &mut LaneMat, &mut LaneVec),
    coupled: Mask,
    factor: &Factorising,
    front: Front,
    row: usize,
    failed: &mut [Option<usize>; LANES],
) -> Carry {
    let (diag, drop, keep) = blocks;
    let (fac, pinv, rhs) = store;
    // Every lane computes both paths and keeps its own: selects on bit masks, which the
    // compiler vectorises (selects on `bool`s it compiled to branches per lane). A row that
    // no lane couples (a node off the pulley in every run, the common row) takes the
    // decoupled path alone: one division per row on the chain.
    let cm = bits(coupled);
    let any_coupled = cm != [0; LANES];
    // A row that every lane couples (a node on the pulley in every run) takes the block path
    // alone: no lane reads the decoupled pivot, neither here nor in the next row (which reads
    // it only where this row is decoupled), so its two divisions are skipped.
    let all_coupled = cm == [u64::MAX; LANES];
    let (new_fac, new_pinv, det, p) = if all_coupled {
        let (full_fac, inv, det) = block_path(diag, drop, keep, neighbour);
        // The decoupled pivot is read by no lane: the diagonal entry stands in for it.
        (full_fac, inv, det, diag[3])
    } else {
        let (dec_fac, dec_pinv, p) = decoupled_path(diag, drop, keep, neighbour);
        if any_coupled {
            // The coupled row's pivot block, where a lane couples.
            let (full_fac, inv, det) = block_path(diag, drop, keep, neighbour);
            let zero = [0.0; LANES];
            let (mut f, mut pi) = ([zero; 4], [zero; 4]);
            for k in 0..4 {
                f[k] = select(&cm, &full_fac[k], &dec_fac[k]);
                pi[k] = select(&cm, &inv[k], &dec_pinv[k]);
            }
            (f, pi, det, p)
        } else {
            (dec_fac, dec_pinv, p, p)
        }
    };
    // The singular pivots.
    let fm = factor.bits;
    let mut singular = 0u64;
    for l in 0..LANES {
        let zero_det = ((det[l] == 0.0) as u64).wrapping_neg();
        let zero_p = ((p[l] == 0.0) as u64).wrapping_neg();
        singular |= ((zero_det & cm[l]) | (zero_p & !cm[l])) & fm[l];
    }
    if singular != 0 {
        note_singular(&det, &p, coupled, factor.mask, row, failed);
    }
    let (mut o_fac, mut o_pinv) = (new_fac, new_pinv);
    // Where every lane factorises, nothing is kept: the old blocks are not read.
    if !factor.all {
        for k in 0..4 {
            o_fac[k] = select(&fm, &new_fac[k], &fac[k]);
            o_pinv[k] = select(&fm, &new_pinv[k], &pinv[k]);
        }
    }
    *fac = o_fac;
    *pinv = o_pinv;
    let out = substitute_row(drop, &o_pinv, rhs, neighbour.map(|nb| &nb.rhs), cm, front);
    Carry {
        fac: o_fac,
        rhs: out,
        coupled: cm,
        p,
        keep11: keep[3],
    }
}

/// A decoupled row's elimination in every lane, `BlockTridiagonal::solve`'s scalar pivot
/// chain: the pivot `p` (`diag`'s `(1,1)` entry less the neighbour's coupling, through the
/// neighbour's kept `(1,1)` coupling and pivot where it was decoupled, its `fac` where it was
/// coupled) and the row's blocks `fac = [[0, 0], keep's row 1 / p]`, `pinv = diag(1, 1/p)`.
/// Returns `(fac, pinv, p)`.
#[inline(always)]
fn decoupled_path(
    diag: &LaneMat,
    drop: &LaneMat,
    keep: &LaneMat,
    neighbour: Option<&Carry>,
) -> (LaneMat, LaneMat, Lane) {
    let p = match neighbour {
        Some(nb) => {
            let f = &nb.fac;
            let mut chain = [0.0; LANES];
            let mut general = [0.0; LANES];
            for l in 0..LANES {
                chain[l] = drop[3][l] * nb.keep11[l] / nb.p[l];
                general[l] = drop[2][l] * f[1][l] + drop[3][l] * f[3][l];
            }
            let sub = select(&nb.coupled, &general, &chain);
            let mut p = [0.0; LANES];
            for l in 0..LANES {
                p[l] = diag[3][l] - sub[l];
            }
            p
        }
        None => diag[3],
    };
    let mut inv_p = [0.0; LANES];
    for l in 0..LANES {
        inv_p[l] = 1.0 / p[l];
    }
    let zero = [0.0; LANES];
    let one = [1.0; LANES];
    let mut dec_fac = [zero, zero, zero, zero];
    for l in 0..LANES {
        dec_fac[2][l] = keep[2][l] * inv_p[l];
        dec_fac[3][l] = keep[3][l] * inv_p[l];
    }
    (dec_fac, [one, zero, zero, inv_p], p)
}

/// A coupled row's elimination in every lane: its pivot block (`diag` less the neighbour's
/// coupling), the pivot's inverse and determinant, and `fac` (the inverse times `keep`), as
/// `eliminate` of `cpu/solve.rs` computes them. Returns `(fac, inverse, determinant)`.
#[inline(always)]
fn block_path(
    diag: &LaneMat,
    drop: &LaneMat,
    keep: &LaneMat,
    neighbour: Option<&Carry>,
) -> (LaneMat, LaneMat, Lane) {
    let pivot = match neighbour {
        Some(nb) => mat_sub(diag, &mat_mul(drop, &nb.fac)),
        None => *diag,
    };
    let (inv, det) = inverse(&pivot);
    (mat_mul(&inv, keep), inv, det)
}

/// One row's right-hand side in every lane: the neighbour's coupling (`drop` times its result
/// `g`) taken out, then the pivot inverse `pinv` applied, as `subtract_coupling` and
/// `apply_pivot_inv` of `cpu/solve.rs` do for each lane's `coupled` bits (`cm`). The
/// substitution of `solve_again` and the last part of [`eliminate`]. Returns the row's result.
#[inline(always)]
fn substitute_row(
    drop: &LaneMat,
    pinv: &LaneMat,
    rhs: &mut LaneVec,
    g: Option<&LaneVec>,
    cm: Bits,
    front: Front,
) -> LaneVec {
    let decoupled = cm == [0; LANES];
    if cm == [u64::MAX; LANES] {
        // Every lane coupled: the block path alone, the values the selects below keep.
        let mut r = *rhs;
        if let Some(g) = g {
            let c = mat_vec(drop, g);
            r = vec_sub(rhs, &c);
        }
        let out = mat_vec(pinv, &r);
        *rhs = out;
        return out;
    }
    let zero = [0.0; LANES];
    let mut r = *rhs;
    if let Some(g) = g {
        let (mut r0, mut r1, mut r1_dec) = (zero, zero, zero);
        for l in 0..LANES {
            let c1 = drop[2][l] * g[0][l] + drop[3][l] * g[1][l];
            r0[l] = rhs[0][l] - (drop[0][l] * g[0][l] + drop[1][l] * g[1][l]);
            r1[l] = rhs[1][l] - c1;
            r1_dec[l] = match front {
                Front::Top => rhs[1][l] - drop[3][l] * g[1][l],
                Front::Bottom => rhs[1][l] - c1,
            };
        }
        r = if decoupled {
            [rhs[0], r1_dec]
        } else {
            [select(&cm, &r0, &rhs[0]), select(&cm, &r1, &r1_dec)]
        };
    }
    let mut dec1 = zero;
    for l in 0..LANES {
        dec1[l] = pinv[3][l] * r[1][l];
    }
    let out = if decoupled {
        [r[0], dec1]
    } else {
        let full = mat_vec(pinv, &r);
        [select(&cm, &full[0], &r[0]), select(&cm, &full[1], &dec1)]
    };
    *rhs = out;
    out
}

/// A lane mask as bits: all ones where the flag is set.
#[inline(always)]
fn bits(m: Mask) -> Bits {
    let mut o = [0u64; LANES];
    for l in 0..LANES {
        o[l] = (m[l] as u64).wrapping_neg();
    }
    o
}

/// `a` where `m` is set, else `b`, lane by lane.
#[inline(always)]
fn select(m: &Bits, a: &Lane, b: &Lane) -> Lane {
    let mut o = [0.0; LANES];
    for l in 0..LANES {
        o[l] = f64::from_bits((a[l].to_bits() & m[l]) | (b[l].to_bits() & !m[l]));
    }
    o
}

/// Books `row` as the first failure of each factorised lane whose pivot is singular (the
/// slow path of a zero pivot).
#[cold]
fn note_singular(
    det: &Lane,
    p: &Lane,
    coupled: Mask,
    factor: Mask,
    row: usize,
    failed: &mut [Option<usize>; LANES],
) {
    for l in 0..LANES {
        let zero = if coupled[l] { det[l] } else { p[l] } == 0.0;
        if factor[l] && zero && failed[l].is_none() {
            failed[l] = Some(row);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::solve::{BlockTridiagonal, lcg, random_dominant};

    /// Lane `l`'s row flags from `coupled`.
    fn lane_flags(coupled: &[Mask], l: usize) -> Vec<bool> {
        coupled.iter().map(|m| m[l]).collect()
    }

    fn assert_lane_is(lanes: &LaneSystem, l: usize, sys: &BlockTridiagonal, what: &str) {
        for i in 0..lanes.n_rows() {
            assert_eq!(
                [lanes.rhs[i][0][l].to_bits(), lanes.rhs[i][1][l].to_bits()],
                [sys.rhs[i].x.to_bits(), sys.rhs[i].y.to_bits()],
                "{what}: lane {l} row {i}"
            );
        }
    }

    #[test]
    fn lane_values_start_on_register_boundaries() {
        // Every row's blocks, and every lane value of the stepper, start on a register's
        // boundary (one lane value: 32 bytes at four lanes, 64 at eight), whatever the
        // allocator's own alignment.
        let register = 8 * LANES;
        let lanes = LaneSystem::new(37);
        for v in [
            &lanes.lower,
            &lanes.diag,
            &lanes.upper,
            &lanes.fac,
            &lanes.pivot_inv,
        ] {
            assert!(
                v.iter()
                    .all(|b| ((b as *const Aligned<LaneMat>) as usize).is_multiple_of(register))
            );
        }
        assert!(
            lanes
                .rhs
                .iter()
                .all(|r| ((r as *const Aligned<LaneVec>) as usize).is_multiple_of(register))
        );
        assert_eq!(std::mem::align_of::<super::super::simd::F8>(), register);
        assert_eq!(std::mem::align_of::<super::super::simd::V8>(), register);
        assert_eq!(std::mem::size_of::<super::super::simd::V8>(), 2 * register);
    }

    /// `LANES` different systems solved side by side give, lane by lane, the scalar solve's
    /// solution bit for bit: every row coupled, and rows decoupled in runs and at random
    /// (each lane its own pattern, the entries a decoupled row's path does not read left
    /// as they are); then a second right-hand side where half the lanes are factorised anew
    /// (new blocks) and half substitute with the factorisation they kept, as `solve_again`.
    #[test]
    fn each_lane_is_the_scalar_solve() {
        let n = 301;
        let mut rnd = lcg(99);
        let patterns: [fn(usize, usize) -> bool; 4] = [
            |_, _| true,
            |i, l| (i / (3 + l)) % 2 == 0,
            |i, l| (i * 7 + l * 13) % 5 != 0,
            |i, _| !(100..240).contains(&i),
        ];
        for (k, pattern) in patterns.into_iter().enumerate() {
            let coupled: Vec<Mask> = (0..n)
                .map(|i| std::array::from_fn(|l| pattern(i, l)))
                .collect();
            let mut lanes = LaneSystem::new(n);
            let mut scalar: Vec<BlockTridiagonal> =
                (0..LANES).map(|_| random_dominant(n, &mut rnd)).collect();
            for (l, sys) in scalar.iter().enumerate() {
                lanes.set_lane(l, sys);
            }
            assert_eq!(lanes.solve(&coupled, [true; LANES]), [None; LANES]);
            for (l, sys) in scalar.iter_mut().enumerate() {
                sys.solve(&lane_flags(&coupled, l)).unwrap();
                assert_lane_is(&lanes, l, sys, &format!("pattern {k}, first solve"));
            }
            // Even lanes: new blocks, factorised; odd lanes: a new right-hand side only.
            let factor: Mask = std::array::from_fn(|l| l % 2 == 0);
            for (l, sys) in scalar.iter_mut().enumerate() {
                if factor[l] {
                    *sys = random_dominant(n, &mut rnd);
                } else {
                    for r in sys.rhs.iter_mut() {
                        *r = crate::math::Vec2::new(rnd(), rnd());
                    }
                }
                lanes.set_lane(l, sys);
            }
            assert_eq!(lanes.solve(&coupled, factor), [None; LANES]);
            for (l, sys) in scalar.iter_mut().enumerate() {
                let flags = lane_flags(&coupled, l);
                if factor[l] {
                    sys.solve(&flags).unwrap();
                } else {
                    sys.solve_again(&flags);
                }
                assert_lane_is(&lanes, l, sys, &format!("pattern {k}, second solve"));
            }
            // Every lane substitutes (no pivot computed: the chord steps' own path).
            for (l, sys) in scalar.iter_mut().enumerate() {
                for r in sys.rhs.iter_mut() {
                    *r = crate::math::Vec2::new(rnd(), rnd());
                }
                lanes.set_lane(l, sys);
            }
            assert_eq!(lanes.solve(&coupled, [false; LANES]), [None; LANES]);
            for (l, sys) in scalar.iter_mut().enumerate() {
                sys.solve_again(&lane_flags(&coupled, l));
                assert_lane_is(&lanes, l, sys, &format!("pattern {k}, third solve"));
            }
        }
    }

    /// A singular pivot in one lane is that lane's failure only, on the coupled and on the
    /// decoupled path, and not a failure of a lane that substitutes.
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
        let mut coupled = vec![[true; LANES]; 3];
        coupled[1][2] = false;
        assert_eq!(lanes.solve(&coupled, [true; LANES]), [None; LANES]);
        for lane in [1, 2] {
            lanes.diag[1][0][lane] = 0.0;
            lanes.diag[1][3][lane] = 0.0;
        }
        let mut factor = [true; LANES];
        factor[3] = false;
        lanes.diag[1][3][3] = 0.0;
        lanes.rhs.fill(Aligned([[1.0; LANES], [0.0; LANES]]));
        let failed = lanes.solve(&coupled, factor);
        for (l, f) in failed.iter().enumerate() {
            assert_eq!(*f, (l == 1 || l == 2).then_some(1), "lane {l}");
        }
        assert_eq!(lanes.rhs[0][0][0], 0.5);
    }
}
