//! Run-time choice between a plain and an AVX2 build of the hot loops, on stable Rust.
//!
//! The default x86-64 target only assumes SSE2 (8 `u16` lanes); nearly every machine
//! that runs this has AVX2 (16 lanes), which roughly halves the time of the hot loops.
//! [`simd_fn!`] writes a function's body once and compiles it twice: as an
//! `#[inline(always)]` inner function, called directly, and inlined into a
//! `#[target_feature(enable = "avx2")]` wrapper that is called when the CPU has AVX2
//! (what the `multiversion` crate does; 20 lines do not justify a dependency). That
//! suits loops over slices, which LLVM vectorises by itself. The kernels that work in
//! registers (SGM's paths, the winner-takes-all) go through [`lanes_fn!`] instead:
//! they are generic over a vector type, [`Lanes`] and its byte companion [`Bytes`],
//! with a portable array implementation and an AVX2 one written with `std::arch`
//! intrinsics, because LLVM turns the array versions of comparisons and selects into
//! scalar code. Everything the bodies call must be `#[inline(always)]` so that it is
//! compiled with the wrapper's features.

// Per-lane loops over fixed-size arrays are the point of the portable vectors below:
// they unroll into one SIMD instruction each, which iterator chains obscure.
#![allow(clippy::needless_range_loop)]

/// Defines `fn NAME(args) -> ret { body }` with a plain and an AVX2 build, the AVX2 one
/// taken when the CPU has it. Arguments must be plain identifiers; no generics.
macro_rules! simd_fn {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$meta])*
        #[allow(clippy::too_many_arguments)]
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn inner($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,popcnt,bmi1,bmi2,lzcnt")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                    inner($($arg),*)
                }
                if $crate::dense::simd::has_avx2() {
                    // SAFETY: the CPU supports every feature `avx2` was compiled for.
                    return unsafe { avx2($($arg),*) };
                }
            }
            inner($($arg),*)
        }
    };
}
pub(crate) use simd_fn;

/// True when the CPU has AVX2 and POPCNT (cached by the standard library after the
/// first call).
#[inline]
pub(crate) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2")
            && std::is_x86_feature_detected!("popcnt")
            && std::is_x86_feature_detected!("bmi1")
            && std::is_x86_feature_detected!("bmi2")
            && std::is_x86_feature_detected!("lzcnt")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Lanes of the chunks the disparity axis is cut into: 16 `u16` fill an AVX2 register
/// (two SSE2 ones).
pub(crate) const LANES: usize = 16;

/// Sixteen `u16` lanes and the operations the kernels need. Kernels are generic over
/// it and instantiated twice by [`lanes_fn!`]: with [`V`] (portable arrays, which LLVM
/// turns into SSE2 or better) and, on x86-64 CPUs that have it, with [`A`] (AVX2
/// intrinsics). The portable build vectorises the arithmetic well but scalarises
/// comparisons and selects, hence the explicit AVX2 one.
pub(crate) trait Lanes: Copy {
    /// Thirty-two `u8` lanes: the same register width, twice the lanes.
    type B: Bytes<Self>;
    fn splat(v: u16) -> Self;
    /// `s[o..o + 16]`; panics when out of range, like slice indexing.
    fn load(s: &[u16], o: usize) -> Self;
    fn store(self, s: &mut [u16], o: usize);
    fn min(self, b: Self) -> Self;
    /// Wrapping.
    fn add(self, b: Self) -> Self;
    /// All ones where `self == b`.
    fn eq(self, b: Self) -> Self;
    /// All ones where `self < b` (unsigned).
    fn lt(self, b: Self) -> Self;
    fn or(self, b: Self) -> Self;
    fn and(self, b: Self) -> Self;
    fn shl6(self) -> Self;
    fn shr6(self) -> Self;
    /// `mask ? a : self` per lane; `mask` lanes are all ones or all zeros.
    fn select(self, mask: Self, a: Self) -> Self;
    /// `base, base + 1, …, base + 15` (wrapping).
    fn iota(base: u16) -> Self;
    fn hmin(self) -> u16;
    fn max(self, b: Self) -> Self;
    /// Wrapping.
    fn sub(self, b: Self) -> Self;
    /// All ones where `self < b` as `i16`: one instruction where [`Lanes::lt`] takes
    /// three, for values known to stay below `0x8000`.
    fn lts(self, b: Self) -> Self;
    /// `[before[15], self[0], …, self[14]]`.
    fn shift_up(self, before: Self) -> Self;
    /// The lowest lane of `self` and, among the lanes that hold it, the lowest of
    /// `keys`: one reduction of 32-bit `value · 2¹⁶ + key` where two `hmin` in a row
    /// would take twice the latency.
    fn argmin(self, keys: Self) -> (u16, u16);
}

