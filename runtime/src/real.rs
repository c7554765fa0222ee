//! The floating-point types generated code computes in: [`Real`], for
//! `f64` (the default) and `f32` (single-precision FPUs: Cortex-M4F, M33,
//! M7-SP, where every `f64` operation is a software call).
//!
//! The solver ([`crate::solver`]) and the evaluation helpers
//! ([`crate::eval`]) are generic over it; a generated module computes in one
//! of the two throughout (`tfa_codegen::emit::Precision`). The tolerances
//! of the solver are per type: each is the `f64` one scaled to what `f32`
//! rounding (unit roundoff `6e-8` instead of `1.1e-16`) allows.
//!
//! ```
//! use tfa_runtime::real::Real;
//! fn hypot<T: Real>(a: T, b: T) -> T {
//!     (a * a + b * b).sqrt()
//! }
//! assert_eq!(hypot(3.0f32, 4.0), 5.0);
//! assert_eq!(<f32 as Real>::FEASIBLE_TOL, 1e-5);
//! ```

use core::fmt::Debug;
use core::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// `f64` or `f32`, with what the solver needs of it: arithmetic, `libm`'s
/// square root, bit-level tests and the solver's tolerances. Sealed: the
/// solver's tolerances are stated for these two types only.
pub trait Real:
    sealed::Sealed
    + Copy
    + Debug
    + Default
    + PartialEq
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
    + 'static
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// 0.5.
    const HALF: Self;
    /// +∞.
    const INFINITY: Self;
    /// -∞.
    const NEG_INFINITY: Self;
    /// The machine epsilon (`2^-52`, `2^-23`).
    const EPSILON: Self;
    /// π.
    const PI: Self;
    /// 2π.
    const TAU: Self;
    /// The type's name, for messages and generated code (`"f64"`).
    const NAME: &'static str;

    /// Two constraint normals are linearly dependent when `sin²` of their
    /// angle (in the metric of the inverse Hessian) is below this (`1e-20`,
    /// `1e-10`).
    const DEPENDENT_TOL: Self;
    /// A dependent equality row is consistent (and skipped) when its
    /// residual is below this, relative (`1e-9`, `1e-4`).
    const CONSISTENT_TOL: Self;
    /// An inequality side or bound counts as violated beyond this, relative
    /// (`1e-12`, `1e-5`); see [`crate::solver::FEASIBLE_TOL`].
    const FEASIBLE_TOL: Self;
    /// Diagonal Hessian entries below this times the largest one are raised
    /// to it (`1e-12`, `1e-6`); see [`crate::solver::HESSIAN_FLOOR`].
    const HESSIAN_FLOOR: Self;
    /// The weight of a hard row's violation in the least-violation
    /// compromise, relative to the largest diagonal weight (`1e6`, `1e3`).
    const RELAX_WEIGHT: Self;
    /// Fast path: a Cholesky pivot below this times its diagonal entry
    /// declines (`1e-8`, `1e-4`).
    const SCHUR_PIVOT_TOL: Self;
    /// Fast path: the equality residuals after the first solve must be
    /// below this, relative (`1e-9`, `1e-3`: the generated solve works on
    /// rows that are not equilibrated, whose Schur complement squares a
    /// conditioning of about 1e2 in the contour task; one refinement step
    /// follows).
    const SCHUR_RESIDUAL_TOL: Self;
    /// Fast path: the equality solution is served without refinement
    /// where the first-order bound on its relative error (the conditioning
    /// of the rows, from the factors, times the rounding of the solve) is
    /// at most this (`1e-12`, `1e-5`); elsewhere its residual is tested
    /// against [`SCHUR_RESIDUAL_TOL`](Real::SCHUR_RESIDUAL_TOL) and one
    /// refinement step follows.
    const SEMINORMAL_TOL: Self;
    /// Activity reporting: a side is active within this, relative (`1e-7`,
    /// `1e-4`).
    const ACTIVE_TOL: Self;
    /// A hard row counts as holding in the least-violation compromise below
    /// this violation, relative (`1e-5`, `1e-2`: ten times what the
    /// compromise misses by at [`RELAX_WEIGHT`](Real::RELAX_WEIGHT)); see
    /// [`crate::eval::RELAXED_TOL`].
    const RELAXED_TOL: Self;
    /// Whether this target computes in `Self` in software (no FPU for it:
    /// `f64` on 32-bit Arm, `f32` on Arm without a hard-float ABI), where a
    /// test of the exponent bits is far cheaper than a multiplication; see
    /// [`crate::eval::all_finite`].
    const SOFT_FLOAT: bool;

    /// `√self` (libm's `sqrt` / `sqrtf`).
    #[must_use]
    fn sqrt(self) -> Self;
    /// `|self|`, by clearing the sign bit (no branch).
    #[must_use]
    fn abs(self) -> Self;
    /// The largest integer not above `self` (libm's `floor` / `floorf`).
    #[must_use]
    fn floor(self) -> Self;
    /// Not a number.
    #[must_use]
    fn is_nan(self) -> bool;
    /// Neither infinite nor NaN.
    #[must_use]
    fn is_finite(self) -> bool;
    /// The bit pattern widened to `u64`: for values `≥ +0` it orders as the
    /// values do, NaN and negative values lie above `+∞`'s pattern.
    #[must_use]
    fn bits(self) -> u64;
    /// [`bits`](Real::bits) of `|self|`.
    #[must_use]
    fn abs_bits(self) -> u64;
    /// `(2^-e, 2^e)` for the binary exponent `e` of `self ≥ 0`
    /// (`self 2^-e ∈ [1, 2)`); `(1, 1)` for zero, subnormal or non-finite
    /// values. Both factors are exact.
    #[must_use]
    fn pow2_scale(self) -> (Self, Self);
    /// The nearest value of this type.
    #[must_use]
    fn from_f64(v: f64) -> Self;
    /// The value as `f64` (exact).
    #[must_use]
    fn to_f64(self) -> f64;
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const HALF: Self = 0.5;
    const INFINITY: Self = f64::INFINITY;
    const NEG_INFINITY: Self = f64::NEG_INFINITY;
    const EPSILON: Self = f64::EPSILON;
    const PI: Self = core::f64::consts::PI;
    const TAU: Self = core::f64::consts::TAU;
    const NAME: &'static str = "f64";
    const DEPENDENT_TOL: Self = 1e-20;
    const CONSISTENT_TOL: Self = 1e-9;
    const FEASIBLE_TOL: Self = 1e-12;
    const HESSIAN_FLOOR: Self = 1e-12;
    const RELAX_WEIGHT: Self = 1e6;
    const SCHUR_PIVOT_TOL: Self = 1e-8;
    const SCHUR_RESIDUAL_TOL: Self = 1e-9;
    const SEMINORMAL_TOL: Self = 1e-12;
    const ACTIVE_TOL: Self = 1e-7;
    const RELAXED_TOL: Self = 1e-5;
    const SOFT_FLOAT: bool = cfg!(target_arch = "arm");

    #[inline(always)]
    fn sqrt(self) -> Self {
        ::libm::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::from_bits(self.to_bits() & !(1u64 << 63))
    }
    #[inline(always)]
    fn floor(self) -> Self {
        ::libm::floor(self)
    }
    #[inline(always)]
    fn is_nan(self) -> bool {
        f64::is_nan(self)
    }
    #[inline(always)]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
    #[inline(always)]
    fn bits(self) -> u64 {
        self.to_bits()
    }
    #[inline(always)]
    fn abs_bits(self) -> u64 {
        self.to_bits() & !(1u64 << 63)
    }
    #[inline(always)]
    fn pow2_scale(self) -> (Self, Self) {
        let e = (self.to_bits() >> 52) & 0x7ff;
        match e {
            0 | 0x7ff => (1.0, 1.0),
            // 2^-1023 is subnormal (still exact).
            0x7fe => (f64::from_bits(1 << 51), f64::from_bits(e << 52)),
            _ => (f64::from_bits((2046 - e) << 52), f64::from_bits(e << 52)),
        }
    }
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const HALF: Self = 0.5;
    const INFINITY: Self = f32::INFINITY;
    const NEG_INFINITY: Self = f32::NEG_INFINITY;
    const EPSILON: Self = f32::EPSILON;
    const PI: Self = core::f32::consts::PI;
    const TAU: Self = core::f32::consts::TAU;
    const NAME: &'static str = "f32";
    const DEPENDENT_TOL: Self = 1e-10;
    const CONSISTENT_TOL: Self = 1e-4;
    const FEASIBLE_TOL: Self = 1e-5;
    const HESSIAN_FLOOR: Self = 1e-6;
    const RELAX_WEIGHT: Self = 1e4;
    const SCHUR_PIVOT_TOL: Self = 1e-4;
    const SCHUR_RESIDUAL_TOL: Self = 1e-3;
    const SEMINORMAL_TOL: Self = 1e-5;
    const ACTIVE_TOL: Self = 1e-4;
    const RELAXED_TOL: Self = 1e-3;
    const SOFT_FLOAT: bool = cfg!(all(target_arch = "arm", not(target_abi = "eabihf")));

    #[inline(always)]
    fn sqrt(self) -> Self {
        ::libm::sqrtf(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f32::from_bits(self.to_bits() & !(1u32 << 31))
    }
    #[inline(always)]
    fn floor(self) -> Self {
        ::libm::floorf(self)
    }
    #[inline(always)]
    fn is_nan(self) -> bool {
        f32::is_nan(self)
    }
    #[inline(always)]
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
    #[inline(always)]
    fn bits(self) -> u64 {
        u64::from(self.to_bits())
    }
    #[inline(always)]
    fn abs_bits(self) -> u64 {
        u64::from(self.to_bits() & !(1u32 << 31))
    }
    #[inline(always)]
    fn pow2_scale(self) -> (Self, Self) {
        let e = (self.to_bits() >> 23) & 0xff;
        match e {
            0 | 0xff => (1.0, 1.0),
            // 2^-127 is subnormal (still exact).
            0xfe => (f32::from_bits(1 << 22), f32::from_bits(e << 23)),
            _ => (f32::from_bits((254 - e) << 23), f32::from_bits(e << 23)),
        }
    }
    #[inline(always)]
    #[allow(clippy::cast_possible_truncation)]
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
}

