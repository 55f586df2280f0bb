//! The 8-lane vocabulary of the tile kernels, and how they get the CPU's SIMD width at run time.
//!
//! `wide` fixes its width when the crate is compiled: a build without `-C target-cpu` (what a
//! dependency gets) runs `f32x8` as two SSE halves even on a CPU with AVX2. So the tile phase
//! (rasterization, g-buffer fill, directional shading, encoding) is written once, generic over
//! `F8`/`I8`, and instantiated with `wide`'s types (any CPU, and the only instance off
//! x86-64) and with `avx2`'s 256-bit types. The AVX2 instance is compiled twice, into entry
//! points with `#[target_feature]`: for the AVX2 tier, and for the AVX-512 tier (the same 8
//! lanes, with mask registers and EVEX encodings). [`Simd::level`] picks one at run time from
//! what the CPU has ([`has_avx512`], [`has_avx2`]) and what the options allow. Every
//! operation of the AVX2 types computes the same bits as its `wide` counterpart (the same
//! IEEE operations, the same NaN and out-of-range rules), so the image does not depend on the
//! CPU: the unit tests below check that lane by lane, and `tests/all/simd.rs` frame by frame.
//! The software prefetch hints (`prefetch`, `prefetch_ptr`) live here too.

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Not, Sub};

use wide::{f32x8, i32x8, CmpEq, CmpGt, CmpLt};

/// Lanes per SIMD step: the pixels of one row of an 8 × 8 block, the width of [`F8`] and [`I8`].
pub const LANES: usize = 8;

/// Asks the CPU to start loading the cache line that holds `p`.
#[inline(always)]
pub(crate) fn prefetch_ptr(p: *const u8) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch is only a hint: it never faults, whatever the address, and reads
    // nothing into the program.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>(p.cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// Asks the CPU to start loading `*t` into the cache: its first line, and the second where
/// it is larger than one (which may lie past the object; a prefetch permits that).
#[inline(always)]
pub(crate) fn prefetch<T>(t: &T) {
    let p = (t as *const T).cast::<u8>();
    prefetch_ptr(p);
    if std::mem::size_of::<T>() > 64 {
        prefetch_ptr(p.wrapping_add(64));
    }
}

/// Eight `f32` lanes: the operations the tile kernels use, with `wide::f32x8`'s semantics.
pub(crate) trait F8:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + BitAnd<Output = Self>
    + BitOr<Output = Self>
{
    /// The matching integer lanes.
    type I: I8<F = Self>;
    /// All lanes `v`.
    fn splat(v: f32) -> Self;
    /// From an array, lane 0 first.
    fn new(v: [f32; 8]) -> Self;
    /// The lanes as an array.
    fn to_array(self) -> [f32; 8];
    /// `self < rhs ? rhs : self` per lane.
    fn max(self, rhs: Self) -> Self;
    /// `self > rhs ? rhs : self` per lane.
    fn min(self, rhs: Self) -> Self;
    /// `rhs > self ? rhs : self` per lane: `self` where either is NaN. One `maxps` with the
    /// operands swapped, where [`F8::max`] also takes `rhs` for a NaN `self` (two more
    /// instructions); for a running maximum that starts from a number.
    fn max_over(self, rhs: Self) -> Self;
    /// `self.max(lo).min(hi)` for bounds that are not NaN, which needs none of `max`'s and
    /// `min`'s NaN handling of `rhs` (a blend each, per call).
    fn clamp_num(self, lo: Self, hi: Self) -> Self;
    /// Correctly rounded square root.
    fn sqrt(self) -> Self;
    /// Round to nearest, ties to even (lanes beyond `i32` unchanged).
    fn round(self) -> Self;
    /// Round up to an integer (lanes beyond `2^23` unchanged).
    fn ceil(self) -> Self;
    /// Truncation to `i32`: NaN gives 0, too large gives `i32::MAX`, too small `i32::MIN`.
    fn trunc_int(self) -> Self::I;
    /// [`F8::trunc_int`] of lanes known to lie strictly between `-2^31` and `2^31`, without
    /// its NaN and overflow fix-ups; a lane outside that range (or NaN) gives an unspecified
    /// value.
    fn trunc_int_in_range(self) -> Self::I;
    /// Integer lanes converted (rounded) to `f32`.
    fn from_i32(v: Self::I) -> Self;
    /// Lane mask of `self < rhs` (false for NaN).
    fn cmp_lt(self, rhs: Self) -> Self;
    /// Lane mask of `self > rhs` (false for NaN).
    fn cmp_gt(self, rhs: Self) -> Self;
    /// Lane mask of finite lanes.
    fn is_finite(self) -> Self;
    /// Per lane `t` where the mask `self` is set, else `f`.
    fn blend(self, t: Self, f: Self) -> Self;
    /// `dst` gets `t` in the lanes where the mask `self` is set and keeps the others.
    #[inline(always)]
    fn blend_into(self, t: Self, dst: &mut [f32; 8]) {
        *dst = self.blend(t, Self::new(*dst)).to_array();
    }
    /// The bits as integer lanes.
    fn to_bits(self) -> Self::I;
}

