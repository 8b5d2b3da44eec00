//! [`LANES`] `f64` lanes as one value, for the lane stepper (`wide/lockstep.rs`): [`F8`], its
//! mask [`M8`] and the 2-vector [`V8`]. Every operation is a plain loop over the lanes on
//! local arrays, which the compiler turns into one vector instruction where the caller is
//! compiled for the width's instructions (`lane_isa!`: AVX2 for four lanes, AVX-512 for
//! eight, chosen at run time; SSE2 registers otherwise). Each lane computes the IEEE
//! operation the scalar code computes, so a lane's result is the scalar result bit for bit
//! (no fused multiply-add: Rust does not contract). The `wide` crate chooses its registers at
//! compile time, so the baseline x86-64 build would not use AVX2 through it; hence these few
//! lines.

use super::LANES;
use super::lanes::{Lane, Mask};
use std::ops::{Add, BitAnd, BitOr, BitXor, Div, Mul, Neg, Not, Sub};

lane_aligned! {
    /// One `f64` per lane (the name from the first, eight-lane version), on a register's
    /// boundary: one register, loaded and stored without crossing a cache line (the
    /// allocator's 16-byte alignment split every other register's access across two lines;
    /// about 3 to 5 % of a lane group's step, docs/benchmarks.md).
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct F8(pub Lane);
}

/// One flag per lane: all ones (set) or zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(transparent)]
pub struct M8(pub [u64; LANES]);

macro_rules! lanewise {
    ($($t:ident $f:ident $op:tt),*) => {$(
        impl $t for F8 {
            type Output = F8;
            #[inline(always)]
            fn $f(self, o: F8) -> F8 {
                let mut r = [0.0; LANES];
                for l in 0..LANES {
                    r[l] = self.0[l] $op o.0[l];
                }
                F8(r)
            }
        }
    )*};
}
lanewise!(Add add +, Sub sub -, Mul mul *, Div div /);

macro_rules! maskwise {
    ($($t:ident $f:ident $op:tt),*) => {$(
        impl $t for M8 {
            type Output = M8;
            #[inline(always)]
            fn $f(self, o: M8) -> M8 {
                let mut r = [0; LANES];
                for l in 0..LANES {
                    r[l] = self.0[l] $op o.0[l];
                }
                M8(r)
            }
        }
    )*};
}
maskwise!(BitAnd bitand &, BitOr bitor |, BitXor bitxor ^);

impl Neg for F8 {
    type Output = F8;
    #[inline(always)]
    fn neg(self) -> F8 {
        F8(self.0.map(|x| -x))
    }
}

impl Not for M8 {
    type Output = M8;
    #[inline(always)]
    fn not(self) -> M8 {
        M8(self.0.map(|m| !m))
    }
}

impl Mul<F8> for f64 {
    type Output = F8;
    #[inline(always)]
    fn mul(self, o: F8) -> F8 {
        F8::splat(self) * o
    }
}

impl F8 {
    /// `x` in every lane.
    #[inline(always)]
    pub fn splat(x: f64) -> F8 {
        F8([x; LANES])
    }
    /// Lane-wise square root.
    #[inline(always)]
    pub fn sqrt(self) -> F8 {
        F8(self.0.map(f64::sqrt))
    }
    /// Lane-wise absolute value.
    #[inline(always)]
    pub fn abs(self) -> F8 {
        F8(self.0.map(f64::abs))
    }
    /// Lane-wise [`crate::math::max_of`] (running maximum `self`).
    #[inline(always)]
    pub fn max_of(self, x: F8) -> F8 {
        let mut r = [0.0; LANES];
        for l in 0..LANES {
            r[l] = if x.0[l] > self.0[l] {
                x.0[l]
            } else {
                self.0[l]
            };
        }
        F8(r)
    }
    /// Lane-wise [`crate::math::min_of`].
    #[inline(always)]
    pub fn min_of(self, x: F8) -> F8 {
        let mut r = [0.0; LANES];
        for l in 0..LANES {
            r[l] = if x.0[l] < self.0[l] {
                x.0[l]
            } else {
                self.0[l]
            };
        }
        F8(r)
    }
    /// Lanes where `self > o`.
    #[inline(always)]
    pub fn gt(self, o: F8) -> M8 {
        let mut r = [0; LANES];
        for l in 0..LANES {
            r[l] = ((self.0[l] > o.0[l]) as u64).wrapping_neg();
        }
        M8(r)
    }
    /// Lanes where `self < o`.
    #[inline(always)]
    pub fn lt(self, o: F8) -> M8 {
        o.gt(self)
    }
    /// Lanes where `self >= o`.
    #[inline(always)]
    pub fn ge(self, o: F8) -> M8 {
        let mut r = [0; LANES];
        for l in 0..LANES {
            r[l] = ((self.0[l] >= o.0[l]) as u64).wrapping_neg();
        }
        M8(r)
    }
    /// Lanes where `self` is finite.
    #[inline(always)]
    pub fn finite(self) -> M8 {
        let mut r = [0; LANES];
        for l in 0..LANES {
            r[l] = (self.0[l].is_finite() as u64).wrapping_neg();
        }
        M8(r)
    }
}

