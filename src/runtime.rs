//! Process and thread settings the engine runs under: the worker pool, the
//! allocator's handling of freed memory, and flushing subnormal floats.

use anyhow::{Context, Result};

/// The `--threads` flag of every command that computes (flattened into
/// each command's arguments).
#[derive(clap::Args, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ThreadArgs {
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

impl ThreadArgs {
    /// `n` workers (all cores with `None`).
    pub fn new(n: Option<usize>) -> Self {
        ThreadArgs { threads: n }
    }

    /// The pool these arguments ask for ([`thread_pool`]).
    pub fn pool(&self) -> Result<rayon::ThreadPool> {
        thread_pool(self.threads)
    }
}

/// A thread pool of `threads` workers (all cores when `None`).
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let n = threads.unwrap_or(cores);
    anyhow::ensure!(n >= 1, "--threads must be at least 1");
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .context("starting the thread pool")
}

/// Keeps freed tensor buffers inside the process: glibc's malloc returns
/// blocks above its mmap threshold (128 KiB at start) to the kernel on every
/// free, so each 2560 x 256 activation of an update would cost fresh page
/// faults and zeroing. Raising the mmap and trim thresholds to 1 GiB makes
/// the steady-state update reuse its memory. Called once by the binaries.
pub fn keep_freed_memory() {
    #[cfg(target_env = "gnu")]
    // SAFETY: mallopt only changes allocator tuning parameters.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 30);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
}

/// While alive, the current thread flushes subnormal floats to zero (the
/// x86 MXCSR FTZ and DAZ bits); the previous mode is restored on drop.
///
/// Subnormals are 10-100x slower in the matrix kernels, and Mish of very
/// negative inputs and the gradients through long sampling chains produce
/// them. XLA, which the authors' JAX code ran on, flushes them on CPUs too.
/// Training and acting hold one of these, so results do not depend on which
/// thread runs them.
pub struct FlushDenormals {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

impl FlushDenormals {
    /// Sets FTZ and DAZ on this thread.
    #[allow(deprecated)]
    pub fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_getcsr, _mm_setcsr};
            // SAFETY: only the FTZ (bit 15) and DAZ (bit 6) bits change;
            // both are supported on every x86-64 with SSE2, which the target requires.
            let saved = unsafe { _mm_getcsr() };
            unsafe { _mm_setcsr(saved | 0x8040) };
            FlushDenormals { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        FlushDenormals {}
    }
}

impl Default for FlushDenormals {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for FlushDenormals {
    #[allow(deprecated)]
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: restores the register value read in `new`.
        unsafe {
            std::arch::x86_64::_mm_setcsr(self.saved)
        };
    }
}

/// `--threads n`: at least 1; more than the cores here is allowed with a
/// warning (every thread then waits for a core, so an update gets slower,
/// not faster).
pub fn check_threads(n: usize) -> Result<()> {
    anyhow::ensure!(n >= 1, "--threads must be at least 1");
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    if n > cores {
        eprintln!(
            "warning: --threads {n} is more than the {cores} cores of this machine: the threads \
             take turns and training gets slower; --threads {cores} is the most that helps"
        );
    }
    Ok(())
}

/// The machine's memory in bytes (`MemTotal` of /proc/meminfo), if known.
pub fn memory_bytes() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

/// Fails with a one-line error naming `what` when `bytes` exceed the
/// machine's memory.
pub fn check_fits(what: &str, bytes: f64) -> Result<()> {
    if let Some(total) = memory_bytes()
        && bytes > total
    {
        anyhow::bail!(
            "{what} needs at least {:.1} GiB, more than this machine's {:.1} GiB: choose smaller sizes",
            bytes / (1u64 << 30) as f64,
            total / (1u64 << 30) as f64
        );
    }
    Ok(())
}

/// The stop signal caught by [`catch_stop_signals`], 0 while none came.
static STOP_SIGNAL: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);

extern "C" fn note_stop_signal(sig: libc::c_int) {
    // Only an atomic store: the one thing a signal handler may safely do here.
    STOP_SIGNAL.store(sig, std::sync::atomic::Ordering::SeqCst);
}

/// From now on SIGTERM and SIGINT no longer end the process at once: they
/// are noted, and a long job that asks [`stop_signal`] between two pieces
/// of work ends with an error, removing its temporary files on the way
/// out. For the command-line tools only (Python keeps its own handlers).
pub fn catch_stop_signals() {
    // SAFETY: the handler only stores to an atomic.
    unsafe {
        let h = note_stop_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        libc::signal(libc::SIGTERM, h);
        libc::signal(libc::SIGINT, h);
    }
}

/// The stop signal that came since [`catch_stop_signals`], by name.
pub fn stop_signal() -> Option<&'static str> {
    match STOP_SIGNAL.load(std::sync::atomic::Ordering::SeqCst) {
        0 => None,
        libc::SIGTERM => Some("SIGTERM"),
        libc::SIGINT => Some("SIGINT"),
        _ => Some("a signal"),
    }
}
