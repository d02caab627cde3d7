//! Limits: the session registry (a counted slot per open session, freed on drop) and per-session
//! token buckets for pose and event rates.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

/// Counts open sessions against a maximum.
#[derive(Debug)]
pub struct Registry {
    max: usize,
    active: AtomicUsize,
    next_id: AtomicU64,
}

/// One open session's slot; dropping it frees the slot (so a vanished client frees it at once).
#[derive(Debug)]
pub struct Slot {
    registry: Arc<Registry>,
    pub id: u64,
}

impl Registry {
    pub fn new(max: usize) -> Arc<Self> {
        Arc::new(Self {
            max,
            active: AtomicUsize::new(0),
            next_id: AtomicU64::new(1),
        })
    }

    /// Open sessions now.
    pub fn active(&self) -> usize {
        self.active.load(Ordering::Acquire)
    }

    /// Takes a slot, or `None` when `max` sessions are open.
    pub fn acquire(self: &Arc<Self>) -> Option<Slot> {
        self.active
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < self.max).then_some(n + 1)
            })
            .ok()?;
        metrics::gauge!("recoil_sessions_active").increment(1.0);
        metrics::counter!("recoil_sessions_total").increment(1);
        Some(Slot {
            registry: self.clone(),
            id: self.next_id.fetch_add(1, Ordering::Relaxed),
        })
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        self.registry.active.fetch_sub(1, Ordering::AcqRel);
        metrics::gauge!("recoil_sessions_active").decrement(1.0);
    }
}

/// A token bucket: `rate` tokens per second, holding at most one second's worth (at least 1).
#[derive(Debug)]
pub struct Bucket {
    rate: f64,
    capacity: f64,
    tokens: f64,
    last: Instant,
}

impl Bucket {
    pub fn new(rate: f64) -> Self {
        let capacity = rate.max(1.0);
        Self {
            rate,
            capacity,
            tokens: capacity,
            last: Instant::now(),
        }
    }

    /// Takes one token if there is one.
    pub fn take(&mut self, now: Instant) -> bool {
        let dt = now.saturating_duration_since(self.last).as_secs_f64();
        self.last = now;
        self.tokens = (self.tokens + dt * self.rate).min(self.capacity);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn registry_counts_and_frees() {
        let r = Registry::new(2);
        let a = r.acquire().unwrap();
        let _b = r.acquire().unwrap();
        assert!(r.acquire().is_none());
        drop(a);
        assert_eq!(r.active(), 1);
        assert!(r.acquire().is_some());
    }

    #[test]
    fn bucket_allows_a_burst_then_the_rate() {
        let t0 = Instant::now();
        let mut b = Bucket::new(10.0);
        b.last = t0;
        assert_eq!((0..20).filter(|_| b.take(t0)).count(), 10);
        assert!(b.take(t0 + Duration::from_millis(150)));
        assert!(!b.take(t0 + Duration::from_millis(160)));
    }
}