/// Eight `i32` lanes: the operations the tile kernels use, with `wide::i32x8`'s semantics.
pub(crate) trait I8:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + BitAnd<Output = Self>
    + BitOr<Output = Self>
    + Not<Output = Self>
{
    /// The matching float lanes.
    type F: F8<I = Self>;
    /// All lanes `v`.
    fn splat(v: i32) -> Self;
    /// From an array, lane 0 first.
    fn new(v: [i32; 8]) -> Self;
    /// From a `wide` vector (the tile buffers' storage type).
    fn from_wide(v: i32x8) -> Self;
    /// The lanes as an array.
    fn to_array(self) -> [i32; 8];
    /// Shift every lane left by `N` bits.
    fn shl<const N: i32>(self) -> Self;
    /// Eight rows of four values to four vectors: lane `l` of vector `j` is `rows[l][j]`.
    fn transpose(rows: &[[i32; 4]; 8]) -> [Self; 4];
    /// Arithmetic shift right of every lane by `n` (below 32).
    fn shr(self, n: u32) -> Self;
    /// Lane-wise minimum.
    fn min(self, rhs: Self) -> Self;
    /// Lane-wise maximum.
    fn max(self, rhs: Self) -> Self;
    /// Lane mask of `self > rhs`.
    fn cmp_gt(self, rhs: Self) -> Self;
    /// Lane mask of `self < rhs`.
    fn cmp_lt(self, rhs: Self) -> Self;
    /// Lane mask of `self == rhs`.
    fn cmp_eq(self, rhs: Self) -> Self;
    /// Per lane `t` where the mask `self` is set, else `f`.
    fn blend(self, t: Self, f: Self) -> Self;
    /// `dst` gets `t` in the lanes where the mask `self` is set and keeps the others.
    #[inline(always)]
    fn blend_into(self, t: Self, dst: &mut [i32; 8]) {
        *dst = self.blend(t, Self::new(*dst)).to_array();
    }
    /// The lanes' sign bits, lane 0 in bit 0.
    fn move_mask(self) -> u32;
    /// The bits as float lanes.
    fn to_bits(self) -> Self::F;
    /// Any sign bit set.
    #[inline(always)]
    fn any(self) -> bool {
        self.move_mask() != 0
    }
    /// No sign bit set.
    #[inline(always)]
    fn none(self) -> bool {
        self.move_mask() == 0
    }
    /// Every sign bit set.
    #[inline(always)]
    fn all(self) -> bool {
        self.move_mask() == 0xff
    }
}

