//! The worker pool of `uam study all` and `uam sweep`: `jobs` threads take items from a shared
//! counter, each item runs its own single-threaded pipeline, the results keep the items'
//! order (so the outputs do not depend on `jobs`).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Worker threads for `jobs` (0: the cores available) and `n` items.
pub fn worker_count(jobs: usize, n: usize) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    let j = if jobs == 0 { cores } else { jobs };
    j.clamp(1, n.max(1))
}

/// `f` on every item with `jobs` threads (0: one per core); results in the items' order.
pub fn parallel_map<T: Sync, R: Send>(
    items: &[T],
    jobs: usize,
    f: impl Fn(usize, &T) -> R + Sync,
) -> Vec<R> {
    let order: Vec<usize> = (0..items.len()).collect();
    parallel_map_ordered(items, &order, jobs, f)
}

/// The same, the workers taking the items in `order` (e.g. longest first, so the last one to
/// start is a short one); results still in the items' order. `order` is a permutation of the
/// item indices.
pub fn parallel_map_ordered<T: Sync, R: Send>(
    items: &[T],
    order: &[usize],
    jobs: usize,
    f: impl Fn(usize, &T) -> R + Sync,
) -> Vec<R> {
    let workers = worker_count(jobs, items.len());
    let next = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<R>>> = items.iter().map(|_| Mutex::new(None)).collect();
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| {
                while let Some(&k) = order.get(next.fetch_add(1, Ordering::Relaxed)) {
                    let r = f(k, &items[k]);
                    *slots[k].lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
                }
            });
        }
    });
    slots
        .into_iter()
        .map(|m| {
            m.into_inner()
                .unwrap_or_else(|e| e.into_inner())
                .expect("every item ran: a worker panic propagates out of the scope")
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn keeps_order_whatever_the_jobs() {
        let items: Vec<u64> = (0..50).collect();
        for jobs in [1, 2, 7] {
            let r = super::parallel_map(&items, jobs, |k, x| (k as u64) * 100 + x);
            assert_eq!(r, (0..50).map(|x| x * 101).collect::<Vec<_>>());
            let rev: Vec<usize> = (0..50).rev().collect();
            let r = super::parallel_map_ordered(&items, &rev, jobs, |k, x| (k as u64) * 100 + x);
            assert_eq!(r, (0..50).map(|x| x * 101).collect::<Vec<_>>());
        }
    }
}