/// `sin` and `cos` of one angle for generated code (a `sin` and a `cos` of
/// the same node are one call): the `f64` one is libm's, the `f32` one is
/// this crate's, computed in `f32` (libm's `sincosf` computes in `f64`,
/// which a single-precision FPU does in software: about 2,200 instructions
/// a call on a Cortex-M4F). Named as in `libm` so that generated code
/// (`::tfa_runtime::real::libm::sincos`) reads like its other calls and
/// becomes the `f32` one by the same rewrite (`sincos` to `sincosf`).
pub mod libm {
    /// `(sin x, cos x)`: `libm::sincos` (bitwise `libm::sin` and
    /// `libm::cos`: one range reduction for both).
    #[inline]
    #[must_use]
    pub fn sincos(x: f64) -> (f64, f64) {
        ::libm::sincos(x)
    }

    /// `sqrt(x^2 + y^2)`: directly where neither square can overflow and
    /// the larger one is normal (both below `2^500`, one above `2^-500`),
    /// `libm::hypot` elsewhere (zeros, NaN, infinities, huge and tiny
    /// values). Within one unit in the last place of the exact value (two
    /// roundings of the squares and one of the sum, each at most half a
    /// unit relative, halved by the square root, and the root's own; libm's
    /// scaling and split squares are within one unit too, at three times
    /// the instructions). The generated code and the interpreter both call
    /// it, so their rows stay bitwise equal.
    ///
    /// ```
    /// use tfa_runtime::real::libm::hypot;
    /// assert_eq!(hypot(3.0, -4.0), 5.0);
    /// assert_eq!(hypot(1e300, 1e300), ::libm::hypot(1e300, 1e300));
    /// assert!(hypot(f64::NAN, 1.0).is_nan());
    /// assert_eq!(hypot(f64::INFINITY, f64::NAN), f64::INFINITY);
    /// ```
    #[inline]
    #[must_use]
    pub fn hypot(x: f64, y: f64) -> f64 {
        // The magnitudes' bits, which order as the values do (NaN above
        // infinity): integer comparisons, also where `f64` is software.
        const BIG: u64 = (1023 + 500) << 52;
        const SMALL: u64 = (1023 - 500) << 52;
        let ax = x.to_bits() & !(1u64 << 63);
        let ay = y.to_bits() & !(1u64 << 63);
        if ax < BIG && ay < BIG && (ax > SMALL || ay > SMALL) {
            ::libm::sqrt(x * x + y * y)
        } else {
            ::libm::hypot(x, y)
        }
    }

