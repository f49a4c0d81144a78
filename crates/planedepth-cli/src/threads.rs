//! `--threads`: the worker-thread count of a run.

/// The worker-thread count for `--threads` (default: the available parallelism, at least 1),
/// with rayon's global pool configured to it (only the first call in a process configures
/// the global pool; later calls keep it).
pub fn init(requested: Option<usize>) -> usize {
    let threads = requested
        .unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        })
        .max(1);
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global();
    threads
}