/// Thirty-two `u8` lanes, the byte companion of a [`Lanes`] type `W`.
pub(crate) trait Bytes<W>: Copy {
    fn splat(v: u8) -> Self;
    /// `s[o..o + 32]`; panics when out of range.
    fn load(s: &[u8], o: usize) -> Self;
    fn store(self, s: &mut [u8], o: usize);
    fn min(self, b: Self) -> Self;
    /// Saturating.
    fn adds(self, b: Self) -> Self;
    /// Wrapping.
    fn sub(self, b: Self) -> Self;
    fn hmin(self) -> u8;
    /// `[before[31], self[0], …, self[30]]`.
    fn shift_up(self, before: Self) -> Self;
    /// `[self[1], …, self[31], after[0]]`.
    fn shift_down(self, after: Self) -> Self;
    /// Lanes 0..16 and 16..32 as `u16`.
    fn widen(self) -> (W, W);
    /// The inverse of `widen`, saturating each `u16` to 255.
    fn narrow(lo: W, hi: W) -> Self;
    /// `self + b` as `u16`, in an order of lanes of the implementation's choosing,
    /// the same for [`Bytes::widen_raw`]; [`Bytes::unraw`] brings it to that of
    /// `widen`. Sums of several paths are made in this order and put back once.
    fn sum_raw(self, b: Self) -> (W, W);
    /// `widen` in the order of [`Bytes::sum_raw`].
    fn widen_raw(self) -> (W, W);
    /// From the order of [`Bytes::sum_raw`] to that of `widen`.
    fn unraw(lo: W, hi: W) -> (W, W);
}

/// Lanes of a [`Bytes`] vector.
pub(crate) const BYTES: usize = 2 * LANES;

/// Thirty-two `u8` lanes as an array.
#[derive(Clone, Copy)]
#[repr(transparent)]
pub(crate) struct B8(pub(crate) [u8; BYTES]);

impl B8 {
    #[inline(always)]
    fn zip(self, b: B8, f: impl Fn(u8, u8) -> u8) -> B8 {
        let mut r = [0u8; BYTES];
        for i in 0..BYTES {
            r[i] = f(self.0[i], b.0[i]);
        }
        B8(r)
    }
}