    /// [`hypot`] in `f32` arithmetic (both below `2^60`, one above
    /// `2^-60`; `libm::hypotf` elsewhere, which computes in `f64`: software
    /// on a single-precision FPU). Within one unit in the last place.
    ///
    /// ```
    /// use tfa_runtime::real::libm::hypotf;
    /// assert_eq!(hypotf(3.0, -4.0), 5.0);
    /// assert_eq!(hypotf(1e30, 1e30), ::libm::hypotf(1e30, 1e30));
    /// ```
    #[inline]
    #[must_use]
    pub fn hypotf(x: f32, y: f32) -> f32 {
        const BIG: u32 = (127 + 60) << 23;
        const SMALL: u32 = (127 - 60) << 23;
        let ax = x.to_bits() & !(1u32 << 31);
        let ay = y.to_bits() & !(1u32 << 31);
        if ax < BIG && ay < BIG && (ax > SMALL || ay > SMALL) {
            ::libm::sqrtf(x * x + y * y)
        } else {
            ::libm::hypotf(x, y)
        }
    }

    /// `(sin x, cos x)` in `f32` arithmetic: for `|x| < 8192` a three-part
    /// Cody-Waite reduction by `π/4` (each product with the first two parts
    /// exact) and Cephes' single-precision polynomials on `[-π/4, π/4]`;
    /// beyond that (and for NaN and infinities) `libm::sincosf`. Error
    /// below `1e-7` (two units in the last place of values near 1) over the reduced
    /// range (measured: at most 9.3e-8 from `f64`'s `sin` and `cos`, where
    /// libm's is within 6e-8), as `tests::sincosf_is_accurate` asserts;
    /// no panic for any input.
    #[must_use]
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        clippy::cast_precision_loss
    )]
    pub fn sincosf(x: f32) -> (f32, f32) {
        // 4/π, and π/4 in three parts (Cephes).
        const FOPI: f32 = 1.273_239_5;
        const DP1: f32 = 0.785_156_25;
        const DP2: f32 = 2.418_756_5e-4;
        const DP3: f32 = 3.774_895e-8;
        let ax = if x < 0.0 { -x } else { x };
        // (Also NaN.)
        if ax.partial_cmp(&8192.0) != Some(core::cmp::Ordering::Less) {
            return ::libm::sincosf(x);
        }
        // The octant, rounded up to even: ax = j π/4 + r, |r| <= π/4.
        // (`ax * FOPI` is in [0, 10431]: the cast is exact.)
        let mut j = (ax * FOPI) as u32;
        let mut y = j as f32;
        if j & 1 == 1 {
            j += 1;
            y += 1.0;
        }
        let r = ((ax - y * DP1) - y * DP2) - y * DP3;
        let z = r * r;
        let s = r + r * z * (-1.666_665_5e-1 + z * (8.332_161e-3 + z * -1.951_529_6e-4));
        let c =
            1.0 - 0.5 * z + z * z * (4.166_664_6e-2 + z * (-1.388_731_6e-3 + z * 2.443_315_7e-5));
        let (sa, ca) = match (j >> 1) & 3 {
            0 => (s, c),
            1 => (c, -s),
            2 => (-s, -c),
            _ => (-c, s),
        };
        (if x.is_sign_negative() { -sa } else { sa }, ca)
    }
}

