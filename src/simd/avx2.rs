//! 256-bit AVX2 lanes with `wide`'s semantics.
//!
//! Values of these types exist only inside functions compiled with AVX2 enabled (the AVX2 and
//! AVX-512 tiers' entry points), which the dispatcher calls after [`has_avx2`] returned true:
//! that is what makes the intrinsics calls below sound. The types are crate-private, and
//! every kernel taking them is `#[inline(always)]` into such a function.

use std::arch::x86_64::*;
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Not, Sub};

use crate::simd::{F8, I8};

/// Eight `f32` in one AVX register. `MASKED` says that the tier has mask registers
/// (AVX-512), where a blend stored over its own source may become one masked store
/// ([`F8::blend_into`]).
#[derive(Clone, Copy)]
#[repr(transparent)]
pub(crate) struct F<const MASKED: bool = false>(__m256);
/// Eight `i32` in one AVX register; `MASKED` as for [`F`].
#[derive(Clone, Copy)]
#[repr(transparent)]
pub(crate) struct I<const MASKED: bool = false>(__m256i);
/// The AVX-512 tier's lanes: the same operations, with its masked stores.
pub(crate) type F512 = F<true>;

// SAFETY (every `unsafe` block in this module): the intrinsics need AVX/AVX2, which the CPU
// has: values of `F` and `I` are only made inside the AVX2 entry points, which run after
// `has_avx2()` (see the module comment). Loads and stores go through references to arrays
// of the right size, so they stay in bounds.
macro_rules! avx {
    ($e:expr) => {
        unsafe { $e }
    };
}

macro_rules! binop {
    ($t:ident, $tr:ident, $m:ident, $f:ident) => {
        impl<const MASKED: bool> $tr for $t<MASKED> {
            type Output = $t<MASKED>;
            #[inline(always)]
            fn $m(self, rhs: $t<MASKED>) -> $t<MASKED> {
                $t(avx!($f(self.0, rhs.0)))
            }
        }
    };
}
binop!(F, Add, add, _mm256_add_ps);
binop!(F, Sub, sub, _mm256_sub_ps);
binop!(F, Mul, mul, _mm256_mul_ps);
binop!(F, Div, div, _mm256_div_ps);
binop!(F, BitAnd, bitand, _mm256_and_ps);
binop!(F, BitOr, bitor, _mm256_or_ps);
binop!(I, Add, add, _mm256_add_epi32);
binop!(I, Sub, sub, _mm256_sub_epi32);
binop!(I, Mul, mul, _mm256_mullo_epi32);
binop!(I, BitAnd, bitand, _mm256_and_si256);
binop!(I, BitOr, bitor, _mm256_or_si256);

impl<const MASKED: bool> Not for I<MASKED> {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        Self(avx!(_mm256_xor_si256(self.0, _mm256_set1_epi32(-1))))
    }
}

impl<const MASKED: bool> F<MASKED> {
    #[inline(always)]
    fn is_nan(self) -> Self {
        Self(avx!(_mm256_cmp_ps::<_CMP_UNORD_Q>(self.0, self.0)))
    }
}