impl Bytes<V> for B8 {
    #[inline(always)]
    fn splat(v: u8) -> B8 {
        B8([v; BYTES])
    }
    #[inline(always)]
    fn load(s: &[u8], o: usize) -> B8 {
        B8(s[o..o + BYTES].try_into().expect("whole chunk"))
    }
    #[inline(always)]
    fn store(self, s: &mut [u8], o: usize) {
        s[o..o + BYTES].copy_from_slice(&self.0);
    }
    #[inline(always)]
    fn min(self, b: B8) -> B8 {
        self.zip(b, |x, y| x.min(y))
    }
    #[inline(always)]
    fn adds(self, b: B8) -> B8 {
        self.zip(b, |x, y| x.saturating_add(y))
    }
    #[inline(always)]
    fn sub(self, b: B8) -> B8 {
        self.zip(b, |x, y| x.wrapping_sub(y))
    }
    #[inline(always)]
    fn hmin(self) -> u8 {
        let mut m = self.0[0];
        for i in 1..BYTES {
            m = m.min(self.0[i]);
        }
        m
    }
    #[inline(always)]
    fn shift_up(self, before: B8) -> B8 {
        let mut r = [0u8; BYTES];
        r[0] = before.0[BYTES - 1];
        r[1..].copy_from_slice(&self.0[..BYTES - 1]);
        B8(r)
    }
    #[inline(always)]
    fn shift_down(self, after: B8) -> B8 {
        let mut r = [0u8; BYTES];
        r[..BYTES - 1].copy_from_slice(&self.0[1..]);
        r[BYTES - 1] = after.0[0];
        B8(r)
    }
    #[inline(always)]
    fn widen(self) -> (V, V) {
        let mut lo = [0u16; LANES];
        let mut hi = [0u16; LANES];
        for i in 0..LANES {
            lo[i] = self.0[i] as u16;
            hi[i] = self.0[i + LANES] as u16;
        }
        (V(lo), V(hi))
    }
    #[inline(always)]
    fn narrow(lo: V, hi: V) -> B8 {
        let mut r = [0u8; BYTES];
        for i in 0..LANES {
            r[i] = lo.0[i].min(255) as u8;
            r[i + LANES] = hi.0[i].min(255) as u8;
        }
        B8(r)
    }
    #[inline(always)]
    fn sum_raw(self, b: B8) -> (V, V) {
        let ((a_lo, a_hi), (b_lo, b_hi)) = (self.widen(), b.widen());
        (a_lo.add(b_lo), a_hi.add(b_hi))
    }
    #[inline(always)]
    fn widen_raw(self) -> (V, V) {
        self.widen()
    }
    #[inline(always)]
    fn unraw(lo: V, hi: V) -> (V, V) {
        (lo, hi)
    }
}

/// Sixteen `u16` lanes as an array, passed by value so that LLVM keeps them in
/// registers; each operation is a fully unrolled per-lane loop.
#[derive(Clone, Copy)]
#[repr(transparent)]
pub(crate) struct V(pub(crate) [u16; LANES]);

impl V {
    #[inline(always)]
    fn zip(self, b: V, f: impl Fn(u16, u16) -> u16) -> V {
        let mut r = [0u16; LANES];
        for i in 0..LANES {
            r[i] = f(self.0[i], b.0[i]);
        }
        V(r)
    }
}

impl Lanes for V {
    type B = B8;
    #[inline(always)]
    fn splat(v: u16) -> V {
        V([v; LANES])
    }
    #[inline(always)]
    fn load(s: &[u16], o: usize) -> V {
        V(s[o..o + LANES].try_into().expect("whole chunk"))
    }
    #[inline(always)]
    fn store(self, s: &mut [u16], o: usize) {
        s[o..o + LANES].copy_from_slice(&self.0);
    }
    #[inline(always)]
    fn min(self, b: V) -> V {
        self.zip(b, |x, y| x.min(y))
    }
    #[inline(always)]
    fn add(self, b: V) -> V {
        self.zip(b, |x, y| x.wrapping_add(y))
    }
    #[inline(always)]
    fn eq(self, b: V) -> V {
        self.zip(b, |x, y| if x == y { u16::MAX } else { 0 })
    }
    #[inline(always)]
    fn lt(self, b: V) -> V {
        self.zip(b, |x, y| if x < y { u16::MAX } else { 0 })
    }
    #[inline(always)]
    fn or(self, b: V) -> V {
        self.zip(b, |x, y| x | y)
    }
    #[inline(always)]
    fn and(self, b: V) -> V {
        self.zip(b, |x, y| x & y)
    }
    #[inline(always)]
    fn shl6(self) -> V {
        self.zip(self, |x, _| x << 6)
    }
    #[inline(always)]
    fn shr6(self) -> V {
        self.zip(self, |x, _| x >> 6)
    }
    #[inline(always)]
    fn select(self, mask: V, a: V) -> V {
        let mut r = [0u16; LANES];
        for i in 0..LANES {
            r[i] = (a.0[i] & mask.0[i]) | (self.0[i] & !mask.0[i]);
        }
        V(r)
    }
    #[inline(always)]
    fn iota(base: u16) -> V {
        let mut r = [0u16; LANES];
        for (i, v) in r.iter_mut().enumerate() {
            *v = base.wrapping_add(i as u16);
        }
        V(r)
    }
    #[inline(always)]
    fn hmin(self) -> u16 {
        let mut m = self.0[0];
        for i in 1..LANES {
            m = m.min(self.0[i]);
        }
        m
    }
    #[inline(always)]
    fn max(self, b: V) -> V {
        self.zip(b, |x, y| x.max(y))
    }
    #[inline(always)]
    fn sub(self, b: V) -> V {
        self.zip(b, |x, y| x.wrapping_sub(y))
    }
    #[inline(always)]
    fn lts(self, b: V) -> V {
        self.zip(b, |x, y| if (x as i16) < (y as i16) { u16::MAX } else { 0 })
    }
    #[inline(always)]
    fn shift_up(self, before: V) -> V {
        let mut r = [0u16; LANES];
        r[0] = before.0[LANES - 1];
        r[1..].copy_from_slice(&self.0[..LANES - 1]);
        V(r)
    }
    #[inline(always)]
    fn argmin(self, keys: V) -> (u16, u16) {
        let mut m = u32::MAX;
        for i in 0..LANES {
            m = m.min((self.0[i] as u32) << 16 | keys.0[i] as u32);
        }
        ((m >> 16) as u16, m as u16)
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use avx2::A;

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Bytes, Lanes, BYTES, LANES};
    use std::arch::x86_64::*;