impl F8 for f32x8 {
    type I = i32x8;
    #[inline(always)]
    fn splat(v: f32) -> Self {
        f32x8::splat(v)
    }
    #[inline(always)]
    fn new(v: [f32; 8]) -> Self {
        f32x8::new(v)
    }
    #[inline(always)]
    fn to_array(self) -> [f32; 8] {
        f32x8::to_array(self)
    }
    #[inline(always)]
    fn max(self, rhs: Self) -> Self {
        f32x8::max(self, rhs)
    }
    #[inline(always)]
    fn min(self, rhs: Self) -> Self {
        f32x8::min(self, rhs)
    }
    #[inline(always)]
    fn max_over(self, rhs: Self) -> Self {
        CmpGt::cmp_gt(rhs, self).blend(rhs, self)
    }
    #[inline(always)]
    fn clamp_num(self, lo: Self, hi: Self) -> Self {
        f32x8::min(f32x8::max(self, lo), hi)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f32x8::sqrt(self)
    }
    #[inline(always)]
    fn round(self) -> Self {
        f32x8::round(self)
    }
    #[inline(always)]
    fn ceil(self) -> Self {
        f32x8::ceil(self)
    }
    #[inline(always)]
    fn trunc_int(self) -> i32x8 {
        f32x8::trunc_int(self)
    }
    #[inline(always)]
    fn trunc_int_in_range(self) -> i32x8 {
        f32x8::trunc_int(self)
    }
    #[inline(always)]
    fn from_i32(v: i32x8) -> Self {
        f32x8::from_i32x8(v)
    }
    #[inline(always)]
    fn cmp_lt(self, rhs: Self) -> Self {
        CmpLt::cmp_lt(self, rhs)
    }
    #[inline(always)]
    fn cmp_gt(self, rhs: Self) -> Self {
        CmpGt::cmp_gt(self, rhs)
    }
    #[inline(always)]
    fn is_finite(self) -> Self {
        f32x8::is_finite(self)
    }
    #[inline(always)]
    fn blend(self, t: Self, f: Self) -> Self {
        f32x8::blend(self, t, f)
    }
    #[inline(always)]
    fn to_bits(self) -> i32x8 {
        bytemuck::cast(self)
    }
}

impl I8 for i32x8 {
    type F = f32x8;
    #[inline(always)]
    fn splat(v: i32) -> Self {
        i32x8::splat(v)
    }
    #[inline(always)]
    fn new(v: [i32; 8]) -> Self {
        i32x8::new(v)
    }
    #[inline(always)]
    fn from_wide(v: i32x8) -> Self {
        v
    }
    #[inline(always)]
    fn to_array(self) -> [i32; 8] {
        i32x8::to_array(self)
    }
    #[inline(always)]
    fn shl<const N: i32>(self) -> Self {
        self << N
    }
    #[inline(always)]
    fn transpose(rows: &[[i32; 4]; 8]) -> [Self; 4] {
        let col = |j: usize| {
            i32x8::new([
                rows[0][j], rows[1][j], rows[2][j], rows[3][j], rows[4][j], rows[5][j], rows[6][j],
                rows[7][j],
            ])
        };
        [col(0), col(1), col(2), col(3)]
    }
    #[inline(always)]
    fn shr(self, n: u32) -> Self {
        self >> n
    }
    #[inline(always)]
    fn min(self, rhs: Self) -> Self {
        i32x8::min(self, rhs)
    }
    #[inline(always)]
    fn max(self, rhs: Self) -> Self {
        i32x8::max(self, rhs)
    }
    #[inline(always)]
    fn cmp_gt(self, rhs: Self) -> Self {
        CmpGt::cmp_gt(self, rhs)
    }
    #[inline(always)]
    fn cmp_lt(self, rhs: Self) -> Self {
        CmpLt::cmp_lt(self, rhs)
    }
    #[inline(always)]
    fn cmp_eq(self, rhs: Self) -> Self {
        CmpEq::cmp_eq(self, rhs)
    }
    #[inline(always)]
    fn blend(self, t: Self, f: Self) -> Self {
        i32x8::blend(self, t, f)
    }
    #[inline(always)]
    fn move_mask(self) -> u32 {
        i32x8::move_mask(self) as u32
    }
    #[inline(always)]
    fn to_bits(self) -> f32x8 {
        bytemuck::cast(self)
    }
}

