//! The worker pool of `uam study all` and `uam sweep`: `jobs` threads take items from a shared
//! counter, each item runs its own single-threaded pipeline, the results keep the items'
//! order (so the outputs do not depend on `jobs`).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex};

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

/// [`parallel_map_ordered`] with dependencies: item `k` starts only once every item in
/// `after[k]` is done. A free worker takes the first ready item in `order`, and waits only when
/// nothing is ready (so `uam study all` draws a comparison while the last runs still go,
/// instead of after all of them). `after` must not make a cycle.
pub fn parallel_map_after<T: Sync, R: Send>(
    items: &[T],
    order: &[usize],
    after: &[Vec<usize>],
    jobs: usize,
    f: impl Fn(usize, &T) -> R + Sync,
) -> Vec<R> {
    struct Queue {
        waiting: Vec<usize>,
        done: Vec<bool>,
        /// A worker panicked: the others stop waiting (the scope then propagates the panic).
        abandoned: bool,
    }
    /// Wakes the waiting workers when an item's call unwinds.
    struct OnPanic<'a>(&'a Mutex<Queue>, &'a Condvar);
    impl Drop for OnPanic<'_> {
        fn drop(&mut self) {
            if std::thread::panicking() {
                self.0.lock().unwrap_or_else(|e| e.into_inner()).abandoned = true;
                self.1.notify_all();
            }
        }
    }
    let workers = worker_count(jobs, items.len());
    let queue = Mutex::new(Queue {
        waiting: order.to_vec(),
        done: vec![false; items.len()],
        abandoned: false,
    });
    let changed = Condvar::new();
    let slots: Vec<Mutex<Option<R>>> = items.iter().map(|_| Mutex::new(None)).collect();
    let ready = |q: &Queue, k: usize| after.get(k).is_none_or(|d| d.iter().all(|&j| q.done[j]));
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let k = {
                    let mut q = queue.lock().unwrap_or_else(|e| e.into_inner());
                    loop {
                        if q.waiting.is_empty() || q.abandoned {
                            return;
                        }
                        if let Some(i) = q.waiting.iter().position(|&k| ready(&q, k)) {
                            break q.waiting.remove(i);
                        }
                        q = changed.wait(q).unwrap_or_else(|e| e.into_inner());
                    }
                };
                let guard = OnPanic(&queue, &changed);
                let r = f(k, &items[k]);
                drop(guard);
                *slots[k].lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
                queue.lock().unwrap_or_else(|e| e.into_inner()).done[k] = true;
                changed.notify_all();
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

    #[test]
    fn an_item_starts_only_after_its_dependencies() {
        use std::sync::atomic::{AtomicBool, Ordering};
        // Item 0 waits for 3 and 4, item 1 for 0; the order asks for them first.
        let items: Vec<usize> = (0..6).collect();
        let after = vec![vec![3, 4], vec![0], vec![], vec![], vec![], vec![]];
        let done: Vec<AtomicBool> = items.iter().map(|_| AtomicBool::new(false)).collect();
        for jobs in [1, 2, 4] {
            done.iter().for_each(|d| d.store(false, Ordering::SeqCst));
            let r = super::parallel_map_after(&items, &[0, 1, 2, 3, 4, 5], &after, jobs, |k, x| {
                for &j in &after[k] {
                    assert!(done[j].load(Ordering::SeqCst), "{k} started before {j}");
                }
                std::thread::sleep(std::time::Duration::from_millis(2));
                done[k].store(true, Ordering::SeqCst);
                x * 10
            });
            assert_eq!(r, vec![0, 10, 20, 30, 40, 50]);
        }
    }
}