    /// Thirty-two `u8` lanes in one AVX2 register; used only as [`A`] is.
    #[derive(Clone, Copy)]
    pub(crate) struct A8(__m256i);

    impl Bytes<A> for A8 {
        #[inline(always)]
        fn splat(v: u8) -> A8 {
            unsafe { A8(_mm256_set1_epi8(v as i8)) }
        }
        #[inline(always)]
        fn load(s: &[u8], o: usize) -> A8 {
            let s = &s[o..o + BYTES];
            // SAFETY: `s` holds 32 bytes; unaligned loads are allowed.
            unsafe { A8(_mm256_loadu_si256(s.as_ptr() as *const __m256i)) }
        }
        #[inline(always)]
        fn store(self, s: &mut [u8], o: usize) {
            let s = &mut s[o..o + BYTES];
            // SAFETY: as in `load`.
            unsafe { _mm256_storeu_si256(s.as_mut_ptr() as *mut __m256i, self.0) }
        }
        #[inline(always)]
        fn min(self, b: A8) -> A8 {
            unsafe { A8(_mm256_min_epu8(self.0, b.0)) }
        }
        #[inline(always)]
        fn adds(self, b: A8) -> A8 {
            unsafe { A8(_mm256_adds_epu8(self.0, b.0)) }
        }
        #[inline(always)]
        fn sub(self, b: A8) -> A8 {
            unsafe { A8(_mm256_sub_epi8(self.0, b.0)) }
        }
        #[inline(always)]
        fn hmin(self) -> u8 {
            unsafe {
                let m = _mm_min_epu8(
                    _mm256_castsi256_si128(self.0),
                    _mm256_extracti128_si256::<1>(self.0),
                );
                // Bytes → u16 pairs: the minimum of the two bytes of each pair.
                let m = _mm_min_epu8(m, _mm_srli_epi16::<8>(m));
                let m = _mm_and_si128(m, _mm_set1_epi16(0xff));
                _mm_extract_epi16::<0>(_mm_minpos_epu16(m)) as u8
            }
        }
        #[inline(always)]
        fn shift_up(self, before: A8) -> A8 {
            unsafe {
                // [before.hi, self.lo], then per 128-bit half (self : t) >> 15 bytes.
                let t = _mm256_permute2x128_si256::<0x03>(self.0, before.0);
                A8(_mm256_alignr_epi8::<15>(self.0, t))
            }
        }
        #[inline(always)]
        fn shift_down(self, after: A8) -> A8 {
            unsafe {
                // [self.hi, after.lo], then per 128-bit half (t : self) >> 1 byte.
                let t = _mm256_permute2x128_si256::<0x21>(self.0, after.0);
                A8(_mm256_alignr_epi8::<1>(t, self.0))
            }
        }
        #[inline(always)]
        fn widen(self) -> (A, A) {
            unsafe {
                (
                    A(_mm256_cvtepu8_epi16(_mm256_castsi256_si128(self.0))),
                    A(_mm256_cvtepu8_epi16(_mm256_extracti128_si256::<1>(self.0))),
                )
            }
        }
        #[inline(always)]
        fn narrow(lo: A, hi: A) -> A8 {
            unsafe {
                // packus interleaves the 128-bit halves; put them back in order.
                let p = _mm256_packus_epi16(lo.0, hi.0);
                A8(_mm256_permute4x64_epi64::<0xd8>(p))
            }
        }
        /// Lanes `0..8, 16..24` and `8..16, 24..32`: byte pairs interleaved within
        /// each 128-bit half and added by `maddubs` (a sum ≤ 510 does not saturate),
        /// two shuffles for two paths where `widen` takes three for one.
        #[inline(always)]
        fn sum_raw(self, b: A8) -> (A, A) {
            unsafe {
                let ones = _mm256_set1_epi8(1);
                (
                    A(_mm256_maddubs_epi16(
                        _mm256_unpacklo_epi8(self.0, b.0),
                        ones,
                    )),
                    A(_mm256_maddubs_epi16(
                        _mm256_unpackhi_epi8(self.0, b.0),
                        ones,
                    )),
                )
            }
        }
        #[inline(always)]
        fn widen_raw(self) -> (A, A) {
            unsafe {
                let z = _mm256_setzero_si256();
                (
                    A(_mm256_unpacklo_epi8(self.0, z)),
                    A(_mm256_unpackhi_epi8(self.0, z)),
                )
            }
        }
        #[inline(always)]
        fn unraw(lo: A, hi: A) -> (A, A) {
            unsafe {
                (
                    A(_mm256_permute2x128_si256::<0x20>(lo.0, hi.0)),
                    A(_mm256_permute2x128_si256::<0x31>(lo.0, hi.0)),
                )
            }
        }
    }

