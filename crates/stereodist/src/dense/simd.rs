//! Run-time choice between a plain and an AVX2 build of the hot loops, on stable Rust.
//!
//! The default x86-64 target only assumes SSE2 (8 `u16` lanes); nearly every machine
//! that runs this has AVX2 (16 lanes), which roughly halves the time of the
//! aggregation loops. [`simd_fn!`] writes a function's body once and compiles it
//! twice: as an `#[inline(always)]` inner function, called directly, and inlined into
//! a `#[target_feature(enable = "avx2")]` wrapper that is called when the CPU has
//! AVX2. This is what the `multiversion` crate does; 20 lines do not justify a
//! dependency. Everything the body calls in its inner loops must be
//! `#[inline(always)]` so that it is compiled with the wrapper's features too.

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
    fn splat(v: u16) -> Self;
    /// `s[o..o + 16]`; panics when out of range, like slice indexing.
    fn load(s: &[u16], o: usize) -> Self;
    fn store(self, s: &mut [u16], o: usize);
    fn min(self, b: Self) -> Self;
    /// Wrapping.
    fn add(self, b: Self) -> Self;
    /// Wrapping.
    fn sub(self, b: Self) -> Self;
    /// Saturating.
    fn adds(self, b: Self) -> Self;
    /// All ones where `self == b`.
    fn eq(self, b: Self) -> Self;
    /// All ones where `self < b` (unsigned).
    fn lt(self, b: Self) -> Self;
    fn or(self, b: Self) -> Self;
    /// `mask ? a : self` per lane; `mask` lanes are all ones or all zeros.
    fn select(self, mask: Self, a: Self) -> Self;
    /// `base, base + 1, …, base + 15` (wrapping).
    fn iota(base: u16) -> Self;
    fn hmin(self) -> u16;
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
    fn sub(self, b: V) -> V {
        self.zip(b, |x, y| x.wrapping_sub(y))
    }
    #[inline(always)]
    fn adds(self, b: V) -> V {
        self.zip(b, |x, y| x.saturating_add(y))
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
}

#[cfg(target_arch = "x86_64")]
pub(crate) use avx2::A;

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Lanes, LANES};
    use std::arch::x86_64::*;

    /// Sixteen `u16` lanes in one AVX2 register.
    ///
    /// Only ever instantiated by [`lanes_fn!`](super::lanes_fn) inside its
    /// `#[target_feature(enable = "avx2")]` function, after the CPU was found to have
    /// AVX2; that is what makes the `unsafe` blocks below sound. The methods are
    /// `#[inline(always)]`, so they are compiled into that function with its features.
    #[derive(Clone, Copy)]
    pub(crate) struct A(__m256i);

    impl Lanes for A {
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
        fn sub(self, b: A) -> A {
            unsafe { A(_mm256_sub_epi16(self.0, b.0)) }
        }
        #[inline(always)]
        fn adds(self, b: A) -> A {
            unsafe { A(_mm256_adds_epu16(self.0, b.0)) }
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
