//! Keeping the pool's other workers awake through a run.
//!
//! A step is five short parallel passes. Between them an idle rayon worker
//! yields a few dozen times and then sleeps; waking it again takes a
//! futex wake and, on a virtual machine, the host rescheduling the vCPU.
//! At N = 50000 on two threads that happened about three times a step. While
//! [`with_warm_pool`] runs its work, each other worker instead polls the
//! pool for jobs ([`rayon::yield_now`]), so it picks up the next pass at
//! once. Work assignment changes, results do not (they never depend on
//! which thread ran a chunk).

use std::sync::atomic::{AtomicBool, Ordering};

/// Runs `work` on the current worker while other workers of its rayon pool
/// poll for jobs instead of sleeping; they return to the pool when `work`
/// returns or panics. `width` is how many threads the work's passes can
/// keep busy (the engine's chunk count): at most `width - 1` workers poll,
/// so a wide pool does not spin cores no pass would use. Outside a pool,
/// or with a single thread to use, this just runs `work`.
///
/// The pollers burn their cores while `work` does serial work (writing a
/// snapshot, say): meant for a pool whose threads are this run's alone.
pub fn with_warm_pool<R>(width: usize, work: impl FnOnce() -> R) -> R {
    let threads = rayon::current_num_threads().min(width);
    let Some(owner) = rayon::current_thread_index() else {
        return work();
    };
    if threads < 2 {
        return work();
    }
    let stop = AtomicBool::new(false);
    /// Sets `stop` however `work` ends, so that the pollers always return.
    struct Stop<'a>(&'a AtomicBool);
    impl Drop for Stop<'_> {
        fn drop(&mut self) {
            self.0.store(true, Ordering::Release);
        }
    }
    // In place: the work stays on this thread (it need not be Send).
    rayon::in_place_scope(|s| {
        for _ in 1..threads {
            s.spawn(|_| poll(&stop, owner));
        }
        let _stop = Stop(&stop);
        work()
    })
}

/// Executes the pool's jobs until `stop`. A poller that lands on the thread
/// running the work (which may pop it while it waits inside a pass) returns
/// at once: polling there would block the work beneath it.
fn poll(stop: &AtomicBool, owner: usize) {
    if rayon::current_thread_index() == Some(owner) {
        return;
    }
    let mut idle = 0u32;
    while !stop.load(Ordering::Acquire) {
        match rayon::yield_now() {
            Some(rayon::Yield::Executed) => idle = 0,
            Some(rayon::Yield::Idle) => {
                idle = idle.wrapping_add(1);
                // Now and then let other processes have the core.
                if idle.is_multiple_of(256) {
                    std::thread::yield_now();
                } else {
                    std::hint::spin_loop();
                }
            }
            None => return,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    #[test]
    fn work_runs_with_and_without_a_pool() {
        assert_eq!(with_warm_pool(4, || 41 + 1), 42);
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let sum: u64 = pool.install(|| {
                with_warm_pool(threads, || {
                    (0..200)
                        .map(|k| (0..1000u64).into_par_iter().map(|i| i * k).sum::<u64>())
                        .sum()
                })
            });
            assert_eq!(sum, 499_500 * 19_900, "{threads} threads");
        }
    }

    #[test]
    fn a_panic_in_the_work_releases_the_pollers() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let r = pool.install(|| {
            std::panic::catch_unwind(|| with_warm_pool(2, || panic!("inside the work")))
        });
        assert!(r.is_err());
        // The pool still works: the poller returned.
        assert_eq!(pool.install(|| (0..10u32).into_par_iter().sum::<u32>()), 45);
    }
}
