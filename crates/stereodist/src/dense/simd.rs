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

/// Sixteen `u16` lanes, passed by value so that LLVM keeps them in one register
/// (an array updated in place through a loop stays on the stack). Each operation is a
/// fully unrolled per-lane loop that the SLP vectoriser turns into one instruction.
#[derive(Clone, Copy)]
#[repr(transparent)]
pub(crate) struct V(pub(crate) [u16; LANES]);

impl V {
    #[inline(always)]
    pub(crate) fn splat(v: u16) -> V {
        V([v; LANES])
    }
    #[inline(always)]
    pub(crate) fn load(s: &[u16], o: usize) -> V {
        V(s[o..o + LANES].try_into().expect("whole chunk"))
    }
    #[inline(always)]
    pub(crate) fn store(self, s: &mut [u16], o: usize) {
        s[o..o + LANES].copy_from_slice(&self.0);
    }
    #[inline(always)]
    fn zip(self, b: V, f: impl Fn(u16, u16) -> u16) -> V {
        let mut r = [0u16; LANES];
        for i in 0..LANES {
            r[i] = f(self.0[i], b.0[i]);
        }
        V(r)
    }
    #[inline(always)]
    pub(crate) fn min(self, b: V) -> V {
        self.zip(b, |x, y| x.min(y))
    }
    #[inline(always)]
    pub(crate) fn add(self, b: V) -> V {
        self.zip(b, |x, y| x.wrapping_add(y))
    }
    #[inline(always)]
    pub(crate) fn sub(self, b: V) -> V {
        self.zip(b, |x, y| x.wrapping_sub(y))
    }
    #[inline(always)]
    pub(crate) fn adds(self, b: V) -> V {
        self.zip(b, |x, y| x.saturating_add(y))
    }
    /// Lanes where `self == b` are 0xffff, others 0.
    #[inline(always)]
    pub(crate) fn eq(self, b: V) -> V {
        self.zip(b, |x, y| if x == y { u16::MAX } else { 0 })
    }
    /// Lanes where `self < b` are 0xffff, others 0.
    #[inline(always)]
    pub(crate) fn lt(self, b: V) -> V {
        self.zip(b, |x, y| if x < y { u16::MAX } else { 0 })
    }
    #[inline(always)]
    pub(crate) fn or(self, b: V) -> V {
        self.zip(b, |x, y| x | y)
    }
    /// `mask ? a : self`, lane by lane (`mask` lanes all ones or all zeros).
    #[inline(always)]
    pub(crate) fn select(self, mask: V, a: V) -> V {
        let mut r = [0u16; LANES];
        for i in 0..LANES {
            r[i] = (a.0[i] & mask.0[i]) | (self.0[i] & !mask.0[i]);
        }
        V(r)
    }
    /// `base, base + 1, …`
    #[inline(always)]
    pub(crate) fn iota(base: u16) -> V {
        let mut r = [0u16; LANES];
        for (i, v) in r.iter_mut().enumerate() {
            *v = base.wrapping_add(i as u16);
        }
        V(r)
    }
    #[inline(always)]
    pub(crate) fn hmin(self) -> u16 {
        let mut m = self.0[0];
        for i in 1..LANES {
            m = m.min(self.0[i]);
        }
        m
    }
    #[inline(always)]
    pub(crate) fn any(self) -> bool {
        self.0.iter().fold(0u16, |a, &x| a | x) != 0
    }
}