#[cfg(test)]
mod tests {
    use super::Real;

    fn check_pow2<T: Real>(v: T) {
        let (inv, scale) = v.pow2_scale();
        assert_eq!(inv * scale, T::ONE, "{v:?}");
        let r = v * inv;
        assert!(r >= T::ONE && r < T::ONE + T::ONE, "{v:?} -> {r:?}");
    }

    #[test]
    fn pow2_scale_brings_values_into_one_two() {
        for v in [1.0f64, 1.5, 3.0, 1e-300, 1e300, f64::MAX, f64::MIN_POSITIVE] {
            check_pow2(v);
        }
        for v in [1.0f32, 1.5, 3.0, 1e-37, 1e37, f32::MAX, f32::MIN_POSITIVE] {
            check_pow2(v);
        }
        assert_eq!(0.0f32.pow2_scale(), (1.0, 1.0));
        assert_eq!(f32::NAN.pow2_scale(), (1.0, 1.0));
        assert_eq!(1e-45f32.pow2_scale(), (1.0, 1.0));
    }

    #[test]
    fn bits_order_non_negative_values_and_put_the_rest_above_infinity() {
        fn check<T: Real>(small: T, big: T, neg: T, nan: T) {
            assert!(small.bits() < big.bits());
            assert!(big.bits() < T::INFINITY.bits());
            assert!(neg.bits() > T::INFINITY.bits());
            assert!(nan.bits() > T::INFINITY.bits());
            assert_eq!(neg.abs_bits(), (-neg).bits());
        }
        check(1e-30f64, 1e30, -1.0, f64::NAN);
        check(1e-30f32, 1e30, -1.0, f32::NAN);
        assert_eq!((-2.5f32).abs(), 2.5);
        assert_eq!(f32::from_f64(0.1), 0.1f32);
        assert_eq!(0.1f32.to_f64(), f64::from(0.1f32));
    }

