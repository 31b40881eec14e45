//! The thread pool owned by one instance: every call of the instance runs inside it (also
//! the force evaluation of `World::new`), so that no work reaches rayon's process-wide pool,
//! whose threads would live until the process exits and keep the library mapped after
//! `dlclose`.
//!
//! The pool's threads are started here with `pthread_create`, and joined with
//! `pthread_join` when the pool is dropped (in `fmi2FreeInstance`, or when `threads`
//! changes): when the drop returns, no thread runs code of the library any more and their
//! thread-local destructors have run. Not with `std::thread::spawn`: it reads std's
//! thread-local spawn hooks on the *calling* thread, which registers a thread-local
//! destructor on the host's thread, and glibc keeps a library loaded while any thread holds
//! one of its destructors, so `dlclose` would leave the library mapped until the host's
//! thread exits (measured: one mapped copy per instantiate / free / dlclose cycle).

use std::ffi::{c_void, CString};
use std::io;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// A rayon pool whose threads are joined when it is dropped.
#[derive(Debug)]
pub struct InstancePool {
    /// `Some` until dropped.
    pool: Option<rayon::ThreadPool>,
    /// The worker threads, as started by [`spawn_worker`].
    threads: Vec<libc::pthread_t>,
    /// The `threads` setting it was built for.
    setting: u32,
    /// Worker threads that have started and not yet returned from [`worker_main`].
    running: Arc<AtomicUsize>,
}

/// What a worker thread is started with: rayon's worker, and the pool's count of running
/// workers, which the thread decrements as the last thing it does.
struct WorkerStart {
    worker: rayon::ThreadBuilder,
    running: Arc<AtomicUsize>,
}

/// The body of a worker thread: runs the rayon worker until the pool ends.
extern "C" fn worker_main(arg: *mut c_void) -> *mut c_void {
    // SAFETY: `arg` is the `Box<WorkerStart>` leaked by `spawn_worker` for this thread
    // only; it is taken back exactly once, here.
    let start = unsafe { Box::from_raw(arg.cast::<WorkerStart>()) };
    let WorkerStart { worker, running } = *start;
    // rayon catches the panics of jobs; this one keeps anything else from unwinding out of
    // an `extern "C"` function.
    let _ = catch_unwind(AssertUnwindSafe(move || worker.run()));
    running.fetch_sub(1, Ordering::SeqCst);
    std::ptr::null_mut()
}

/// Starts one worker thread (default pthread attributes: the process's default stack size),
/// named `name` (at most 15 bytes, the Linux limit; longer names are cut).
fn spawn_worker(
    worker: rayon::ThreadBuilder,
    name: &str,
    running: &Arc<AtomicUsize>,
) -> io::Result<libc::pthread_t> {
    running.fetch_add(1, Ordering::SeqCst);
    let start = WorkerStart {
        worker,
        running: Arc::clone(running),
    };
    let arg = Box::into_raw(Box::new(start)).cast::<c_void>();
    let mut thread: libc::pthread_t = 0;
    // SAFETY: `thread` is a valid out-pointer, NULL attributes mean the defaults,
    // `worker_main` has the required signature and takes ownership of `arg`.
    let rc = unsafe { libc::pthread_create(&mut thread, std::ptr::null(), worker_main, arg) };
    if rc != 0 {
        // SAFETY: the thread was not started, so `arg` is still ours, from `Box::into_raw`.
        drop(unsafe { Box::from_raw(arg.cast::<WorkerStart>()) });
        running.fetch_sub(1, Ordering::SeqCst);
        return Err(io::Error::from_raw_os_error(rc));
    }
    let mut cut = name.len().min(15);
    while !name.is_char_boundary(cut) {
        cut -= 1;
    }
    if let Ok(cname) = CString::new(&name[..cut]) {
        // SAFETY: `thread` is a live thread we started, `cname` a NUL-terminated string of
        // at most 15 bytes; a failure only leaves the thread unnamed.
        unsafe { libc::pthread_setname_np(thread, cname.as_ptr()) };
    }
    Ok(thread)
}

impl InstancePool {
    /// A pool for the `threads` setting: that many threads, or for 0 one per core (rayon's
    /// default count: `RAYON_NUM_THREADS` if set, else the available parallelism). The
    /// threads are named `agglo <instance name>` (cut to 15 bytes).
    pub fn new(setting: u32, instance_name: &str) -> Result<Self, String> {
        let name = format!("agglo {instance_name}");
        let mut threads = Vec::new();
        let running = Arc::new(AtomicUsize::new(0));
        let built = rayon::ThreadPoolBuilder::new()
            .num_threads(setting as usize)
            .spawn_handler(|worker| {
                threads.push(spawn_worker(worker, &name, &running)?);
                Ok(())
            })
            .build();
        let mut pool = InstancePool {
            pool: None,
            threads,
            setting,
            running,
        };
        match built {
            Ok(p) => {
                pool.pool = Some(p);
                Ok(pool)
            }
            // Dropping `pool` joins the threads started before the failure (rayon ends
            // them when the build fails).
            Err(e) => Err(format!(
                "threads = {setting}: cannot start the thread pool: {e}"
            )),
        }
    }