/// Which instance of the tile kernels a renderer may run (the render option
/// [`crate::RenderOptions::simd`]). Never changes the image, only its speed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Simd {
    /// The widest the CPU has: the AVX-512 tier (AVX-512 F/VL/BW/DQ) where the CPU has it,
    /// else AVX2 (with BMI1/2, LZCNT, POPCNT) where it has that, else `wide`'s compile-time
    /// choice.
    #[default]
    Auto,
    /// At most the AVX2 tier: for tools that do not know AVX-512 (valgrind), and to measure
    /// the AVX-512 tier against it.
    Avx2,
    /// `wide`'s compile-time choice (SSE2 in a default x86-64 build): to measure dispatch.
    Baseline,
}

/// Defines a kernel's entry point: `fn $name(args) -> ret` runs `$kernel::<F>(args)`, an
/// `#[inline(always)]` function generic over the lanes, in the build that `$level` names.
///
/// Off x86-64 there is one build, `wide`'s lanes. On x86-64 the macro adds two
/// `#[target_feature]` functions that instantiate the kernel with the `avx2` module's types: one
/// compiled for the AVX2 tier (the features [`has_avx2`] checks), one for the AVX-512 tier (those
/// of [`has_avx512`]). Everything the kernel inlines is then compiled with those features,
/// which is the point: an intrinsic called out of line would run as baseline code.
///
/// ```text
/// simd::dispatch! {
///     /// Doc of the entry point.
///     pub(crate) fn run_tile(wk: &mut TileWorker, tt: TileTarget<'_>, c: &TileCtx<'_>)
///         = run_tile_v, level: c.level;
/// }
/// ```
macro_rules! dispatch {
    // The level is an expression over the arguments.
    (
        $(#[$meta:meta])*
        $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?
            = $kernel:ident, level: $level:expr;
    ) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            $crate::simd::dispatch!(@call $level, $kernel, ($($arg: $ty),*) $(-> $ret)?)
        }
    };
    // The level is the first argument, which the kernel does not take.
    (
        $(#[$meta:meta])*
        $vis:vis fn $name:ident(level: Level, $($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?
            = $kernel:ident;
    ) => {
        $(#[$meta])*
        $vis fn $name(level: $crate::simd::Level, $($arg: $ty),*) $(-> $ret)? {
            $crate::simd::dispatch!(@call level, $kernel, ($($arg: $ty),*) $(-> $ret)?)
        }
    };
    (@call $level:expr, $kernel:ident, ($($arg:ident: $ty:ty),*) $(-> $ret:ty)?) => {{
        #[cfg(target_arch = "x86_64")]
        {
            /// The kernel compiled for the AVX2 tier.
            ///
            /// # Safety
            /// The CPU must have the features [`crate::simd::has_avx2`] checks.
            #[target_feature(enable = "avx2,bmi1,bmi2,lzcnt,popcnt")]
            unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                $kernel::<$crate::simd::avx2::F>($($arg),*)
            }
            /// The kernel compiled for the AVX-512 tier: the same 8 lanes, with mask registers
            /// and EVEX encodings.
            ///
            /// # Safety
            /// The CPU must have the features [`crate::simd::has_avx512`] checks.
            #[target_feature(
                enable = "avx2,bmi1,bmi2,lzcnt,popcnt,avx512f,avx512vl,avx512bw,avx512dq"
            )]
            unsafe fn avx512($($arg: $ty),*) $(-> $ret)? {
                $kernel::<$crate::simd::avx2::F512>($($arg),*)
            }
            match $level {
                // SAFETY: `Simd::level` returns a level only where `has_avx512()` /
                // `has_avx2()` found every feature its entry point is compiled for.
                $crate::simd::Level::Avx512 => return unsafe { avx512($($arg),*) },
                // SAFETY: as above.
                $crate::simd::Level::Avx2 => return unsafe { avx2($($arg),*) },
                $crate::simd::Level::Baseline => {}
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = $level;
        $kernel::<wide::f32x8>($($arg),*)
    }};
}
pub(crate) use dispatch;

/// The instance of the kernels that runs: what a [`Simd`] choice comes to on this CPU.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Level {
    /// `wide`'s types, compiled for the crate's target (the only level off x86-64).
    Baseline,
    /// The `avx2` module's 256-bit types in functions compiled with AVX2, BMI1/2, LZCNT and
    /// POPCNT.
    Avx2,
    /// The same 256-bit kernels compiled with AVX-512 F/VL/BW/DQ on top: still 8 lanes, but
    /// LLVM may use mask registers for compares and blends, EVEX encodings and 512-bit fills,
    /// and the tile function spills less (the smooth-shaded small scenes gain the most:
    /// `docs/performance.md`, "SIMD tiers").
    Avx512,
}

impl Level {
    /// `baseline`, `avx2` or `avx512`.
    pub fn name(self) -> &'static str {
        match self {
            Level::Baseline => "baseline",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }
}

impl Simd {
    /// All three, `Auto` first.
    pub const ALL: [Simd; 3] = [Simd::Auto, Simd::Avx2, Simd::Baseline];

    /// `auto`, `avx2` or `baseline`.
    pub fn name(self) -> &'static str {
        match self {
            Simd::Auto => "auto",
            Simd::Avx2 => "avx2",
            Simd::Baseline => "baseline",
        }
    }

    /// The level called `name` ([`Simd::name`]), if any.
    pub fn parse(name: &str) -> Option<Simd> {
        Simd::ALL.into_iter().find(|s| s.name() == name)
    }

    /// The level this choice runs on this CPU: never one the CPU lacks.
    pub fn level(self) -> Level {
        match self {
            Simd::Auto if has_avx512() => Level::Avx512,
            Simd::Auto | Simd::Avx2 if has_avx2() => Level::Avx2,
            _ => Level::Baseline,
        }
    }

    /// True if this choice runs the AVX2 kernels (either x86-64 tier) on this CPU.
    pub fn uses_avx2(self) -> bool {
        self.level() != Level::Baseline
    }
}

