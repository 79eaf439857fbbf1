//! Long jobs that change a store, started from the page (an occlusion volume): one at a time
//! per store — a second is refused while one runs, never interleaved — each on its own thread,
//! its progress published as [`Snapshot`]s that any number of clients follow (`watch`: a
//! slow client sees the latest, never a backlog), cancellable, and kept after it ends until
//! the next job on its store, so that a page that reloads finds how it ended.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::http::StatusCode;
use serde::Serialize;
use serde_json::Value;
use tokio::sync::watch;

use super::error::ApiError;

/// How a job stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TaskState {
    Running,
    Complete,
    Cancelled,
    Failed,
}

/// What a client is told of a job.
#[derive(Clone, Debug, Serialize)]
pub struct Snapshot {
    pub job: String,
    pub store: String,
    pub kind: &'static str,
    pub state: TaskState,
    /// Output voxels done, of `total`.
    pub done: u64,
    pub total: u64,
    pub seconds: f64,
    /// What was asked for.
    pub request: Value,
    /// The job's summary once complete.
    pub summary: Option<Value>,
    pub error: Option<String>,
}

/// A job in flight or ended.
pub struct Task {
    pub id: String,
    done: AtomicU64,
    cancel: AtomicBool,
    started: Instant,
    /// When the last snapshot went out (ms since `started`): progress is published at most
    /// every [`PUBLISH_EVERY`].
    published: AtomicU64,
    state: watch::Sender<Snapshot>,
}

/// Progress is published at most this often.
const PUBLISH_EVERY: Duration = Duration::from_millis(100);

impl Task {
    /// Counts `n` more voxels done.
    pub fn advance(&self, n: u64) {
        let done = self.done.fetch_add(n, Ordering::Relaxed) + n;
        let now = self.started.elapsed().as_millis() as u64;
        let last = self.published.load(Ordering::Relaxed);
        if now >= last + PUBLISH_EVERY.as_millis() as u64
            && self
                .published
                .compare_exchange(last, now, Ordering::Relaxed, Ordering::Relaxed)
                .is_ok()
        {
            let seconds = self.started.elapsed().as_secs_f64();
            self.state.send_modify(|s| {
                s.done = s.done.max(done);
                s.seconds = seconds;
            });
        }
    }

    /// The flag the job's work polls.
    pub fn cancelled(&self) -> &AtomicBool {
        &self.cancel
    }

    /// Asks the job to stop (it ends `cancelled` at its next check).
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    pub fn snapshot(&self) -> Snapshot {
        self.state.borrow().clone()
    }

    /// A receiver of every later snapshot.
    pub fn follow(&self) -> watch::Receiver<Snapshot> {
        self.state.subscribe()
    }

    fn finish(&self, outcome: Result<Value, (TaskState, String)>) {
        let (done, seconds) = (
            self.done.load(Ordering::Relaxed),
            self.started.elapsed().as_secs_f64(),
        );
        self.state.send_modify(|s| {
            s.seconds = seconds;
            match outcome {
                Ok(summary) => {
                    s.state = TaskState::Complete;
                    s.done = s.total.max(done);
                    s.summary = Some(summary);
                }
                Err((state, error)) => {
                    s.state = state;
                    s.done = done;
                    s.error = Some(error);
                }
            }
        });
    }
}

/// Every store's latest job.
#[derive(Default)]
pub struct Tasks {
    by_store: Mutex<HashMap<String, Arc<Task>>>,
    next: AtomicU64,
}

/// How a job's work ends: its summary, or why not (`Cancelled` when it stopped on request).
pub type Outcome = Result<Value, (TaskState, String)>;

impl Tasks {
    /// Starts `work` on its own thread as the job of `store`, or refuses (409) while another
    /// job of that store runs.
    pub fn start(
        &self,
        store: &str,
        kind: &'static str,
        total: u64,
        request: Value,
        work: impl FnOnce(&Task) -> Outcome + Send + 'static,
    ) -> Result<Arc<Task>, ApiError> {
        let mut by_store = self.by_store.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(t) = by_store.get(store) {
            if t.snapshot().state == TaskState::Running {
                return Err(ApiError::with_status(
                    StatusCode::CONFLICT,
                    Some("store"),
                    format!(
                        "job {} is running on store '{store}': wait for it or cancel it",
                        t.id
                    ),
                ));
            }
        }
        let id = format!("{}-{}", kind, self.next.fetch_add(1, Ordering::Relaxed) + 1);
        let (state, _) = watch::channel(Snapshot {
            job: id.clone(),
            store: store.to_string(),
            kind,
            state: TaskState::Running,
            done: 0,
            total,
            seconds: 0.0,
            request,
            summary: None,
            error: None,
        });
        let task = Arc::new(Task {
            id: id.clone(),
            done: AtomicU64::new(0),
            cancel: AtomicBool::new(false),
            started: Instant::now(),
            published: AtomicU64::new(0),
            state,
        });
        let t = task.clone();
        std::thread::Builder::new()
            .name(format!("seisocc-{id}"))
            .spawn(move || {
                let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(&t)))
                    .unwrap_or_else(|_| Err((TaskState::Failed, "the job panicked".into())));
                t.finish(outcome);
            })
            .map_err(|e| ApiError::store(format!("cannot start a job thread: {e}")))?;
        by_store.insert(store.to_string(), task.clone());
        Ok(task)
    }

    /// Job `id` of `store`, or 404.
    pub fn get(&self, store: &str, id: &str) -> Result<Arc<Task>, ApiError> {
        let by_store = self.by_store.lock().unwrap_or_else(|p| p.into_inner());
        by_store
            .get(store)
            .filter(|t| t.id == id)
            .cloned()
            .ok_or_else(|| {
                ApiError::missing(
                    "job",
                    format!("no job '{id}' on store '{store}' (only the latest is kept)"),
                )
            })
    }

    /// The latest job of `store`, if any.
    pub fn latest(&self, store: &str) -> Option<Arc<Task>> {
        let by_store = self.by_store.lock().unwrap_or_else(|p| p.into_inner());
        by_store.get(store).cloned()
    }

    /// Asks every running job to stop (the server is stopping) and waits up to `timeout` for
    /// them to end, so that none leaves its staging volume behind.
    pub fn cancel_all_and_wait(&self, timeout: Duration) {
        let tasks: Vec<Arc<Task>> = {
            let by_store = self.by_store.lock().unwrap_or_else(|p| p.into_inner());
            by_store.values().cloned().collect()
        };
        tasks.iter().for_each(|t| t.cancel());
        let until = Instant::now() + timeout;
        while Instant::now() < until
            && tasks
                .iter()
                .any(|t| t.snapshot().state == TaskState::Running)
        {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}
