//! A second core for one trainer: a persistent worker thread that runs one job at a time,
//! each a closure that owns what it works on and hands it back when done (no shared
//! mutable state, no `unsafe`).
//!
//! Issue #16: a TD3 update is 0.3–0.4 ms of work in a handful of pieces, and much of it
//! (the second critic, half of the target actor's batch) does not depend on the rest.
//! Starting a thread per piece, or waking a sleeping one, costs tens of microseconds on
//! this 2-vCPU VM — an earlier attempt with a blocking hand-off made updates slower. This
//! worker *spins* while it waits, so a hand-off costs about half a microsecond there and
//! back (`cargo bench --bench core -- helper`), and parks only after [`IDLE_SPINS`]
//! without work (between trainings, or when its trainer is busy elsewhere for long). The
//! waiting side spins as well, for up to [`WAIT_SPINS`], then parks until the worker wakes
//! it: on a machine whose cores are all busy (another program, tests in parallel) a spinner
//! would take the time slice that the thread it waits for needs — with spinning alone, 1000
//! small jobs took 4.3 s beside two CPU hogs. Both limits are counts, not clocks (the
//! training core reads no clock): one spin is a `pause` and an atomic load, about 25 ns on
//! this machine's AMD EPYC.
//!
//! Which thread runs a job never changes what it computes: the job is the same function on
//! the same data. `train::td3` checks that an update with the helper is bitwise the update
//! without it.

use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::{self, JoinHandle};

/// Spins without work before the worker parks: about 0.8 ms here, longer than the gaps
/// between the jobs of a training's update loop (the actor's update, 0.1–0.2 ms, is the
/// longest).
pub const IDLE_SPINS: u32 = 1 << 15;
/// Spins before a waiter parks: about 0.2 ms here, longer than the waits of
/// `train::td3` on an otherwise idle core (tens of µs).
pub const WAIT_SPINS: u32 = 1 << 13;

const EMPTY: u8 = 0;
const JOB: u8 = 1;
const DONE: u8 = 2;
const PANICKED: u8 = 3;
const QUIT: u8 = 4;

type Job = Box<dyn FnOnce() + Send>;

struct Shared {
    /// EMPTY, JOB (a job in `job` or running), DONE, PANICKED or QUIT; both sides spin on
    /// it without taking the lock.
    state: AtomicU8,
    job: Mutex<Option<Job>>,
    /// True while the worker is parked (for tests and diagnostics).
    parked: AtomicBool,
    /// The thread that waits for the job in progress, and whether it is parked (then the
    /// worker wakes it when the job is done).
    waiter: Mutex<Option<thread::Thread>>,
    waiter_parked: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// A worker thread for one submitter.
pub struct Helper {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for Helper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Helper").field("state", &self.shared.state.load(Ordering::Relaxed)).finish()
    }
}

/// The result of a submitted job, to be collected with [`Helper::wait`].
#[must_use = "a job's result comes back only through Helper::wait"]
pub struct Ticket<R> {
    result: Arc<Mutex<Option<R>>>,
}

impl Helper {
    /// Starts the worker thread, named `name`.
    ///
    /// # Errors
    /// When the operating system refuses the thread.
    pub fn start(name: &str) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            state: AtomicU8::new(EMPTY),
            job: Mutex::new(None),
            parked: AtomicBool::new(false),
            waiter: Mutex::new(None),
            waiter_parked: AtomicBool::new(false),
        });
        let s = Arc::clone(&shared);
        let thread = thread::Builder::new().name(name.into()).spawn(move || serve(&s))?;
        Ok(Self { shared, thread: Some(thread) })
    }

    /// Runs `f` on the worker; [`Helper::wait`] returns its result. One job at a time:
    /// submitting while one is outstanding is a bug and panics.
    pub fn submit<R: Send + 'static>(&self, f: impl FnOnce() -> R + Send + 'static) -> Ticket<R> {
        assert_eq!(self.shared.state.load(Ordering::Acquire), EMPTY, "one job at a time");
        let result = Arc::new(Mutex::new(None));
        let slot = Arc::clone(&result);
        *lock(&self.shared.job) = Some(Box::new(move || {
            let r = f();
            *lock(&slot) = Some(r);
        }));
        self.shared.state.store(JOB, Ordering::Release);
        if let Some(t) = &self.thread {
            t.thread().unpark();
        }
        Ticket { result }
    }

    /// True while the worker thread is parked, idle for [`IDLE_SPINS`].
    pub fn is_parked(&self) -> bool {
        self.shared.parked.load(Ordering::Acquire)
    }

    /// Waits for the job of `ticket` (the one submitted last) and returns its result.
    ///
    /// # Panics
    /// When the job panicked on the worker (what it owned is lost with it).
    pub fn wait<R>(&self, ticket: Ticket<R>) -> R {
        let mut spins = 0u32;
        loop {
            match self.shared.state.load(Ordering::SeqCst) {
                DONE => break,
                PANICKED => panic!("a job on the helper thread panicked"),
                _ => {}
            }
            if spins < WAIT_SPINS {
                spins += 1;
                std::hint::spin_loop();
                continue;
            }
            // Say so, then look once more: the worker stores DONE before it reads the flag
            // (both SeqCst), so either it sees the flag and unparks, or this load sees DONE.
            *lock(&self.shared.waiter) = Some(thread::current());
            self.shared.waiter_parked.store(true, Ordering::SeqCst);
            if matches!(self.shared.state.load(Ordering::SeqCst), JOB) {
                thread::park();
            }
            self.shared.waiter_parked.store(false, Ordering::SeqCst);
        }
        self.shared.state.store(EMPTY, Ordering::Release);
        lock(&ticket.result).take().expect("a job stores its result before DONE")
    }
}