    /// Sixteen `u16` lanes in one AVX2 register.
    ///
    /// Only ever instantiated by [`lanes_fn!`](super::lanes_fn) inside its
    /// `#[target_feature(enable = "avx2")]` function, after the CPU was found to have
    /// AVX2; that is what makes the `unsafe` blocks below sound. The methods are
    /// `#[inline(always)]`, so they are compiled into that function with its features.
    #[derive(Clone, Copy)]
    pub(crate) struct A(__m256i);

    impl Lanes for A {
        type B = A8;
        #[inline(always)]
        fn splat(v: u16) -> A {
            unsafe { A(_mm256_set1_epi16(v as i16)) }
        }
        #[inline(always)]
        fn load(s: &[u16], o: usize) -> A {
            let s = &s[o..o + LANES];
            // SAFETY: `s` holds 16 `u16`, 32 bytes; unaligned loads are allowed.
            unsafe { A(_mm256_loadu_si256(s.as_ptr() as *const __m256i)) }
        }
        #[inline(always)]
        fn store(self, s: &mut [u16], o: usize) {
            let s = &mut s[o..o + LANES];
            // SAFETY: as in `load`.
            unsafe { _mm256_storeu_si256(s.as_mut_ptr() as *mut __m256i, self.0) }
        }
        #[inline(always)]
        fn min(self, b: A) -> A {
            unsafe { A(_mm256_min_epu16(self.0, b.0)) }
        }
        #[inline(always)]
        fn add(self, b: A) -> A {
            unsafe { A(_mm256_add_epi16(self.0, b.0)) }
        }
        #[inline(always)]
        fn eq(self, b: A) -> A {
            unsafe { A(_mm256_cmpeq_epi16(self.0, b.0)) }
        }
        #[inline(always)]
        fn lt(self, b: A) -> A {
            // Unsigned comparison by flipping the sign bits into a signed one.
            unsafe {
                let s = _mm256_set1_epi16(i16::MIN);
                A(_mm256_cmpgt_epi16(
                    _mm256_xor_si256(b.0, s),
                    _mm256_xor_si256(self.0, s),
                ))
            }
        }
        #[inline(always)]
        fn or(self, b: A) -> A {
            unsafe { A(_mm256_or_si256(self.0, b.0)) }
        }
        #[inline(always)]
        fn and(self, b: A) -> A {
            unsafe { A(_mm256_and_si256(self.0, b.0)) }
        }
        #[inline(always)]
        fn shl6(self) -> A {
            unsafe { A(_mm256_slli_epi16::<6>(self.0)) }
        }
        #[inline(always)]
        fn shr6(self) -> A {
            unsafe { A(_mm256_srli_epi16::<6>(self.0)) }
        }
        #[inline(always)]
        fn select(self, mask: A, a: A) -> A {
            unsafe { A(_mm256_blendv_epi8(self.0, a.0, mask.0)) }
        }
        #[inline(always)]
        fn iota(base: u16) -> A {
            unsafe {
                A(_mm256_add_epi16(
                    _mm256_set1_epi16(base as i16),
                    _mm256_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
                ))
            }
        }
        #[inline(always)]
        fn hmin(self) -> u16 {
            unsafe {
                let m = _mm_min_epu16(
                    _mm256_castsi256_si128(self.0),
                    _mm256_extracti128_si256::<1>(self.0),
                );
                _mm_extract_epi16::<0>(_mm_minpos_epu16(m)) as u16
            }
        }
        #[inline(always)]
        fn max(self, b: A) -> A {
            unsafe { A(_mm256_max_epu16(self.0, b.0)) }
        }
        #[inline(always)]
        fn sub(self, b: A) -> A {
            unsafe { A(_mm256_sub_epi16(self.0, b.0)) }
        }
        #[inline(always)]
        fn lts(self, b: A) -> A {
            unsafe { A(_mm256_cmpgt_epi16(b.0, self.0)) }
        }
        #[inline(always)]
        fn argmin(self, keys: A) -> (u16, u16) {
            unsafe {
                // key | value << 16 in 32-bit lanes (their order does not matter)
                let lo = _mm256_unpacklo_epi16(keys.0, self.0);
                let hi = _mm256_unpackhi_epi16(keys.0, self.0);
                let m = _mm256_min_epu32(lo, hi);
                let m = _mm_min_epu32(_mm256_castsi256_si128(m), _mm256_extracti128_si256::<1>(m));
                let m = _mm_min_epu32(m, _mm_shuffle_epi32::<0b01_00_11_10>(m));
                let m = _mm_min_epu32(m, _mm_shuffle_epi32::<0b10_11_00_01>(m));
                let v = _mm_cvtsi128_si32(m) as u32;
                ((v >> 16) as u16, v as u16)
            }
        }
        #[inline(always)]
        fn shift_up(self, before: A) -> A {
            unsafe {
                // [before.hi, self.lo], then per 128-bit half (self : t) >> 14 bytes.
                let t = _mm256_permute2x128_si256::<0x03>(self.0, before.0);
                A(_mm256_alignr_epi8::<14>(self.0, t))
            }
        }
    }
}

