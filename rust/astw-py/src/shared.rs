//! State that any thread may call, behind a mutex. On Python's main thread a long call runs
//! the signal handlers while it holds the lock ([`crate::interrupt`]); a handler that calls the
//! same object again would wait for its own thread forever, so that call is refused instead.

use std::cell::RefCell;
use std::ops::{Deref, DerefMut};
use std::sync::{Mutex, MutexGuard};

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

thread_local! {
    /// The mutexes this thread holds, by address.
    static HELD: RefCell<Vec<usize>> = const { RefCell::new(Vec::new()) };
}

/// A held lock, known to its thread until dropped.
pub(crate) struct Locked<'a, T> {
    guard: MutexGuard<'a, T>,
    address: usize,
}

impl<T> Deref for Locked<'_, T> {
    type Target = T;

    fn deref(&self) -> &T {
        &self.guard
    }
}

impl<T> DerefMut for Locked<'_, T> {
    fn deref_mut(&mut self) -> &mut T {
        &mut self.guard
    }
}

impl<T> Drop for Locked<'_, T> {
    fn drop(&mut self) {
        HELD.with_borrow_mut(|held| held.retain(|&address| address != self.address));
    }
}

/// Locks `mutex`, or refuses when this thread already holds it. A poisoned lock only means a
/// panic elsewhere; the state it guards is whole between calls.
pub(crate) fn lock<T>(mutex: &Mutex<T>) -> PyResult<Locked<'_, T>> {
    let address = std::ptr::from_ref(mutex) as usize;
    if HELD.with_borrow(|held| held.contains(&address)) {
        return Err(PyRuntimeError::new_err(
            "this astw object was called from a signal handler while one of its own calls was running on this \
             thread, and that call holds it; let the handler raise (KeyboardInterrupt stops the call) and use \
             the object once the call has returned",
        ));
    }
    let guard = mutex.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    HELD.with_borrow_mut(|held| held.push(address));
    Ok(Locked { guard, address })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lock_its_own_thread_holds_is_refused_and_free_again_once_dropped() {
        let (mutex, other) = (Mutex::new(1), Mutex::new(2));
        let held = lock(&mutex).expect("free");
        assert!(lock(&mutex).is_err());
        assert_eq!(*lock(&other).expect("another lock is free") + *held, 3);
        drop(held);
        assert_eq!(*lock(&mutex).expect("free again"), 1);
    }
}
