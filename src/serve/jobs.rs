//! Running a request's work off the async threads: at most a fixed number of decoding jobs at
//! once (so that a burst from one client queues rather than starving the others), each one
//! cancelled when its request is dropped — a tile that scrolled off screen, whose fetch the
//! page aborted, stops at its next brick instead of decoding the rest.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use bricks::{BrickError, BrickGrid, BrickIndex, BrickSource};
use ndarray::Array3;
use tokio::sync::Semaphore;

use super::error::{ApiError, CANCELLED};

/// Whether the request a job serves is still wanted.
#[derive(Clone, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// An error if cancelled.
    pub fn check(&self) -> Result<(), BrickError> {
        if self.is_cancelled() {
            Err(BrickError::Request(CANCELLED.into()))
        } else {
            Ok(())
        }
    }
}

/// Sets its [`Cancel`] when dropped: it lives in the request's future.
struct DropGuard(Cancel);

impl Drop for DropGuard {
    fn drop(&mut self) {
        (self.0).0.store(true, Ordering::Relaxed);
    }
}

/// The pool of decoding slots.
pub struct Jobs {
    slots: Semaphore,
}

impl Jobs {
    pub fn new(slots: usize) -> Jobs {
        Jobs {
            slots: Semaphore::new(slots.max(1)),
        }
    }

    /// Runs `work` on a blocking thread once a slot is free; cancelled if this future is
    /// dropped (before it starts, it never does).
    pub async fn run<T: Send + 'static>(
        &self,
        work: impl FnOnce(&Cancel) -> Result<T, ApiError> + Send + 'static,
    ) -> Result<T, ApiError> {
        let _permit = self
            .slots
            .acquire()
            .await
            .map_err(|_| ApiError::store("the server is shutting down"))?;
        let cancel = Cancel::default();
        let guard = DropGuard(cancel.clone());
        let result = tokio::task::spawn_blocking(move || work(&cancel))
            .await
            .map_err(|e| ApiError::store(format!("a request's work failed: {e}")))?;
        drop(guard);
        result
    }
}

/// A brick source that fails with [`CANCELLED`] once its request is dropped.
pub struct Cancellable<'a, S: BrickSource> {
    pub source: &'a S,
    pub cancel: &'a Cancel,
}

impl<S: BrickSource> BrickSource for Cancellable<'_, S> {
    fn brick(&self, grid: &BrickGrid, b: BrickIndex) -> bricks::Result<Option<Arc<Array3<f32>>>> {
        self.cancel.check()?;
        self.source.brick(grid, b)
    }
}