    /// The largest difference of `sincosf` from `f64`'s `sin` and `cos` at
    /// the same (`f32`) argument, over `xs`.
    fn sincosf_error(xs: impl Iterator<Item = f32>) -> f64 {
        let mut worst = 0.0f64;
        for x in xs {
            let (s, c) = super::libm::sincosf(x);
            let (s64, c64) = (f64::from(x).sin(), f64::from(x).cos());
            worst = worst
                .max((f64::from(s) - s64).abs())
                .max((f64::from(c) - c64).abs());
        }
        worst
    }

    #[test]
    #[allow(clippy::cast_precision_loss)]
    fn sincosf_is_accurate() {
        // A dense grid over a few turns, around multiples of π/4 and
        // octant boundaries, and sparse points up to the reduction's end.
        let grid = (-200_000..=200_000).map(|k| k as f32 * 1e-4);
        let near = (-400..=400).flat_map(|k| {
            let c = k as f32 * core::f32::consts::FRAC_PI_4;
            [
                c,
                f32::from_bits(c.to_bits() + 1),
                f32::from_bits(c.to_bits().wrapping_sub(1)),
            ]
        });
        let far = (0..20_000).map(|k| {
            (k as f32 * 0.409_73).rem_euclid(8192.0) * if k % 2 == 0 { 1.0 } else { -1.0 }
        });
        let (e_grid, e_near, e_far) =
            (sincosf_error(grid), sincosf_error(near), sincosf_error(far));
        println!("sincosf: worst {e_grid:e} (grid), {e_near:e} (near k π/4), {e_far:e} (to 8192)");
        assert!(e_grid <= 1e-7, "{e_grid:e}");
        assert!(e_near <= 1e-7, "{e_near:e}");
        assert!(e_far <= 1e-7, "{e_far:e}");
        // Small arguments: relative accuracy (sin x ≈ x).
        for x in [1e-30f32, 1e-10, 1e-4, -3e-3] {
            let (s, c) = super::libm::sincosf(x);
            assert!(
                (f64::from(s) / f64::from(x).sin() - 1.0).abs() < 2.0 * f64::from(f32::EPSILON),
                "{x}"
            );
            assert!(
                (f64::from(c) - f64::from(x).cos()).abs() <= f64::from(f32::EPSILON),
                "{x}"
            );
        }
        // Beyond the reduction, NaN and infinities: libm's.
        for x in [
            8192.001f32,
            -1e6,
            3e38,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ] {
            let (a, b) = (super::libm::sincosf(x), ::libm::sincosf(x));
            assert_eq!(
                (a.0.to_bits(), a.1.to_bits()),
                (b.0.to_bits(), b.1.to_bits()),
                "{x}"
            );
        }
        assert_eq!(super::libm::sincosf(-0.0).0.to_bits(), (-0.0f32).to_bits());
        assert_eq!(super::libm::sincosf(0.0), (0.0, 1.0));
    }

