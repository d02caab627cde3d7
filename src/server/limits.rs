//! Limits: the session registry (a counted slot per open session, freed on drop), the bound on
//! pushes in flight across the server ([`PushGate`]) and per-session token buckets for pose and
//! event rates.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

/// Counts open sessions against a maximum.
#[derive(Debug)]
pub struct Registry {
    max: usize,
    /// The server's registry reports to the session metrics; a token's quota does not.
    metered: bool,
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
            metered: true,
            active: AtomicUsize::new(0),
            next_id: AtomicU64::new(1),
        })
    }

    /// A quota of `max` sessions (one bearer token's), outside the session metrics.
    pub fn quota(max: usize) -> Arc<Self> {
        Arc::new(Self {
            max,
            metered: false,
            active: AtomicUsize::new(0),
            next_id: AtomicU64::new(1),
        })
    }

    /// The most sessions it holds.
    pub fn max(&self) -> usize {
        self.max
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
        if self.metered {
            metrics::gauge!("recoil_sessions_active").increment(1.0);
            metrics::counter!("recoil_sessions_total").increment(1);
        }
        Some(Slot {
            registry: self.clone(),
            id: self.next_id.fetch_add(1, Ordering::Relaxed),
        })
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        self.registry.active.fetch_sub(1, Ordering::AcqRel);
        if self.registry.metered {
            metrics::gauge!("recoil_sessions_active").decrement(1.0);
        }
    }
}

/// Bounds the pushes in flight across the server: a push holds a [`PushPermit`] from its
/// arrival until its reaction is computed (queued behind its session's running reaction, or on
/// the [`EnginePool`]). Past the bound a push is shed at once instead of queueing, so a burst
/// cannot stretch every session's latency.
#[derive(Debug)]
pub struct PushGate {
    max: usize,
    in_flight: Arc<AtomicUsize>,
}

/// One push in flight; dropping it frees its place.
#[derive(Debug)]
pub struct PushPermit(Arc<AtomicUsize>);

impl PushGate {
    pub fn new(max: usize) -> Self {
        Self {
            max,
            in_flight: Arc::new(AtomicUsize::new(0)),
        }
    }

    /// The bound.
    pub fn max(&self) -> usize {
        self.max
    }

    /// Pushes in flight now.
    pub fn in_flight(&self) -> usize {
        self.in_flight.load(Ordering::Acquire)
    }

    /// A place for one more push, or `None` when `max` are in flight.
    pub fn try_acquire(&self) -> Option<PushPermit> {
        self.in_flight
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < self.max).then_some(n + 1)
            })
            .ok()?;
        metrics::gauge!("recoil_pushes_in_flight").increment(1.0);
        Some(PushPermit(self.in_flight.clone()))
    }
}

impl Drop for PushPermit {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
        metrics::gauge!("recoil_pushes_in_flight").decrement(1.0);
    }
}

/// The threads that compute reactions: a fixed pool, sized to the cores by default, so a burst
/// of pushes queues for a thread (bounded by [`PushGate`]) instead of starting a thread each and
/// crowding out the runtime that reads poses and sends frames.
///
/// An idle thread sleeps on a condition variable. A work-stealing pool (rayon) spins and yields
/// for a while after every job looking for the next; pushes arrive one at a time, so that spin
/// cost a tenth of the server's CPU at 1,000 sessions.
#[derive(Debug)]
pub struct EnginePool {
    shared: Arc<PoolShared>,
    threads: usize,
}

type PoolJob = Box<dyn FnOnce() + Send>;

#[derive(Default)]
struct PoolShared {
    /// Jobs not yet taken, and whether the pool is closing.
    queue: std::sync::Mutex<(std::collections::VecDeque<PoolJob>, bool)>,
    ready: std::sync::Condvar,
}

impl std::fmt::Debug for PoolShared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PoolShared").finish_non_exhaustive()
    }
}

