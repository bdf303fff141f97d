//! A small persistent pool of threads that runs one job at a time on the
//! caller's thread and on those of the pool that join it ([`Workers::run`]);
//! the renderer splits a frame's tile bands and its sensor-noise pass over
//! them.
//!
//! The threads are started once ([`Workers::new`]); a job hands them a
//! borrowed closure. A thread of the pool joins a job only while the caller
//! has not finished its own call of it; the caller then waits for the
//! threads that joined, so a job may borrow the caller's data. On a busy
//! machine a thread may not join at all: a job's participants must take
//! their work from a shared counter, never by their index. Running a job
//! does not allocate (std's mutex and condition variable are futex-based).

use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;

/// The closure of the job running now: `f(k)` is called once with each
/// participant's index k (0 = the caller, 1.. = the pool's threads).
#[derive(Clone, Copy)]
struct JobPtr(*const (dyn Fn(usize) + Sync));

// SAFETY: the closure is `Sync`, and `Workers::run` does not return (so the
// closure outlives every call through this pointer) until every thread has
// finished with it.
unsafe impl Send for JobPtr {}

struct State {
    /// The job open to threads that have not joined it yet.
    job: Option<JobPtr>,
    /// Incremented for each job: a thread runs a job once.
    generation: u64,
    /// Threads that joined the current job and still run it.
    running: usize,
    quit: bool,
}

struct Shared {
    state: Mutex<State>,
    start: Condvar,
    done: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A pool of `participants() - 1` threads; see the module documentation.
pub struct Workers {
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for Workers {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Workers").field("participants", &self.participants()).finish()
    }
}

/// Counts a thread's job as finished even if the job panics (the caller of
/// `run` then does not wait forever).
struct Finished<'a>(&'a Shared);

impl Drop for Finished<'_> {
    fn drop(&mut self) {
        let mut s = self.0.lock();
        s.running -= 1;
        if s.running == 0 {
            self.0.done.notify_all();
        }
    }
}

impl Workers {
    /// A pool with `participants` participants in each job (the caller and
    /// `participants - 1` threads; at least 1).
    pub fn new(participants: usize) -> Workers {
        let shared = Arc::new(Shared {
            state: Mutex::new(State { job: None, generation: 0, running: 0, quit: false }),
            start: Condvar::new(),
            done: Condvar::new(),
        });
        let threads = (1..participants.max(1))
            .map(|k| {
                let shared = Arc::clone(&shared);
                std::thread::Builder::new()
                    .name(format!("render-{k}"))
                    .spawn(move || work(&shared, k))
                    .expect("cannot start a render thread")
            })
            .collect();
        Workers { shared, threads }
    }

    /// Participants in each job: the caller and the pool's threads.
    pub fn participants(&self) -> usize {
        self.threads.len() + 1
    }

    /// Runs `f(0)` on the calling thread and `f(k)` on each thread k of the
    /// pool that joins before `f(0)` returns; returns when all have
    /// returned. Each participant's k is its own (scratch may be indexed by
    /// it), but any of them may not take part.
    pub fn run(&self, f: &(dyn Fn(usize) + Sync)) {
        if self.threads.is_empty() {
            f(0);
            return;
        }
        // SAFETY: only the lifetime is erased; the pointer is taken out of
        // the state (no thread joins after that) and every thread that
        // joined has finished (`running` = 0) before this function
        // returns, even if `f` panics here.
        let job: JobPtr = JobPtr(unsafe {
            std::mem::transmute::<*const (dyn Fn(usize) + Sync + '_), *const (dyn Fn(usize) + Sync + 'static)>(f)
        });
        {
            let mut s = self.shared.lock();
            s.job = Some(job);
            s.generation += 1;
            self.shared.start.notify_all();
        }
        struct Wait<'a>(&'a Shared);
        impl Drop for Wait<'_> {
            fn drop(&mut self) {
                let mut s = self.0.lock();
                s.job = None;
                while s.running > 0 {
                    s = self.0.done.wait(s).unwrap_or_else(|e| e.into_inner());
                }
            }
        }
        let _wait = Wait(&self.shared);
        f(0);
    }
}

/// Thread k's loop: waits for a job, joins it if it is still open, runs
/// it, reports it finished.
fn work(shared: &Shared, k: usize) {
    let mut seen = 0u64;
    loop {
        let job = {
            let mut s = shared.lock();
            while s.generation == seen && !s.quit {
                s = shared.start.wait(s).unwrap_or_else(|e| e.into_inner());
            }
            if s.quit {
                return;
            }
            seen = s.generation;
            if s.job.is_some() {
                s.running += 1;
            }
            s.job
        };
        if let Some(JobPtr(f)) = job {
            let _finished = Finished(shared);
            // SAFETY: see `JobPtr`: the caller waits in `run` until `_finished` drops.
            let f = unsafe { &*f };
            f(k);
        }
    }
}

impl Drop for Workers {
    fn drop(&mut self) {
        self.shared.lock().quit = true;
        self.shared.start.notify_all();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// A mutable slice whose disjoint parts the participants of a job write at
/// once: each part must be taken by one participant only.
pub(crate) struct DisjointMut<'a, T> {
    ptr: *mut T,
    len: usize,
    _slice: std::marker::PhantomData<&'a mut [T]>,
}

// SAFETY: parts taken by different threads do not overlap (the caller's
// promise in `part`), so sharing the pointer is sharing `&mut [T]` parts.
unsafe impl<T: Send> Sync for DisjointMut<'_, T> {}

impl<'a, T> DisjointMut<'a, T> {
    /// Wraps `slice` for the duration of a job.
    pub(crate) fn new(slice: &'a mut [T]) -> Self {
        DisjointMut { ptr: slice.as_mut_ptr(), len: slice.len(), _slice: std::marker::PhantomData }
    }

    /// Elements `range` of the slice.
    ///
    /// # Safety
    /// No other live part taken from this wrapper may overlap `range`.
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn part(&self, range: std::ops::Range<usize>) -> &mut [T] {
        assert!(range.start <= range.end && range.end <= self.len, "part {range:?} of {}", self.len);
        // SAFETY: in bounds (checked); not aliased (the caller's promise).
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(range.start), range.end - range.start) }
    }
}

#[cfg(test)]
mod tests {
    use super::Workers;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn a_job_runs_at_most_once_per_participant_and_always_on_the_caller() {
        let pool = Workers::new(3);
        assert_eq!(pool.participants(), 3);
        for round in 1..=200 {
            let hits: [AtomicUsize; 3] = Default::default();
            // Enough work for the threads to join (they take it from a counter).
            let (next, done) = (AtomicUsize::new(0), AtomicUsize::new(0));
            pool.run(&|k| {
                hits[k].fetch_add(round, Ordering::Relaxed);
                while next.fetch_add(1, Ordering::Relaxed) < 2000 {
                    std::hint::black_box((0..100).sum::<usize>());
                    done.fetch_add(1, Ordering::Relaxed);
                }
            });
            assert_eq!(done.into_inner(), 2000, "round {round}: every item done once");
            let hits = hits.map(|h| h.into_inner());
            assert_eq!(hits[0], round, "round {round}: the caller runs the job");
            assert!(hits[1..].iter().all(|&h| h == 0 || h == round), "round {round}: {hits:?}");
        }
        let single = Workers::new(0);
        assert_eq!(single.participants(), 1);
        let n = AtomicUsize::new(0);
        single.run(&|k| {
            n.fetch_add(k + 1, Ordering::Relaxed);
        });
        assert_eq!(n.into_inner(), 1);
    }
}