/// Defines `fn NAME<L: Lanes>(args) -> ret { body }` (the body uses `L` for its
/// vectors) as a plain function that runs the body with [`A`] in an AVX2 build when
/// the CPU has AVX2, and with [`V`] otherwise.
macro_rules! lanes_fn {
    ($(#[$meta:meta])* $vis:vis fn $name:ident<$l:ident>($($arg:ident : $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$meta])*
        #[allow(clippy::too_many_arguments)]
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn inner<$l: $crate::dense::simd::Lanes>($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,popcnt,bmi1,bmi2,lzcnt")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                    inner::<$crate::dense::simd::A>($($arg),*)
                }
                if $crate::dense::simd::has_avx2() {
                    // SAFETY: the CPU supports every feature `avx2` was compiled for.
                    return unsafe { avx2($($arg),*) };
                }
            }
            inner::<$crate::dense::simd::V>($($arg),*)
        }
    };
}
pub(crate) use lanes_fn;

/// Asks the CPU to bring every cache line of `s` towards L1 ahead of use. The walks
/// that read SGM's volume right to left get no help from the hardware prefetcher.
#[inline(always)]
pub(crate) fn prefetch<T>(s: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let p = s.as_ptr() as *const i8;
        for off in (0..std::mem::size_of_val(s)).step_by(64) {
            // SAFETY: a prefetch never faults, and `p + off` lies inside `s`.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.add(off)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = s;
}
