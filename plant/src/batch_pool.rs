//! Row batches handed from a loop to the trajectory logger by pointer. A fixed set of boxed
//! batches, allocated before the loop, circulates: the loop fills one in place, sends it (a
//! pointer) and takes an empty one; the logger writes a batch and drops it, which gives it
//! back. Handing over a batch then copies nothing and allocates nothing: sent by value, each
//! batch (~30 kB) was copied into the queue's slot and out again, and on two cores every
//! cache line of it crossed between them twice.

use std::ops::{Deref, DerefMut};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::time::Duration;

use crate::record::TickRecord;
use crate::trajectory::{LoggedRows, Row, RowBatch};

/// A batch on loan from its [`BatchPool`]; dropped, it goes back.
pub struct Pooled {
    batch: Option<Box<RowBatch>>,
    home: SyncSender<Box<RowBatch>>,
}

impl Deref for Pooled {
    type Target = RowBatch;
    fn deref(&self) -> &RowBatch {
        // Only `drop` takes the batch out.
        self.batch.as_deref().unwrap_or(&RowBatch::EMPTY)
    }
}

impl DerefMut for Pooled {
    fn deref_mut(&mut self) -> &mut RowBatch {
        self.batch.get_or_insert_with(|| Box::new(RowBatch::EMPTY))
    }
}

impl Drop for Pooled {
    fn drop(&mut self) {
        if let Some(b) = self.batch.take() {
            // The pool has room for every batch it made; a pool already gone frees it here.
            let _ = self.home.try_send(b);
        }
    }
}

impl LoggedRows for Pooled {
    fn rows(&self) -> &[Row] {
        &self.rows[..self.len]
    }
}

/// The logger kept every batch for longer than the wait allowed.
#[derive(Debug, thiserror::Error)]
#[error("the trajectory logger gave no batch back for {0:?}")]
pub struct Stalled(pub Duration);

/// The batches of one run's logger.
pub struct BatchPool {
    home: SyncSender<Box<RowBatch>>,
    free: Receiver<Box<RowBatch>>,
}

impl BatchPool {
    /// `n` (at least one) batches, allocated here.
    pub fn new(n: usize) -> BatchPool {
        let n = n.max(1);
        let (home, free) = sync_channel(n);
        for _ in 0..n {
            // Room for n: never fails.
            let _ = home.try_send(Box::new(RowBatch::EMPTY));
        }
        BatchPool { home, free }
    }

    /// An empty batch: at once while the logger keeps up, else when it gives one back,
    /// waiting at most `wait` (`None`: as long as it takes).
    pub fn take(&self, wait: Option<Duration>) -> Result<Pooled, Stalled> {
        // `self.home` lives as long as the pool, so the queue never disconnects.
        let got = match wait {
            Some(w) => self.free.recv_timeout(w).map_err(|_| Stalled(w)),
            None => self.free.recv().map_err(|_| Stalled(Duration::MAX)),
        };
        let mut batch = got?;
        batch.len = 0;
        Ok(Pooled {
            batch: Some(batch),
            home: self.home.clone(),
        })
    }
}

/// Why a row did not reach the logger.
#[derive(Debug, thiserror::Error)]
pub enum SendError {
    #[error(transparent)]
    Stalled(#[from] Stalled),
    /// The logger stopped (on an I/O error: its result says which).
    #[error("the trajectory logger stopped")]
    Stopped,
}

/// A loop's side of the logger: the batch it fills, the pool and the queue to the logger.
pub struct BatchSender {
    tx: SyncSender<Pooled>,
    pool: BatchPool,
    batch: Pooled,
    wait: Option<Duration>,
}

impl BatchSender {
    /// `n` batches (allocated here) and the queue's receiving end, for the logger; a full
    /// batch waits at most `wait` (`None`: as long as it takes) for the logger to give one
    /// back.
    pub fn new(n: usize, wait: Option<Duration>) -> (BatchSender, Receiver<Pooled>) {
        let pool = BatchPool::new(n);
        // The pool is full: the first take does not wait.
        let batch = pool.take(Some(Duration::ZERO)).unwrap_or_else(|_| Pooled {
            batch: Some(Box::new(RowBatch::EMPTY)),
            home: pool.home.clone(),
        });
        // Room for every batch the pool holds: sending never waits.
        let (tx, rx) = sync_channel(n.max(1));
        let sender = BatchSender {
            tx,
            pool,
            batch,
            wait,
        };
        (sender, rx)
    }

    /// Writes the tick's row into the batch; a full batch goes to the logger.
    pub fn push_record(&mut self, rec: &TickRecord) -> Result<(), SendError> {
        if !self.batch.push_record(rec) {
            return Ok(());
        }
        let next = self.pool.take(self.wait)?;
        let full = std::mem::replace(&mut self.batch, next);
        self.send(full)
    }

    /// Sends the rows not sent yet (at the run's end).
    pub fn flush(&mut self) -> Result<(), SendError> {
        if self.batch.len == 0 {
            return Ok(());
        }
        let next = self.pool.take(self.wait)?;
        let rest = std::mem::replace(&mut self.batch, next);
        self.send(rest)
    }

    fn send(&self, batch: Pooled) -> Result<(), SendError> {
        match self.tx.try_send(batch) {
            Ok(()) => Ok(()),
            // Full cannot happen (room for every batch); either way the logger is not there.
            Err(TrySendError::Disconnected(_) | TrySendError::Full(_)) => Err(SendError::Stopped),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dropped_batch_comes_back_empty_and_a_held_pool_runs_dry() {
        let pool = BatchPool::new(2);
        let mut a = pool.take(Some(Duration::ZERO)).unwrap();
        a.push(RowBatch::EMPTY.rows[0]);
        let b = pool.take(Some(Duration::ZERO)).unwrap();
        assert!(pool.take(Some(Duration::from_millis(1))).is_err());
        drop(a);
        let c = pool.take(Some(Duration::ZERO)).unwrap();
        assert_eq!(c.len, 0);
        assert_eq!(b.rows().len(), 0);
    }
}
