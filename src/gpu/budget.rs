//! GPU memory: the `--vram` budget (one type and one default for every command), and the
//! ledger that makes dispatches in flight wait for room in it.

use std::sync::{Condvar, Mutex};

/// Bytes of GPU memory a command may hold at once (`--vram`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VramBudget(pub u64);

impl VramBudget {
    /// `--vram` when not given. wgpu does not report an adapter's memory; 1 GiB is free on any
    /// GPU this tool targets, a laptop's included.
    pub const DEFAULT: VramBudget = VramBudget(1 << 30);

    pub fn bytes(self) -> u64 {
        self.0
    }
}

impl Default for VramBudget {
    fn default() -> Self {
        VramBudget::DEFAULT
    }
}

/// The bytes held by work in flight on a device, under a budget: [`Ledger::hold`] waits until
/// its bytes fit (at once when nothing is held), and the room is given back when the returned
/// [`Held`] is dropped. Safe to share between threads.
pub struct Ledger {
    budget: u64,
    held: Mutex<u64>,
    freed: Condvar,
}

/// Room held in a [`Ledger`] until dropped.
pub struct Held<'a> {
    ledger: &'a Ledger,
    bytes: u64,
}

impl Ledger {
    pub fn new(budget: u64) -> Ledger {
        Ledger {
            budget,
            held: Mutex::new(0),
            freed: Condvar::new(),
        }
    }

    pub fn budget(&self) -> u64 {
        self.budget
    }

    /// Waits until `bytes` more fit the budget (at once when nothing is held).
    pub fn hold(&self, bytes: u64) -> Held<'_> {
        let mut held = self.held.lock().unwrap_or_else(|e| e.into_inner());
        while *held > 0 && *held + bytes > self.budget {
            held = self.freed.wait(held).unwrap_or_else(|e| e.into_inner());
        }
        *held += bytes;
        Held {
            ledger: self,
            bytes,
        }
    }
}

impl Drop for Held<'_> {
    fn drop(&mut self) {
        let mut held = self.ledger.held.lock().unwrap_or_else(|e| e.into_inner());
        *held -= self.bytes;
        self.ledger.freed.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hold_waits_for_room_and_a_lone_hold_never_does() {
        let ledger = std::sync::Arc::new(Ledger::new(100));
        let big = ledger.hold(500);
        drop(big);
        let first = ledger.hold(60);
        let (tx, rx) = std::sync::mpsc::channel();
        let l = ledger.clone();
        let waiter = std::thread::spawn(move || {
            let _second = l.hold(60);
            tx.send(()).unwrap();
        });
        assert!(rx
            .recv_timeout(std::time::Duration::from_millis(100))
            .is_err());
        drop(first);
        rx.recv().unwrap();
        waiter.join().unwrap();
    }
}
