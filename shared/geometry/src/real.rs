//! A minimal numeric abstraction: `f64` for one configuration, [`Lanes`] for `L` configurations
//! evaluated side by side. Every operation on `Lanes` is a plain loop over a fixed-size array,
//! which LLVM turns into SIMD instructions; branches are expressed as selects.

// Index loops over the lanes are the form LLVM vectorises most predictably.
#![allow(clippy::needless_range_loop)]

use std::ops::{Add, Div, Mul, Neg, Sub};

/// Scalar-like arithmetic with branch-free selection.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    fn splat(v: f64) -> Self;
    fn min(self, other: Self) -> Self;
    fn max(self, other: Self) -> Self;
    fn sqrt(self) -> Self;
    fn sin_cos(self) -> (Self, Self);
    /// `if a < b { x } else { y }`, lane by lane.
    fn select_lt(a: Self, b: Self, x: Self, y: Self) -> Self;
    /// True when `a > b` in every lane: lets a kernel skip work that no lane needs.
    fn all_gt(a: Self, b: Self) -> bool;

    #[inline(always)]
    fn clamp01(self) -> Self {
        self.max(Self::splat(0.0)).min(Self::splat(1.0))
    }
}

impl Real for f64 {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn min(self, other: Self) -> Self {
        // Not f64::min: the comparison form compiles to one minsd and keeps NaN propagating
        // the same way in scalar and lane code.
        if self < other {
            self
        } else {
            other
        }
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        if self > other {
            self
        } else {
            other
        }
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        // The polynomial, not libm: several times faster, and scalar and batch results agree.
        sin_cos_poly(self)
    }
    #[inline(always)]
    fn select_lt(a: Self, b: Self, x: Self, y: Self) -> Self {
        if a < b {
            x
        } else {
            y
        }
    }
    #[inline(always)]
    fn all_gt(a: Self, b: Self) -> bool {
        a > b
    }
}

/// `L` values processed together; the batch kernels use `L = 8` (two AVX2 registers).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct Lanes<const L: usize>(pub [f64; L]);

impl<const L: usize> Lanes<L> {
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        let mut out = [0.0; L];
        for i in 0..L {
            out[i] = f(self.0[i]);
        }
        Lanes(out)
    }
    #[inline(always)]
    fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut out = [0.0; L];
        for i in 0..L {
            out[i] = f(self.0[i], o.0[i]);
        }
        Lanes(out)
    }
}

macro_rules! lane_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const L: usize> $tr for Lanes<L> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                self.zip(o, |a, b| a $op b)
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);
lane_op!(Div, div, /);

impl<const L: usize> Neg for Lanes<L> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|a| -a)
    }
}

impl<const L: usize> Real for Lanes<L> {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        Lanes([v; L])
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        self.zip(o, |a, b| if a < b { a } else { b })
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        self.zip(o, |a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let mut s = [0.0; L];
        let mut c = [0.0; L];
        for i in 0..L {
            (s[i], c[i]) = sin_cos_poly(self.0[i]);
        }
        (Lanes(s), Lanes(c))
    }
    #[inline(always)]
    fn select_lt(a: Self, b: Self, x: Self, y: Self) -> Self {
        let mut out = [0.0; L];
        for i in 0..L {
            out[i] = if a.0[i] < b.0[i] { x.0[i] } else { y.0[i] };
        }
        Lanes(out)
    }
    #[inline(always)]
    fn all_gt(a: Self, b: Self) -> bool {
        let mut all = true;
        for i in 0..L {
            all &= a.0[i] > b.0[i];
        }
        all
    }
}

/// Branch-free sine and cosine (Cody-Waite reduction by pi/2, Cephes minimax polynomials on
/// [-pi/4, pi/4]); within 2 ulp of `f64::sin_cos` for |x| < 1e5, and vectorisable, which the
/// libm call is not.
#[inline(always)]
pub fn sin_cos_poly(x: f64) -> (f64, f64) {
    const PIO2_1: f64 = 1.570_796_326_734_125_6; // first 33 bits of pi/2
    const PIO2_2: f64 = 6.077_100_506_303_966e-11; // next 33 bits
    const PIO2_2T: f64 = 2.022_266_248_795_950_6e-21; // pi/2 - PIO2_1 - PIO2_2
    const FRAC_2_PI: f64 = std::f64::consts::FRAC_2_PI;
    let j = (x * FRAC_2_PI).round();
    let y = ((x - j * PIO2_1) - j * PIO2_2) - j * PIO2_2T;
    let z = y * y;
    let sin_y = y + y
        * z
        * (-1.666_666_666_666_663e-1
            + z * (8.333_333_333_322_118e-3
                + z * (-1.984_126_982_958_954e-4
                    + z * (2.755_731_362_138_572_5e-6
                        + z * (-2.505_074_776_285_780_7e-8 + z * 1.589_623_015_765_465_7e-10)))));
    let cos_y = 1.0 - 0.5 * z
        + z * z
            * (4.166_666_666_666_659e-2
                + z * (-1.388_888_888_887_305_6e-3
                    + z * (2.480_158_728_885_170_5e-5
                        + z * (-2.755_731_417_929_674e-7
                            + z * (2.087_570_084_197_473e-9 + z * -1.135_853_652_138_768_2e-11)))));
    // Quadrant q = j mod 4 picks and signs the two polynomials.
    let q = j - 4.0 * (j * 0.25).floor();
    let odd = q == 1.0 || q == 3.0;
    let (s, c) = if odd { (cos_y, sin_y) } else { (sin_y, cos_y) };
    let sin_sign = if q >= 2.0 { -1.0 } else { 1.0 };
    let cos_sign = if q == 1.0 || q == 2.0 { -1.0 } else { 1.0 };
    (s * sin_sign, c * cos_sign)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomial_sin_cos_matches_libm() {
        let mut worst: f64 = 0.0;
        for k in -200_000..=200_000 {
            let x = k as f64 * 1.0e-4 * std::f64::consts::PI;
            let (s, c) = sin_cos_poly(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
        }
        assert!(worst < 4e-16, "worst error {worst:e}");
    }

    #[test]
    fn lanes_match_scalar() {
        let a = Lanes([0.5, -1.0, 2.0, 3.5]);
        let b = Lanes([1.0, 1.0, -2.0, 4.0]);
        assert_eq!((a + b).0, [1.5, 0.0, 0.0, 7.5]);
        assert_eq!(a.min(b).0, [0.5, -1.0, -2.0, 3.5]);
        assert_eq!(Lanes::select_lt(a, b, a, b).0, [0.5, -1.0, -2.0, 3.5]);
        let (s, _) = a.sin_cos();
        assert!((s.0[3] - 3.5f64.sin()).abs() < 1e-15);
    }
}
