//! Many jobs in parallel without deep stacks. A rayon worker that waits inside one job (an
//! episode's parallel ray casting, a search's scope) runs other queued tasks on the same stack
//! meanwhile; in a parallel loop over thousands of episodes those tasks are more episodes, so
//! the nesting can grow thousands deep and overflow the worker's stack. Here the pool runs one
//! lane per thread, each taking the next job from a shared counter: a waiting worker can only
//! pick up a lane not yet started, so the nesting is bounded by the number of lanes, and a
//! thread that is free takes the next job (no round waits for its slowest job).

use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use sylva_env::error::Result;

/// `f(0), …, f(n − 1)` in parallel in the current pool, the results in order; after an error no
/// new job starts, and the error of the lowest job index is returned.
pub fn try_map<T: Send>(n: usize, f: impl Fn(usize) -> Result<T> + Sync) -> Result<Vec<T>> {
    let lanes = rayon::current_num_threads().min(n).max(1);
    let (next, failed) = (AtomicUsize::new(0), AtomicBool::new(false));
    let done: Vec<Vec<(usize, Result<T>)>> = (0..lanes)
        .into_par_iter()
        .map(|_| {
            let mut mine = Vec::new();
            while !failed.load(Ordering::Relaxed) {
                let j = next.fetch_add(1, Ordering::Relaxed);
                if j >= n {
                    break;
                }
                let r = f(j);
                if r.is_err() {
                    failed.store(true, Ordering::Relaxed);
                }
                mine.push((j, r));
            }
            mine
        })
        .collect();
    let mut slots: Vec<Option<Result<T>>> = (0..n).map(|_| None).collect();
    for (j, r) in done.into_iter().flatten() {
        slots[j] = Some(r);
    }
    // Jobs start in index order and every started job finishes, so the results run without a
    // gap up to the first error.
    let mut out = Vec::with_capacity(n);
    for s in slots {
        match s {
            Some(Ok(v)) => out.push(v),
            Some(Err(e)) => return Err(e),
            None => unreachable!("a job after an error is reached only through that error"),
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    #[test]
    fn results_keep_their_order_and_the_first_error_wins() {
        let v = super::try_map(1000, |j| Ok(j * 2)).unwrap();
        assert_eq!(v, (0..1000).map(|j| j * 2).collect::<Vec<_>>());
        let e = super::try_map(1000, |j| {
            if j % 300 == 299 { Err(sylva_env::error::Error::input(format!("job {j}"))) } else { Ok(j) }
        });
        assert_eq!(e.unwrap_err().to_string(), "job 299");
        assert!(super::try_map(0, Ok::<usize, _>).unwrap().is_empty());
    }

    #[test]
    fn thousands_of_jobs_that_wait_on_nested_work_do_not_nest() {
        // Each job waits on every pool thread; in one plain parallel loop a worker waiting there
        // starts further jobs on its own stack (about half of them, nested, on 2 threads).
        // Measured per thread.
        use std::cell::Cell;
        use std::sync::atomic::{AtomicUsize, Ordering};
        thread_local!(static DEPTH: Cell<usize> = const { Cell::new(0) });
        let deepest = AtomicUsize::new(0);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        pool.install(|| {
            super::try_map(1000, |j| {
                let d = DEPTH.with(|c| {
                    c.set(c.get() + 1);
                    c.get()
                });
                deepest.fetch_max(d, Ordering::SeqCst);
                // Wait until every pool thread has run a closure (as setting every thread's
                // float mode does): the waiting worker runs queued tasks meanwhile.
                rayon::broadcast(|_| ());
                let s = j as u64;
                DEPTH.with(|c| c.set(c.get() - 1));
                Ok(s)
            })
            .unwrap()
        });
        // A lane started inside another's wait adds one level: two lanes, two levels at most.
        let d = deepest.into_inner();
        assert!(d <= 2, "{d} jobs nested on one thread");
    }
}