    /// The `threads` setting it was built for.
    pub fn setting(&self) -> u32 {
        self.setting
    }

    /// Number of worker threads.
    pub fn num_threads(&self) -> usize {
        self.pool
            .as_ref()
            .map_or(0, rayon::ThreadPool::current_num_threads)
    }

    /// A live count of the pool's worker threads that have not yet returned (0 once the pool
    /// has been dropped, since the drop joins them).
    pub fn running_workers(&self) -> Arc<AtomicUsize> {
        Arc::clone(&self.running)
    }

    /// Runs `op` on one of the pool's threads; rayon's parallel iterators inside it use this
    /// pool. A panic in `op` is propagated to the caller.
    pub fn install<R: Send>(&self, op: impl FnOnce() -> R + Send) -> R {
        match &self.pool {
            Some(pool) => pool.install(op),
            None => op(),
        }
    }
}

impl Drop for InstancePool {
    /// Ends the workers and waits until every thread has exited. Must not run on one of the
    /// pool's own threads (it would wait for itself): the instance drops its pool only
    /// between calls, outside [`InstancePool::install`].
    fn drop(&mut self) {
        drop(self.pool.take());
        for thread in self.threads.drain(..) {
            // SAFETY: a thread started by `spawn_worker`, joinable (never detached) and
            // joined only here, once. rayon ends it now that the pool is dropped.
            unsafe { libc::pthread_join(thread, std::ptr::null_mut()) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    /// Threads of this process whose name (comm) is `name`, once that count is `expected`,
    /// or after 10 s. One listing of /proc/self/task can miss a thread while other tests'
    /// threads come and go (the kernel's listing is by position), and after pthread_join
    /// the kernel may list an exited thread for a moment longer, so the count is polled.
    fn threads_named(name: &str, expected: usize) -> usize {
        let count = || {
            std::fs::read_dir("/proc/self/task")
                .unwrap()
                .filter_map(|e| std::fs::read_to_string(e.ok()?.path().join("comm")).ok())
                .filter(|c| c.trim_end() == name)
                .count()
        };
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        loop {
            let n = count();
            if n == expected || std::time::Instant::now() > deadline {
                return n;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }

    #[test]
    fn work_runs_on_the_pool_and_its_threads_are_gone_after_drop() {
        let pool = InstancePool::new(3, "pooltest").unwrap();
        assert_eq!(pool.num_threads(), 3);
        assert_eq!(threads_named("agglo pooltest", 3), 3);
        // Parallel iterators inside install run on this pool, not the global one.
        assert_eq!(pool.install(rayon::current_num_threads), 3);
        let on_pool: Vec<bool> = pool.install(|| {
            (0..64)
                .into_par_iter()
                .map(|_| rayon::current_thread_index().is_some())
                .collect()
        });
        assert!(on_pool.iter().all(|&b| b));
        let sum: u64 = pool.install(|| (0..1000u64).into_par_iter().sum());
        assert_eq!(sum, 999 * 1000 / 2);
        let running = pool.running_workers();
        assert_eq!(running.load(Ordering::SeqCst), 3);
        drop(pool);
        // Joined: when the drop returns, every worker has returned from `worker_main`. A drop
        // that only signalled rayon to end its threads would leave them still running here.
        assert_eq!(running.load(Ordering::SeqCst), 0);
        // And the kernel removes them.
        assert_eq!(threads_named("agglo pooltest", 0), 0);
    }

    #[test]
    fn zero_means_one_thread_per_core() {
        let pool = InstancePool::new(0, "zerotest").unwrap();
        let expected = std::env::var("RAYON_NUM_THREADS")
            .ok()
            .and_then(|v| v.parse::<usize>().ok())
            .filter(|&n| n > 0)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        assert_eq!(pool.num_threads(), expected);
        assert_eq!(threads_named("agglo zerotest", expected), expected);
        assert_eq!(pool.setting(), 0);
    }

    #[test]
    fn a_long_instance_name_is_cut_to_the_linux_limit() {
        let pool = InstancePool::new(1, "a-very-long-instance-name").unwrap();
        // "agglo a-very-long-instance-name" cut to 15 bytes.
        assert_eq!(threads_named("agglo a-very-lo", 1), 1);
        drop(pool);
    }
}