impl Drop for Helper {
    fn drop(&mut self) {
        self.shared.state.store(QUIT, Ordering::Release);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            // A job's panic was already reported by `wait`; nothing more to say here.
            let _ = t.join();
        }
    }
}

/// Unparks the waiter if it said it parks (see [`Helper::wait`]).
fn wake_waiter(shared: &Shared) {
    if shared.waiter_parked.load(Ordering::SeqCst)
        && let Some(t) = lock(&shared.waiter).as_ref()
    {
        t.unpark();
    }
}

fn serve(shared: &Shared) {
    let mut idle = 0u32;
    loop {
        match shared.state.load(Ordering::Acquire) {
            JOB => {
                let Some(job) = lock(&shared.job).take() else { unreachable!("JOB is stored after the job") };
                // The job and everything it owns (`Arc`s of its inputs, say) are consumed
                // here, before DONE: the submitter gets its inputs back unshared.
                if std::panic::catch_unwind(std::panic::AssertUnwindSafe(job)).is_err() {
                    shared.state.store(PANICKED, Ordering::SeqCst);
                    wake_waiter(shared);
                    return;
                }
                // Not a plain store: a `drop` during the job (its owner unwinding) wrote
                // QUIT, which must not be overwritten.
                if shared.state.compare_exchange(JOB, DONE, Ordering::SeqCst, Ordering::SeqCst).is_err() {
                    return;
                }
                wake_waiter(shared);
                idle = 0;
            }
            QUIT => return,
            _ if idle < IDLE_SPINS => {
                idle += 1;
                std::hint::spin_loop();
            }
            _ => {
                // `submit` and `drop` store the state before they unpark, and an unpark
                // before the park makes it return at once: no wake-up is lost. A spurious
                // return only goes round the loop again.
                shared.parked.store(true, Ordering::Release);
                if shared.state.load(Ordering::Acquire) == EMPTY {
                    thread::park();
                }
                shared.parked.store(false, Ordering::Release);
                idle = 0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jobs_run_in_order_and_their_data_comes_back() {
        let h = Helper::start("test-helper").unwrap();
        let mut v = Vec::new();
        for k in 0..1000u64 {
            let t = h.submit(move || {
                v.push(k);
                v
            });
            v = h.wait(t);
        }
        assert_eq!(v, (0..1000).collect::<Vec<_>>());
    }

    #[test]
    fn a_parked_worker_wakes_for_the_next_job() {
        let h = Helper::start("test-helper").unwrap();
        for k in 0..3 {
            // Idle until the worker has parked (it does after IDLE_SPINS).
            while !h.is_parked() {
                thread::yield_now();
            }
            let t = h.submit(move || 7 + k);
            assert_eq!(h.wait(t), 7 + k);
        }
    }

    #[test]
    fn a_waiter_that_parked_is_woken_when_the_job_ends() {
        let h = Helper::start("test-helper").unwrap();
        for k in 0..3 {
            // The job ends only once the waiter has given up spinning and parks.
            let shared = Arc::clone(&h.shared);
            let t = h.submit(move || {
                while !shared.waiter_parked.load(Ordering::SeqCst) {
                    std::hint::spin_loop();
                }
                k
            });
            assert_eq!(h.wait(t), k);
        }
    }

    #[test]
    #[should_panic(expected = "a job on the helper thread panicked")]
    fn a_panicking_job_is_reported_to_the_waiter() {
        let h = Helper::start("test-helper").unwrap();
        let t = h.submit(|| -> u8 { panic!("boom") });
        let _ = h.wait(t);
    }
}