impl M8 {
    /// From flags.
    #[inline(always)]
    pub fn from_flags(m: &Mask) -> M8 {
        let mut r = [0; LANES];
        for l in 0..LANES {
            r[l] = (m[l] as u64).wrapping_neg();
        }
        M8(r)
    }
    /// As flags.
    #[inline(always)]
    pub fn flags(self) -> Mask {
        let mut r = [false; LANES];
        for l in 0..LANES {
            r[l] = self.0[l] != 0;
        }
        r
    }
    /// Lanes whose span `from[l] .. from[l] + len[l]` holds `i` (one unsigned comparison per
    /// lane: `i - from` wraps above every `len` where `i < from`).
    #[inline(always)]
    pub fn span(i: usize, from: &[u64; LANES], len: &[u64; LANES]) -> M8 {
        let mut r = [0; LANES];
        for l in 0..LANES {
            r[l] = (((i as u64).wrapping_sub(from[l]) < len[l]) as u64).wrapping_neg();
        }
        M8(r)
    }
    /// Lanes where `at[l] == i`.
    #[inline(always)]
    pub fn at(i: usize, at: &[u64; LANES]) -> M8 {
        let mut r = [0; LANES];
        for l in 0..LANES {
            r[l] = ((i as u64 == at[l]) as u64).wrapping_neg();
        }
        M8(r)
    }
    /// All lanes set (`true`) or none.
    #[inline(always)]
    pub fn splat(b: bool) -> M8 {
        M8([(b as u64).wrapping_neg(); LANES])
    }
    /// Whether every lane is set.
    #[inline(always)]
    pub fn all(self) -> bool {
        self.0.iter().fold(u64::MAX, |a, m| a & m) == u64::MAX
    }
    /// Whether any lane is set.
    #[inline(always)]
    pub fn any(self) -> bool {
        self.0.iter().fold(0, |a, m| a | m) != 0
    }
    /// `a` where set, else `b`, lane by lane (bit selects: no branch per lane).
    #[inline(always)]
    pub fn sel(self, a: F8, b: F8) -> F8 {
        let mut r = [0.0; LANES];
        for l in 0..LANES {
            r[l] = f64::from_bits((a.0[l].to_bits() & self.0[l]) | (b.0[l].to_bits() & !self.0[l]));
        }
        F8(r)
    }
}

/// A 2-vector per lane (the layout of `lanes::LaneVec`: the `x` lanes, then the `y` lanes).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct V8 {
    /// First components.
    pub x: F8,
    /// Second components.
    pub y: F8,
}

// `V8::components` reads a `V8` slice as twice as many `F8`: no padding between them.
const _: () = assert!(std::mem::size_of::<V8>() == 2 * std::mem::size_of::<F8>());