impl<const MASKED: bool> F8 for F<MASKED> {
    type I = I<MASKED>;
    #[inline(always)]
    fn splat(v: f32) -> Self {
        Self(avx!(_mm256_set1_ps(v)))
    }
    #[inline(always)]
    fn new(v: [f32; 8]) -> Self {
        Self(avx!(_mm256_loadu_ps(v.as_ptr())))
    }
    #[inline(always)]
    fn to_array(self) -> [f32; 8] {
        let mut out = [0.0f32; 8];
        avx!(_mm256_storeu_ps(out.as_mut_ptr(), self.0));
        out
    }
    // `maxps`/`minps` return `rhs` when either lane is NaN; `wide` then takes `self` where
    // `rhs` is NaN. The same two steps here.
    #[inline(always)]
    fn max(self, rhs: Self) -> Self {
        rhs.is_nan()
            .blend(self, Self(avx!(_mm256_max_ps(self.0, rhs.0))))
    }
    #[inline(always)]
    fn min(self, rhs: Self) -> Self {
        rhs.is_nan()
            .blend(self, Self(avx!(_mm256_min_ps(self.0, rhs.0))))
    }
    // `maxps(a, b)` is `a > b ? a : b`.
    #[inline(always)]
    fn max_over(self, rhs: Self) -> Self {
        Self(avx!(_mm256_max_ps(rhs.0, self.0)))
    }
    // With `lo` and `hi` not NaN, `max`'s and `min`'s blends keep what the instructions
    // return.
    #[inline(always)]
    fn clamp_num(self, lo: Self, hi: Self) -> Self {
        Self(avx!(_mm256_min_ps(_mm256_max_ps(self.0, lo.0), hi.0)))
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Self(avx!(_mm256_sqrt_ps(self.0)))
    }
    // `wide`'s SSE2 rounding: convert to i32 (nearest even) and back, keeping lanes the
    // conversion cannot hold (it returns 0x8000_0000 for them). Unlike `roundps` this
    // turns -0.4 into +0.0, so it is copied, not replaced.
    #[inline(always)]
    fn round(self) -> Self {
        let mi = avx!(_mm256_cvtps_epi32(self.0));
        let f = Self(avx!(_mm256_cvtepi32_ps(mi)));
        let out_of_range = I::<MASKED>(mi).cmp_eq(I::splat(i32::MIN)).to_bits();
        out_of_range.blend(self, f)
    }
    #[inline(always)]
    fn ceil(self) -> Self {
        Self(avx!(_mm256_ceil_ps(self.0)))
    }
    #[inline(always)]
    fn trunc_int(self) -> I<MASKED> {
        let non_nan = self & Self(avx!(_mm256_cmp_ps::<_CMP_EQ_OQ>(self.0, self.0)));
        let flip = Self(avx!(_mm256_cmp_ps::<_CMP_GE_OQ>(
            self.0,
            _mm256_set1_ps(2147483648.0)
        )));
        let t = I::<MASKED>(avx!(_mm256_cvttps_epi32(non_nan.0)));
        I::<MASKED>(avx!(_mm256_xor_si256(flip.to_bits().0, t.0)))
    }
    #[inline(always)]
    fn trunc_int_in_range(self) -> I<MASKED> {
        I::<MASKED>(avx!(_mm256_cvttps_epi32(self.0)))
    }
    #[inline(always)]
    fn from_i32(v: I<MASKED>) -> Self {
        Self(avx!(_mm256_cvtepi32_ps(v.0)))
    }
    #[inline(always)]
    fn cmp_lt(self, rhs: Self) -> Self {
        Self(avx!(_mm256_cmp_ps::<_CMP_LT_OQ>(self.0, rhs.0)))
    }
    #[inline(always)]
    fn cmp_gt(self, rhs: Self) -> Self {
        Self(avx!(_mm256_cmp_ps::<_CMP_GT_OQ>(self.0, rhs.0)))
    }
    #[inline(always)]
    fn is_finite(self) -> Self {
        // Exponent bits not all set, as `wide` tests them.
        let exp = I::splat(0xFF00_0000u32 as i32);
        let shifted = self.to_bits().shl::<1>();
        (!(shifted & exp).cmp_eq(exp)).to_bits()
    }
    #[inline(always)]
    fn blend(self, t: Self, f: Self) -> Self {
        Self(avx!(_mm256_blendv_ps(f.0, t.0, self.0)))
    }
    #[inline(always)]
    fn blend_into(self, t: Self, dst: &mut [f32; 8]) {
        let mut v = self.blend(t, F8::new(*dst));
        if !MASKED {
            v.0 = avx!(opaque_ps(v.0));
        }
        *dst = v.to_array();
    }
    #[inline(always)]
    fn to_bits(self) -> I<MASKED> {
        I::<MASKED>(avx!(_mm256_castps_si256(self.0)))
    }
}