    #[test]
    fn hypot_is_within_one_ulp_of_libms_and_libms_beyond_its_range() {
        let mut r = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            r ^= r << 13;
            r ^= r >> 7;
            r ^= r << 17;
            r
        };
        let ulp = |v: f64| f64::from_bits(v.to_bits() + 1) - v;
        let ulpf = |v: f32| f32::from_bits(v.to_bits() + 1) - v;
        let mut worst = 0.0f64;
        let mut worst_f = 0.0f64;
        for k in 0..200_000 {
            // Magnitudes over 2^-520 .. 2^520 (both sides of the direct
            // range), ratios from 1 to 2^-60, signs mixed.
            let e = (next() % 1041) as i32 - 520;
            let a = f64::from_bits((next() >> 12) | 0x3ff0_0000_0000_0000) * 2f64.powi(e);
            let b = a
                * f64::from_bits((next() >> 12) | 0x3ff0_0000_0000_0000)
                * 2f64.powi(-((next() % 61) as i32));
            let (x, y) = if k % 2 == 0 { (a, -b) } else { (-b, a) };
            let (h, want) = (super::libm::hypot(x, y), ::libm::hypot(x, y));
            worst = worst.max((h - want).abs() / ulp(want));
            let (xf, yf) = (x as f32, y as f32);
            let (hf, wantf) = (super::libm::hypotf(xf, yf), ::libm::hypotf(xf, yf));
            if wantf.is_finite() && wantf > 0.0 {
                worst_f = worst_f.max(f64::from((hf - wantf).abs() / ulpf(wantf)));
            } else {
                assert_eq!(hf.to_bits(), wantf.to_bits(), "hypotf({xf}, {yf})");
            }
        }
        assert!(worst <= 1.0, "hypot off by {worst} ulp");
        assert!(worst_f <= 1.0, "hypotf off by {worst_f} ulp");
        for (x, y) in [
            (0.0, 0.0),
            (-0.0, 0.0),
            (f64::INFINITY, f64::NAN),
            (f64::NAN, f64::NEG_INFINITY),
            (f64::NAN, 1.0),
            (f64::MAX, f64::MAX),
            (f64::MIN_POSITIVE, 5e-324),
            (1e-310, 0.0),
        ] {
            assert_eq!(
                super::libm::hypot(x, y).to_bits(),
                ::libm::hypot(x, y).to_bits(),
                "hypot({x}, {y})"
            );
        }
    }

    #[test]
    fn sincos_is_libms() {
        for x in [0.3f64, -2.0, 1e6, 1e300] {
            let (s, c) = super::libm::sincos(x);
            assert_eq!(
                (s.to_bits(), c.to_bits()),
                (::libm::sin(x).to_bits(), ::libm::cos(x).to_bits())
            );
        }
    }
}
