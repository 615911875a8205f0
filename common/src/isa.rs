//! Which instruction set the tracer's loop runs as: the baseline, AVX2 with FMA, or AVX-512, the widest the CPU has.
//!
//! The release build targets baseline x86-64 (SSE2: two f64 lanes), so its
//! binaries run on any x86-64 machine. The tracer's loop is compiled twice
//! more: with AVX2 and FMA enabled (four f64 lanes, used first of all by the
//! sphere pass of [`crate::shape_batch`]), and with AVX-512 as well (eight
//! lanes and mask registers: the gilded room's 8 spheres in one register).
//! [`Isa::run`] picks the widest copy the running CPU has (README, "The
//! sphere pass at a fixed width, and an AVX2 copy of the tracer" and "An
//! AVX-512 copy of the tracer", has what each gains).
//!
//! Every copy computes the same f64 results bit for bit: Rust never fuses a
//! multiply and an add unless the code asks (this code does not), and every
//! other operation is IEEE-exact in any of these instruction sets. The test
//! `isa::every_copy_traces_the_baselines_histograms` (in `tests/it`) checks
//! it on the machine it runs on, and the digest tests pin the baseline's
//! results.
//!
//! [`Isa::run_apart`] compiles a part the loop calls out of line (the BVH's
//! traversal, [`crate::aggregate::Aggregate`]) as a function of its own per
//! instruction set: inlined into the loop it had made the gilded room's
//! tracing slower (README, "The BVH's traversal in the wider copies of the
//! tracer").
//!
//! This file holds the workspace's only `unsafe`: calling a wider copy,
//! which is sound only on a CPU that has its features, and an [`Isa::Avx2`]
//! or [`Isa::Avx512`] is only made after checking them.

/// An instruction set the tracer's loop is compiled for (a closed set).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// What the build targets (x86-64: SSE2).
    Baseline,
    /// AVX2 and FMA (x86-64-v3 CPUs: Intel since 2013, AMD since 2015).
    #[cfg(target_arch = "x86_64")]
    Avx2 {
        /// Private: only [`Isa::avx2`] makes one, after checking the CPU.
        _checked: Checked,
    },
    /// AVX-512 (F, VL, DQ, BW, CD) with AVX2 and FMA (x86-64-v4 CPUs).
    #[cfg(target_arch = "x86_64")]
    Avx512 {
        /// Private: only [`Isa::avx512`] makes one, after checking the CPU.
        _checked: Checked,
    },
}

/// The baseline: what an empty aggregate (`Default`) traverses with.
impl Default for Isa {
    fn default() -> Isa {
        Isa::Baseline
    }
}

/// Proof that the running CPU was checked for the features of its copy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Checked(());

impl Isa {
    /// The widest instruction set of this list the running CPU has (checked once, then cached by std).
    pub fn best() -> Isa {
        Isa::avx512().or_else(Isa::avx2).unwrap_or(Isa::Baseline)
    }

    /// AVX-512 F, VL, DQ, BW and CD with AVX2 and FMA, if the running CPU has them all.
    pub fn avx512() -> Option<Isa> {
        #[cfg(target_arch = "x86_64")]
        if Isa::avx2().is_some()
            && std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512cd")
        {
            return Some(Isa::Avx512 { _checked: Checked(()) });
        }
        None
    }

    /// AVX2 with FMA, if the running CPU has both.
    pub fn avx2() -> Option<Isa> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            return Some(Isa::Avx2 { _checked: Checked(()) });
        }
        None
    }

    /// The instruction set of that [`Isa::name`], if this CPU has it
    /// (benchmarks choose a copy by name).
    pub fn named(name: &str) -> Result<Isa, String> {
        match name {
            "baseline" => Ok(Isa::Baseline),
            "avx2" => Isa::avx2().ok_or_else(|| "this CPU has no AVX2 and FMA".to_string()),
            "avx512" => Isa::avx512().ok_or_else(|| "this CPU has no AVX-512 (F, VL, DQ, BW, CD)".to_string()),
            other => Err(format!("unknown instruction set {other:?}: baseline, avx2 or avx512")),
        }
    }

    /// The name used in logs and benchmarks.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Baseline => "baseline",
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 { .. } => "avx2",
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 { .. } => "avx512",
        }
    }

    /// Runs `f` compiled for this instruction set as a function of its own,
    /// never inlined into the caller: for a part of the tracer that the
    /// loop's copies call out of line (the BVH's traversal), so that part
    /// runs with the wide instructions too without growing the loop (README,
    /// "The BVH's traversal in the wider copies of the tracer"). This
    /// function is baseline code, so [`Isa::run`]'s wider copy cannot be
    /// inlined into it and stays a function of its own, holding `f`.
    #[inline(never)]
    pub fn run_apart<R>(self, f: impl FnOnce() -> R) -> R {
        self.run(f)
    }

    /// Runs `f` compiled for this instruction set. `f` and what it inlines
    /// (the tracer's hot functions are `#[inline(always)]` for this) take
    /// the instruction set; calls it does not inline run as the baseline.
    #[inline(always)]
    pub fn run<R>(self, f: impl FnOnce() -> R) -> R {
        match self {
            Isa::Baseline => f(),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 { .. } => {
                #[allow(unsafe_code)]
                // SAFETY: an `Isa::Avx2` exists only where `Isa::avx2` found
                // the CPU to have AVX2 and FMA, the features `run_avx2` enables.
                unsafe {
                    run_avx2(f)
                }
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 { .. } => {
                #[allow(unsafe_code)]
                // SAFETY: an `Isa::Avx512` exists only where `Isa::avx512`
                // found the CPU to have every feature `run_avx512` enables.
                unsafe {
                    run_avx512(f)
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,avx2,fma")]
#[inline]
fn run_avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,avx2,fma,avx512f,avx512vl,avx512dq,avx512bw,avx512cd")]
#[inline]
fn run_avx512<R>(f: impl FnOnce() -> R) -> R {
    f()
}