impl EnginePool {
    /// A pool of `threads` threads (0 = one per core).
    pub fn new(threads: usize) -> anyhow::Result<Self> {
        let n = match threads {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        };
        let shared = Arc::new(PoolShared::default());
        for i in 0..n {
            let shared = shared.clone();
            std::thread::Builder::new()
                .name(format!("recoil-engine-{i}"))
                .spawn(move || shared.work())?;
        }
        Ok(Self { shared, threads: n })
    }

    /// Threads in the pool.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Runs `f` on the pool; the receiver gets its result, or the panic's message if it panicked
    /// (the pool and the server go on).
    pub fn run<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> tokio::sync::oneshot::Receiver<Result<T, String>> {
        let (tx, rx) = tokio::sync::oneshot::channel();
        let job = Box::new(move || {
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|p| {
                p.downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "panic".into())
            });
            // A session that went away no longer waits for its answer.
            let _ = tx.send(r);
        });
        let mut q = self.shared.queue.lock().unwrap_or_else(|e| e.into_inner());
        q.0.push_back(job);
        drop(q);
        self.shared.ready.notify_one();
        rx
    }
}

impl PoolShared {
    /// A thread's loop: the next job, or sleep until there is one; ends once the pool is
    /// dropped and its queue is empty.
    fn work(&self) {
        loop {
            let job = {
                let mut q = self.queue.lock().unwrap_or_else(|e| e.into_inner());
                loop {
                    if let Some(job) = q.0.pop_front() {
                        break job;
                    }
                    if q.1 {
                        return;
                    }
                    q = self.ready.wait(q).unwrap_or_else(|e| e.into_inner());
                }
            };
            job();
        }
    }
}

impl Drop for EnginePool {
    fn drop(&mut self) {
        self.shared
            .queue
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .1 = true;
        self.shared.ready.notify_all();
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
    fn the_engine_pool_answers_and_survives_a_panic() {
        let pool = EnginePool::new(2).unwrap();
        assert_eq!(pool.threads(), 2);
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        rt.block_on(async {
            assert_eq!(pool.run(|| 6 * 7).await.unwrap(), Ok(42));
            let boom = pool.run(|| -> u32 { panic!("engine bug") }).await.unwrap();
            assert_eq!(boom, Err("engine bug".to_string()));
            // Both threads still serve.
            let (a, b) = (pool.run(|| 1), pool.run(|| 2));
            assert_eq!((a.await.unwrap(), b.await.unwrap()), (Ok(1), Ok(2)));
        });
    }

    #[test]
    fn the_engine_pool_runs_jobs_side_by_side_and_its_threads_end_with_it() {
        let pool = EnginePool::new(2).unwrap();
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        rt.block_on(async {
            // Two jobs that each wait for the other: they finish only on two threads at once.
            let (a_tx, a_rx) = std::sync::mpsc::channel::<()>();
            let (b_tx, b_rx) = std::sync::mpsc::channel::<()>();
            let wait = std::time::Duration::from_secs(5);
            let a = pool.run(move || {
                a_tx.send(()).unwrap();
                b_rx.recv_timeout(wait).is_ok()
            });
            let b = pool.run(move || {
                b_tx.send(()).unwrap();
                a_rx.recv_timeout(wait).is_ok()
            });
            assert_eq!((a.await.unwrap(), b.await.unwrap()), (Ok(true), Ok(true)));
        });
        let shared = Arc::downgrade(&pool.shared);
        drop(pool);
        let start = Instant::now();
        while shared.upgrade().is_some() && start.elapsed().as_secs() < 5 {
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        assert!(shared.upgrade().is_none(), "the pool's threads outlived it");
    }

    #[test]
    fn push_gate_bounds_and_frees() {
        let g = PushGate::new(2);
        let a = g.try_acquire().unwrap();
        let _b = g.try_acquire().unwrap();
        assert!(g.try_acquire().is_none());
        assert_eq!(g.in_flight(), 2);
        drop(a);
        assert_eq!(g.in_flight(), 1);
        assert!(g.try_acquire().is_some());
        assert!(PushGate::new(0).try_acquire().is_none());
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
