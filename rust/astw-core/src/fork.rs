//! A forked child has only the thread that forked: the worker threads of every pool its
//! parent started are gone, and a task sent to one would wait forever. [`after_fork`] (the
//! binding calls it in every child, through `os.register_at_fork`) starts a new generation:
//! a pool of an earlier one is never used again (its work runs on the calling thread, with the
//! same results) nor dropped (that would signal threads that do not exist), and new pools are
//! started for new streams.

use std::sync::atomic::{AtomicU64, Ordering};

static GENERATION: AtomicU64 = AtomicU64::new(0);

/// Tells the engine that this process is the child of a fork. Call it in the child before
/// any other call (Python's `os.register_at_fork(after_in_child=...)` does).
///
/// ```
/// astw_core::after_fork();
/// let mut p = astw_core::Partitioner::with_threads(astw_core::Config::new(64, 48).unwrap(), None, 2).unwrap();
/// assert!(p.flush().unwrap().is_empty());
/// ```
pub fn after_fork() {
    GENERATION.fetch_add(1, Ordering::Relaxed);
}

/// The fork generation of this process (0 until [`after_fork`]).
pub(crate) fn generation() -> u64 {
    GENERATION.load(Ordering::Relaxed)
}

/// A rayon pool, usable in the process generation it was started in only.
#[derive(Debug)]
pub(crate) struct Threads {
    pool: Option<rayon::ThreadPool>,
    born: u64,
}

impl Threads {
    pub(crate) fn new(pool: rayon::ThreadPool) -> Self {
        Threads { pool: Some(pool), born: generation() }
    }

    /// The pool, where its threads are this process's (`None` in a fork's child).
    pub(crate) fn here(&self) -> Option<&rayon::ThreadPool> {
        self.pool.as_ref().filter(|_| self.born == generation())
    }
}

impl Drop for Threads {
    fn drop(&mut self) {
        if self.born != generation() {
            // Dropping would signal the parent's threads, which this process does not have.
            std::mem::forget(self.pool.take());
        }
    }
}