impl V8 {
    /// The zero vector in every lane.
    pub const ZERO: V8 = V8 {
        x: F8([0.0; LANES]),
        y: F8([0.0; LANES]),
    };
    /// From components.
    #[inline(always)]
    pub fn new(x: F8, y: F8) -> V8 {
        V8 { x, y }
    }
    /// From a `lanes::LaneVec`.
    #[inline(always)]
    pub fn of(v: &[Lane; 2]) -> V8 {
        V8 {
            x: F8(v[0]),
            y: F8(v[1]),
        }
    }
    /// As a `lanes::LaneVec`.
    #[inline(always)]
    pub fn lanes(self) -> [Lane; 2] {
        [self.x.0, self.y.0]
    }
    /// `x x' + y y'` (nalgebra's order for 2-vectors).
    #[inline(always)]
    pub fn dot(self, o: V8) -> F8 {
        self.x * o.x + self.y * o.y
    }
    /// `x^2 + y^2`.
    #[inline(always)]
    pub fn norm_squared(self) -> F8 {
        self.dot(self)
    }
    /// Each component times the lane's `s`.
    #[inline(always)]
    pub fn scale(self, s: F8) -> V8 {
        V8::new(self.x * s, self.y * s)
    }
    /// Each component over the lane's `s` (nalgebra's vector / scalar).
    #[inline(always)]
    pub fn over(self, s: F8) -> V8 {
        V8::new(self.x / s, self.y / s)
    }
    /// `self / |self|` (`unit` of cpu/step.rs).
    #[inline(always)]
    pub fn unit(self) -> V8 {
        self.over(self.norm_squared().sqrt())
    }
    /// The components of `v` as one slice of lane values: `x` of node 0, `y` of node 0, `x`
    /// of node 1, ... (the same memory).
    #[inline(always)]
    pub fn components(v: &[V8]) -> &[F8] {
        // SAFETY: `V8` is `repr(C)` of two `F8` and has no padding (`F8`'s size is a multiple
        // of its alignment), so `v` is `2 v.len()` consecutive, aligned `F8`.
        unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<F8>(), 2 * v.len()) }
    }
    /// [`V8::components`], mutable.
    #[inline(always)]
    pub fn components_mut(v: &mut [V8]) -> &mut [F8] {
        // SAFETY: as in `components`; the borrow of `v` is moved into the result.
        unsafe { std::slice::from_raw_parts_mut(v.as_mut_ptr().cast::<F8>(), 2 * v.len()) }
    }
    /// Lane `l` as a scalar vector.
    #[inline(always)]
    pub fn lane(&self, l: usize) -> crate::math::Vec2 {
        crate::math::Vec2::new(self.x.0[l], self.y.0[l])
    }
    /// `a` where `m` is set, else `b`.
    #[inline(always)]
    pub fn sel(m: M8, a: V8, b: V8) -> V8 {
        V8::new(m.sel(a.x, b.x), m.sel(a.y, b.y))
    }
}

impl Add for V8 {
    type Output = V8;
    #[inline(always)]
    fn add(self, o: V8) -> V8 {
        V8::new(self.x + o.x, self.y + o.y)
    }
}

impl Sub for V8 {
    type Output = V8;
    #[inline(always)]
    fn sub(self, o: V8) -> V8 {
        V8::new(self.x - o.x, self.y - o.y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_compute_the_scalar_operations() {
        let xs = [1.5, -2.0, 0.0, 3.25, f64::NAN, 1e300, -0.0, 7.0];
        let ys = [0.5, 4.0, -1.0, 3.25, 1.0, 1e300, 2.0, f64::INFINITY];
        for k in 0..xs.len() {
            let l = k % LANES;
            let a = F8::splat(xs[k]);
            let b = F8::splat(ys[k]);
            let (x, y) = (a.0[l], b.0[l]);
            assert_eq!((a + b).0[l].to_bits(), (x + y).to_bits());
            assert_eq!((a * b).0[l].to_bits(), (x * y).to_bits());
            assert_eq!((a / b).0[l].to_bits(), (x / y).to_bits());
            assert_eq!(
                a.max_of(b).0[l].to_bits(),
                crate::math::max_of(x, y).to_bits()
            );
            assert_eq!(
                a.min_of(b).0[l].to_bits(),
                crate::math::min_of(x, y).to_bits()
            );
            assert_eq!(a.gt(b).0[l] != 0, x > y);
            assert_eq!(a.ge(b).0[l] != 0, x >= y);
            let m = a.gt(b);
            assert_eq!(
                m.sel(a, b).0[l].to_bits(),
                if x > y { x } else { y }.to_bits()
            );
            assert_eq!(a.finite().0[l] != 0, x.is_finite());
        }
        assert!(
            F8::splat(1.0).gt(F8::splat(0.0)).any() && !F8::splat(0.0).gt(F8::splat(1.0)).any()
        );
    }
}
