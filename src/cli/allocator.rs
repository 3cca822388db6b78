//! The process's allocator settings for an analysis (glibc's malloc on Linux).
//!
//! An analysis allocates and frees arrays of tens of megabytes per pass (a smoothing fit of
//! 1e6 samples: the normal matrix, its factor and the refinement's vectors, about 250 MB per
//! robust pass). glibc serves every block above its mmap threshold (at most 32 MB) with a
//! fresh mapping and unmaps it at free, so each pass faults its pages in again, zeroed by the
//! kernel, and two threads faulting at once contend for the process's memory lock. With
//! mmap off for large blocks and the heap's top kept rather than trimmed, freed blocks are
//! reused. Measured on 2026-12-24 (`analyze_generic` on 1e6 LEO samples at 10 s, four runs
//! in one process, the two settings alternated twice): 3.77 to 4.75 s against 5.48 to
//! 7.91 s with glibc's defaults; `kappa analyze --mode generic` on the same file: 7.36 s
//! wall, 2.6 s system, 1.60 GB maximum resident, against 7.79 s, 3.2 s and 1.37 GB.
//!
//! The costs: the peak of the allocated heap (what the benchmarks count) is unchanged, but
//! the resident memory is not: every arena (one per thread that allocates) keeps its own
//! high-water mark until the process exits, and a block freed in one cannot serve another
//! thread (the 17 % above). A worker thread's block larger than an arena's heap (64 MiB) is
//! still mapped by glibc, so arcs whose bands exceed that (about 1.4e6 coefficients) keep
//! part of the faulting.

/// Applies the settings: the `kappa` binary calls this first (before any thread starts),
/// and so do the benchmarks, which time what the binary does (mallopt takes malloc's locks,
/// so a call after threads exist is safe too). A no-op off glibc.
pub fn configure_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes malloc's parameters, under malloc's own locks.
    unsafe {
        // No mmap for large blocks: they come from the heaps and return to them when freed.
        libc::mallopt(libc::M_MMAP_MAX, 0);
        // Never give the heap's top back to the system (the next pass needs it again).
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}
