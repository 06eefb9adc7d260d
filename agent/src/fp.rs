//! Flush-to-zero for the network's float arithmetic.
//!
//! Training drives the weights of idle units (and Adam's second moments) towards zero until they
//! are subnormal, and on x86 every multiply-add with a subnormal operand takes a microcode
//! assist of ~100 cycles: measured here, 30 % of the coverage-2d network's weights were
//! subnormal after 16,000 learner steps, the search had slowed ~5× and learning ~2×. PyTorch
//! (`set_flush_denormal`) and TensorFlow (by default on CPU) flush them the same way.

/// Treat subnormal inputs as zero and flush subnormal results to zero (x86-64 MXCSR DAZ + FTZ;
/// aarch64 FPCR.FZ) on the calling thread and on every thread of the current rayon pool.
///
/// Called before a learner or a policy first computes (`Learner::new`, `Player::load`) and by
/// the CLI at startup, so a process computes in one mode on all its threads: results stay the
/// same for any thread count. On a pool thread that flushes already (its pool was set), it
/// returns at once: a broadcast from inside a pool waits for every thread, and the waiting
/// worker would start other queued work on its stack meanwhile (an evaluation loading a policy
/// per episode nested one episode per load).
pub fn flush_denormals() {
    if rayon::current_thread_index().is_some() && flushing_here() {
        return;
    }
    flush_denormals_here();
    rayon::broadcast(|_| flush_denormals_here());
}

/// The same for the calling thread only.
pub fn flush_denormals_here() {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: reads and writes the thread's own MXCSR; bits 15 (FTZ) and 6 (DAZ) only change
    // how subnormals are treated, no exception is unmasked.
    unsafe {
        let mut csr = 0u32;
        std::arch::asm!("stmxcsr [{p}]", p = in(reg) &mut csr, options(nostack, preserves_flags));
        csr |= (1 << 15) | (1 << 6);
        std::arch::asm!("ldmxcsr [{p}]", p = in(reg) &csr, options(nostack, preserves_flags, readonly));
    }
    #[cfg(target_arch = "aarch64")]
    // SAFETY: sets FPCR.FZ (bit 24) on the calling thread; no trap is enabled.
    unsafe {
        let mut fpcr: u64;
        std::arch::asm!("mrs {0}, fpcr", out(reg) fpcr, options(nomem, nostack, preserves_flags));
        fpcr |= 1 << 24;
        std::arch::asm!("msr fpcr, {0}", in(reg) fpcr, options(nomem, nostack, preserves_flags));
    }
}

/// Whether the calling thread flushes subnormals (for tests).
pub fn flushing_here() -> bool {
    let tiny = std::hint::black_box(f32::MIN_POSITIVE);
    std::hint::black_box(tiny / 2.0) == 0.0
}
