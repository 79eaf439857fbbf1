//! Per-thread accumulators for rayon work: each worker folds into its own value (made on first
//! use), so parallel loops need no shared lock on the hot path; the values are taken at the end
//! for merging.

use std::sync::Mutex;

/// One lazily made `A` per rayon worker thread (plus one for callers outside the pool).
pub struct PerThread<A> {
    slots: Vec<Mutex<Option<A>>>,
}

impl<A> Default for PerThread<A> {
    fn default() -> Self {
        Self::new()
    }
}

impl<A> PerThread<A> {
    pub fn new() -> Self {
        PerThread {
            slots: (0..rayon::current_num_threads() + 1)
                .map(|_| Mutex::new(None))
                .collect(),
        }
    }

    /// Runs `f` on this thread's value, making it with `init` the first time.
    pub fn with<R>(&self, init: impl FnOnce() -> A, f: impl FnOnce(&mut A) -> R) -> R {
        let last = self.slots.len() - 1;
        let i = rayon::current_thread_index().unwrap_or(last).min(last);
        let mut slot = self.slots[i].lock().unwrap_or_else(|p| p.into_inner());
        f(slot.get_or_insert_with(init))
    }

    /// The values made so far.
    pub fn into_values(self) -> Vec<A> {
        self.slots
            .into_iter()
            .filter_map(|m| m.into_inner().unwrap_or_else(|p| p.into_inner()))
            .collect()
    }
}