impl<const MASKED: bool> I8 for I<MASKED> {
    type F = F<MASKED>;
    #[inline(always)]
    fn splat(v: i32) -> Self {
        Self(avx!(_mm256_set1_epi32(v)))
    }
    #[inline(always)]
    fn new(v: [i32; 8]) -> Self {
        Self(avx!(_mm256_loadu_si256(v.as_ptr().cast())))
    }
    #[inline(always)]
    fn from_wide(v: wide::i32x8) -> Self {
        Self(avx!(_mm256_loadu_si256(v.as_array_ref().as_ptr().cast())))
    }
    #[inline(always)]
    fn to_array(self) -> [i32; 8] {
        let mut out = [0i32; 8];
        avx!(_mm256_storeu_si256(out.as_mut_ptr().cast(), self.0));
        out
    }
    #[inline(always)]
    fn shl<const N: i32>(self) -> Self {
        Self(avx!(_mm256_slli_epi32::<N>(self.0)))
    }
    #[inline(always)]
    fn transpose(rows: &[[i32; 4]; 8]) -> [Self; 4] {
        let row = |l: usize| avx!(_mm_loadu_si128(rows[l].as_ptr().cast()));
        // Rows l and l + 4 in the two halves of one register, then a 4 × 4 transpose in
        // each half.
        let r0 = avx!(_mm256_set_m128i(row(4), row(0)));
        let r1 = avx!(_mm256_set_m128i(row(5), row(1)));
        let r2 = avx!(_mm256_set_m128i(row(6), row(2)));
        let r3 = avx!(_mm256_set_m128i(row(7), row(3)));
        let t0 = avx!(_mm256_unpacklo_epi32(r0, r1));
        let t1 = avx!(_mm256_unpackhi_epi32(r0, r1));
        let t2 = avx!(_mm256_unpacklo_epi32(r2, r3));
        let t3 = avx!(_mm256_unpackhi_epi32(r2, r3));
        [
            Self(avx!(_mm256_unpacklo_epi64(t0, t2))),
            Self(avx!(_mm256_unpackhi_epi64(t0, t2))),
            Self(avx!(_mm256_unpacklo_epi64(t1, t3))),
            Self(avx!(_mm256_unpackhi_epi64(t1, t3))),
        ]
    }
    #[inline(always)]
    fn shr(self, n: u32) -> Self {
        Self(avx!(_mm256_sra_epi32(self.0, _mm_cvtsi32_si128(n as i32))))
    }
    #[inline(always)]
    fn min(self, rhs: Self) -> Self {
        Self(avx!(_mm256_min_epi32(self.0, rhs.0)))
    }
    #[inline(always)]
    fn max(self, rhs: Self) -> Self {
        Self(avx!(_mm256_max_epi32(self.0, rhs.0)))
    }
    #[inline(always)]
    fn cmp_gt(self, rhs: Self) -> Self {
        Self(avx!(_mm256_cmpgt_epi32(self.0, rhs.0)))
    }
    #[inline(always)]
    fn cmp_lt(self, rhs: Self) -> Self {
        Self(avx!(_mm256_cmpgt_epi32(rhs.0, self.0)))
    }
    #[inline(always)]
    fn cmp_eq(self, rhs: Self) -> Self {
        Self(avx!(_mm256_cmpeq_epi32(self.0, rhs.0)))
    }
    #[inline(always)]
    fn blend(self, t: Self, f: Self) -> Self {
        Self(avx!(_mm256_blendv_epi8(f.0, t.0, self.0)))
    }
    #[inline(always)]
    fn blend_into(self, t: Self, dst: &mut [i32; 8]) {
        let mut v = self.blend(t, I8::new(*dst));
        if !MASKED {
            v.0 = avx!(_mm256_castps_si256(opaque_ps(_mm256_castsi256_ps(v.0))));
        }
        *dst = v.to_array();
    }
    #[inline(always)]
    fn move_mask(self) -> u32 {
        avx!(_mm256_movemask_ps(_mm256_castsi256_ps(self.0))) as u32
    }
    #[inline(always)]
    fn to_bits(self) -> F<MASKED> {
        F::<MASKED>(avx!(_mm256_castsi256_ps(self.0)))
    }
}

// The AVX2 tier's `blend_into`: LLVM turns a blend stored over the memory it loaded into
// `vmaskmovps`, which AMD's cores before Zen 4 run as microcode, slow enough to dominate a
// small scene's frame there. An empty `asm!` between the blend and the store hides the
// pattern and keeps a blend and a plain store (about as fast as the masked store on Intel).
// The AVX-512 tier keeps its masked stores, which use the mask registers on every CPU that
// has them.
#[target_feature(enable = "avx")]
#[inline]
fn opaque_ps(mut v: __m256) -> __m256 {
    // SAFETY: the assembly is empty: it neither reads nor writes memory or flags, and
    // hands `v` back unchanged in the same register.
    unsafe {
        std::arch::asm!("/* {0} */", inout(ymm_reg) v, options(pure, nomem, nostack, preserves_flags))
    };
    v
}

/// Runs `f` with AVX2 enabled for everything inlined into it (the tests' entry point).
///
/// # Safety
/// The CPU must support AVX2 ([`super::has_avx2`]).
#[cfg(test)]
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn run<R>(f: impl FnOnce() -> R) -> R {
    f()
}
