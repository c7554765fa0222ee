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
    /// Activity reporting: a side is active within this, relative (`1e-7`,
    /// `1e-4`).
    const ACTIVE_TOL: Self;
    /// A hard row counts as holding in the least-violation compromise below
    /// this violation, relative (`1e-5`, `1e-2`: ten times what the
    /// compromise misses by at [`RELAX_WEIGHT`](Real::RELAX_WEIGHT)); see
    /// [`crate::eval::RELAXED_TOL`].
    const RELAXED_TOL: Self;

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
    const ACTIVE_TOL: Self = 1e-7;
    const RELAXED_TOL: Self = 1e-5;

    #[inline(always)]
    fn sqrt(self) -> Self {
        libm::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::from_bits(self.to_bits() & !(1u64 << 63))
    }
    #[inline(always)]
    fn floor(self) -> Self {
        libm::floor(self)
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
    const ACTIVE_TOL: Self = 1e-4;
    const RELAXED_TOL: Self = 1e-3;

    #[inline(always)]
    fn sqrt(self) -> Self {
        libm::sqrtf(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f32::from_bits(self.to_bits() & !(1u32 << 31))
    }
    #[inline(always)]
    fn floor(self) -> Self {
        libm::floorf(self)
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
}
