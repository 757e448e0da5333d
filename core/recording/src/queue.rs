//! The queue between the recorder's subscriber thread and its writer: bounded in bytes, never
//! blocking the side that pushes (a full queue refuses, and the caller counts the drop).

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex};
use std::time::Duration;

/// One received payload, copied out of shared memory.
pub(crate) struct Captured {
    /// Index into `TOPICS`.
    pub topic: usize,
    pub log_ns: u64,
    pub receive_ns: u64,
    pub bytes: Vec<u8>,
}

struct State {
    items: VecDeque<Captured>,
    bytes: usize,
    closed: bool,
}

pub(crate) struct ByteQueue {
    capacity: usize,
    state: Mutex<State>,
    ready: Condvar,
}

impl ByteQueue {
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity,
            state: Mutex::new(State {
                items: VecDeque::new(),
                bytes: 0,
                closed: false,
            }),
            ready: Condvar::new(),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        // A panicking writer leaves the queue as it was: keep using it.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Queues `item`, or hands it back when it would take the queue past its capacity.
    pub fn try_push(&self, item: Captured) -> Result<(), Captured> {
        let mut state = self.lock();
        if state.bytes + item.bytes.len() > self.capacity && !state.items.is_empty() {
            return Err(item);
        }
        state.bytes += item.bytes.len();
        state.items.push_back(item);
        drop(state);
        self.ready.notify_one();
        Ok(())
    }

    /// No more pushes: `pop` returns `None` once the queue is empty.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }

    /// The oldest item, waiting for one; `None` when closed and empty.
    pub fn pop(&self) -> Option<Captured> {
        let mut state = self.lock();
        loop {
            if let Some(item) = state.items.pop_front() {
                state.bytes -= item.bytes.len();
                return Some(item);
            }
            if state.closed {
                return None;
            }
            state = self
                .ready
                .wait_timeout(state, Duration::from_millis(100))
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(n: usize) -> Captured {
        Captured {
            topic: 0,
            log_ns: 0,
            receive_ns: 0,
            bytes: vec![0; n],
        }
    }

    #[test]
    fn a_full_queue_refuses_and_drains_in_order_after_close() {
        let q = ByteQueue::new(10);
        assert!(q.try_push(item(6)).is_ok());
        assert!(q.try_push(item(4)).is_ok());
        assert!(q.try_push(item(1)).is_err(), "11 bytes exceed 10");
        assert_eq!(q.pop().map(|c| c.bytes.len()), Some(6));
        assert!(q.try_push(item(5)).is_ok());
        q.close();
        assert_eq!(q.pop().map(|c| c.bytes.len()), Some(4));
        assert_eq!(q.pop().map(|c| c.bytes.len()), Some(5));
        assert!(q.pop().is_none());
        // An item larger than the whole queue still goes through an empty queue.
        let q = ByteQueue::new(1);
        assert!(q.try_push(item(100)).is_ok());
    }
}