/// True if this CPU has what the AVX2 tier's functions are compiled for: AVX2, BMI1, BMI2,
/// LZCNT and POPCNT (`std` caches the checks).
#[inline]
pub fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        has!("avx2") && has!("bmi1") && has!("bmi2") && has!("lzcnt") && has!("popcnt")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// True if this CPU has what the AVX-512 tier's functions are compiled for: the AVX2 tier's
/// features and AVX-512 F, VL, BW and DQ.
#[inline]
pub fn has_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        has_avx2() && has!("avx512f") && has!("avx512vl") && has!("avx512bw") && has!("avx512dq")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;

// The one test compares the AVX2 lanes with `wide`'s: x86-64 only.
#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    /// Inputs that probe the corners of each operation: signed zeros, halves (ties), NaN,
    /// infinities, subnormals, values beyond `i32`.
    fn probes() -> Vec<[f32; 8]> {
        let v = [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            2.5,
            -2.5,
            -0.4,
            0.4,
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MIN_POSITIVE / 4.0,
            3e9,
            -3e9,
            2147483648.0,
            -2147483648.0,
            2147483520.0,
            16777217.0,
            1.0 / 3.0,
            -7.25,
            255.49998,
            1e-30,
        ];
        let mut out = Vec::new();
        for s in 0..v.len() {
            out.push(std::array::from_fn(|l| v[(s + l * 5) % v.len()]));
        }
        out
    }

    /// The lanes' bits, every NaN as one pattern: which NaN an operation with two returns
    /// (`NaN + -NaN`) is not specified, and depends on which operand the compiler put first
    /// (it may swap them, `addps` being commutative for it).
    fn bits(v: [f32; 8]) -> [u32; 8] {
        v.map(|l| {
            if l.is_nan() {
                f32::NAN.to_bits()
            } else {
                l.to_bits()
            }
        })
    }

    /// Every operation of a type pair, as bit patterns, for inputs `a` and `b`.
    #[inline(always)]
    fn ops<F: F8>(a: [f32; 8], b: [f32; 8]) -> Vec<[u32; 8]> {
        let (x, y) = (F::new(a), F::new(b));
        let i = |v: F::I| v.to_array().map(|l| l as u32);
        let xi = x.to_bits();
        // Bounds without NaN, as `clamp_num` requires (x may be anything).
        let lo = y.is_finite().blend(y, F::splat(-1.0));
        vec![
            bits((x + y).to_array()),
            bits((x - y).to_array()),
            bits((x * y).to_array()),
            bits((x / y).to_array()),
            bits(x.max(y).to_array()),
            bits(x.min(y).to_array()),
            bits(x.max_over(y).to_array()),
            bits(x.clamp_num(lo, lo.max(F::splat(0.5))).to_array()),
            bits(x.sqrt().to_array()),
            bits(x.round().to_array()),
            bits(x.ceil().to_array()),
            i(x.trunc_int()),
            i(x.clamp_num(F::splat(-1e9), F::splat(1e9))
                .trunc_int_in_range()),
            bits(F::from_i32(xi).to_array()),
            bits(x.cmp_lt(y).to_array()),
            bits(x.cmp_gt(y).to_array()),
            bits(x.is_finite().to_array()),
            bits(x.cmp_lt(y).blend(x, y).to_array()),
            bits((x & y | F::splat(0.25)).to_array()),
            i(xi.cmp_gt(y.to_bits())),
            i(xi.cmp_lt(y.to_bits())),
            i(xi.cmp_eq(y.to_bits()) | !xi),
            i(xi * y.to_bits() + xi.shl::<8>() - I8::splat(3)),
            i(xi.cmp_gt(y.to_bits()).blend(xi, y.to_bits())),
            i(xi.shr(0) + xi.shr(5) + xi.shr(31)),
            i(xi.min(y.to_bits())),
            i(xi.max(y.to_bits())),
            {
                let mut d = b;
                x.cmp_lt(y).blend_into(x, &mut d);
                bits(d)
            },
            {
                let mut d = b.map(|v| v.to_bits() as i32);
                xi.cmp_gt(y.to_bits()).blend_into(xi, &mut d);
                d.map(|l| l as u32)
            },
        ]
        .into_iter()
        .chain(
            F::I::transpose(&std::array::from_fn(|l| {
                [a[l], b[l], a[7 - l], l as f32].map(|v| v.to_bits() as i32)
            }))
            .map(i),
        )
        .chain([[
            xi.move_mask(),
            xi.any() as u32,
            xi.all() as u32,
            xi.none() as u32,
            0,
            0,
            0,
            0,
        ]])
        .collect()
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_lanes_match_wide_to_the_bit() {
        if !has_avx2() {
            eprintln!("no AVX2 here: nothing to compare");
            return;
        }
        let p = probes();
        for a in &p {
            for b in &p {
                let want = ops::<f32x8>(*a, *b);
                // SAFETY: `has_avx2()` returned true above.
                let got = unsafe { avx2::run(|| ops::<avx2::F>(*a, *b)) };
                assert_eq!(got, want, "inputs {a:?} and {b:?}");
                // SAFETY: as above; the AVX-512 tier's type runs on AVX2 (only how the
                // compiler may store differs).
                let got = unsafe { avx2::run(|| ops::<avx2::F512>(*a, *b)) };
                assert_eq!(got, want, "AVX-512 tier's type, inputs {a:?} and {b:?}");
            }
        }
    }
}
