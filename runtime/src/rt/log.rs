//! The real-time thread's log: fixed-size `Copy` records go through a
//! preallocated lock-free single-producer single-consumer queue
//! (`heapless::spsc::Queue`) to a writer thread that formats them and does
//! the blocking I/O.
//!
//! # Design
//!
//! [`LogQueue`] owns the queue (boxed, allocated once in
//! [`LogQueue::new`]) and the shared counters. Its lifetime-bound halves come
//! from [`LogQueue::split`]: a [`LogSender`] for the real-time thread and a
//! [`LogReceiver`] for the writer. The usual way is [`LogQueue::run`], which
//! uses `std::thread::scope`: it spawns the writer thread ("tfa-log"), runs
//! the caller's loop on the *calling* thread (the one [`apply_rt`] set up)
//! with the sender, closes the sender when the loop returns (or panics),
//! lets the writer drain what is left and flush, and returns the loop's
//! result with the [`WriterReport`]. No `'static` queue, no `unsafe`, no
//! leak; the queue can be reused for another run.
//!
//! On the real-time side [`LogSender::push`] never blocks and never
//! allocates: when the queue is full the record is dropped and counted
//! (the report says how many). The writer polls: it drains everything
//! available, then sleeps [`WriterOptions::idle`] (1 ms by default), and
//! flushes every [`WriterOptions::flush_every`] and at the end. After an
//! I/O error it keeps emptying the queue (so the real-time side still never
//! sees it full) but discards the records, and reports the error.
//!
//! The queue holds `N − 1` records (heapless's SPSC queue keeps one slot
//! free); size it for the writer's worst stall: at 500 Hz, `N = 4096` is
//! eight seconds.
//!
//! [`apply_rt`]: super::setup::apply_rt

use std::fmt;
use std::io::{self, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use heapless::spsc::{Consumer, Producer, Queue};

/// Formats one record: called on the writer thread, never on the
/// real-time one.
pub type LogFormatter<T> = fn(&T, &mut dyn Write) -> io::Result<()>;

#[derive(Debug, Default)]
struct Shared {
    dropped: AtomicU64,
    closed: AtomicBool,
}

/// A preallocated lock-free log queue of `N − 1` records of type `T`; see
/// the module documentation.
pub struct LogQueue<T: Copy, const N: usize> {
    queue: Box<Queue<T, N>>,
    shared: Shared,
}

impl<T: Copy, const N: usize> Default for LogQueue<T, N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Copy, const N: usize> fmt::Debug for LogQueue<T, N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LogQueue")
            .field("capacity", &Self::CAPACITY)
            .field("len", &self.queue.len())
            .finish()
    }
}

impl<T: Copy, const N: usize> LogQueue<T, N> {
    /// Records the queue holds.
    pub const CAPACITY: usize = N - 1;

    /// An empty queue, allocated on the heap (keep `N·size_of::<T>()` to a
    /// few MiB: the value may pass through the stack on its way to the
    /// heap).
    pub fn new() -> Self {
        Self {
            queue: Box::new(Queue::new()),
            shared: Shared::default(),
        }
    }

    /// The two halves, for a caller that runs its own writer thread (see
    /// [`run`](Self::run) for the usual way). Resets the dropped count and
    /// the closed flag.
    pub fn split(&mut self) -> (LogSender<'_, T>, LogReceiver<'_, T>) {
        self.shared.dropped.store(0, Ordering::Relaxed);
        self.shared.closed.store(false, Ordering::Relaxed);
        let (producer, consumer) = self.queue.split();
        (
            LogSender {
                producer,
                shared: &self.shared,
                pushed: 0,
            },
            LogReceiver {
                consumer,
                shared: &self.shared,
            },
        )
    }

    /// Runs `rt` on the calling thread with the sender while a writer
    /// thread drains the queue into `out` through `format`, with the
    /// default [`WriterOptions`]; returns `rt`'s result and the writer's
    /// report. See [`run_with`](Self::run_with).
    pub fn run<'q, W, R, F>(
        &'q mut self,
        out: W,
        format: LogFormatter<T>,
        rt: F,
    ) -> (R, WriterReport)
    where
        T: Send,
        W: Write + Send,
        F: FnOnce(&mut LogSender<'q, T>) -> R,
    {
        self.run_with(out, format, WriterOptions::default(), rt)
    }

    /// [`run`](Self::run) with explicit writer options. If the writer
    /// thread cannot be started, `rt` still runs (its records are dropped
    /// and counted) and the report carries the error; a panic in `rt`
    /// closes the sender, lets the writer finish, and is then propagated.
    pub fn run_with<'q, W, R, F>(
        &'q mut self,
        out: W,
        format: LogFormatter<T>,
        options: WriterOptions,
        rt: F,
    ) -> (R, WriterReport)
    where
        T: Send,
        W: Write + Send,
        F: FnOnce(&mut LogSender<'q, T>) -> R,
    {
        let (mut tx, rx) = self.split();
        std::thread::scope(|s| {
            let writer = std::thread::Builder::new()
                .name("tfa-log".into())
                .spawn_scoped(s, move || {
                    let mut out = out;
                    rx.drain_to(&mut out, format, options)
                });
            let result = rt(&mut tx);
            let pushed = tx.pushed();
            let dropped_before_close = tx.dropped();
            drop(tx);
            let report = match writer {
                Ok(handle) => handle.join().unwrap_or_else(|_| WriterReport {
                    written: 0,
                    dropped: dropped_before_close,
                    discarded: pushed,
                    error: Some("the log writer thread panicked".into()),
                }),
                Err(e) => WriterReport {
                    written: 0,
                    dropped: dropped_before_close,
                    discarded: pushed,
                    error: Some(format!("could not start the log writer thread: {e}")),
                },
            };
            (result, report)
        })
    }
}

/// The real-time half of a [`LogQueue`]. Dropping it closes the queue:
/// the writer then drains what is left and stops.
pub struct LogSender<'q, T> {
    producer: Producer<'q, T>,
    shared: &'q Shared,
    pushed: u64,
}

impl<T> fmt::Debug for LogSender<'_, T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LogSender")
            .field("pushed", &self.pushed)
            .field("dropped", &self.dropped())
            .finish()
    }
}

impl<T> LogSender<'_, T> {
    /// Queues `record`; `false` (and the record is dropped and counted)
    /// when the queue is full. Never blocks, never allocates.
    #[inline]
    pub fn push(&mut self, record: T) -> bool {
        match self.producer.enqueue(record) {
            Ok(()) => {
                self.pushed += 1;
                true
            }
            Err(_) => {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Records queued so far.
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    /// Records dropped so far because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Free slots now.
    pub fn free(&self) -> usize {
        self.producer.capacity() - self.producer.len()
    }
}

impl<T> Drop for LogSender<'_, T> {
    fn drop(&mut self) {
        self.shared.closed.store(true, Ordering::Release);
    }
}

/// The writer half of a [`LogQueue`].
pub struct LogReceiver<'q, T> {
    consumer: Consumer<'q, T>,
    shared: &'q Shared,
}

impl<T> fmt::Debug for LogReceiver<'_, T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LogReceiver")
            .field("queued", &self.consumer.len())
            .field("closed", &self.is_closed())
            .finish()
    }
}

/// How the writer thread polls and flushes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriterOptions {
    /// Sleep when the queue is empty (1 ms).
    pub idle: Duration,
    /// Flush at least this often while records arrive (250 ms).
    pub flush_every: Duration,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            idle: Duration::from_millis(1),
            flush_every: Duration::from_millis(250),
        }
    }
}

/// What the writer did.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct WriterReport {
    /// Records formatted into the output.
    pub written: u64,
    /// Records the real-time side dropped because the queue was full.
    pub dropped: u64,
    /// Records taken from the queue but thrown away after an I/O error.
    pub discarded: u64,
    /// The first I/O error (or a writer-thread failure), if any.
    pub error: Option<String>,
}

impl fmt::Display for WriterReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "log: {} records written, {} dropped (queue full)",
            self.written, self.dropped
        )?;
        if self.discarded > 0 {
            write!(f, ", {} discarded after an error", self.discarded)?;
        }
        if let Some(e) = &self.error {
            write!(f, "; error: {e}")?;
        }
        Ok(())
    }
}

impl<T> LogReceiver<'_, T> {
    /// The next record, if any.
    pub fn try_pop(&mut self) -> Option<T> {
        self.consumer.dequeue()
    }

    /// Whether the sender was dropped (records may still be queued).
    pub fn is_closed(&self) -> bool {
        self.shared.closed.load(Ordering::Acquire)
    }

    /// Drains the queue into `out` through `format` until the sender is
    /// closed and the queue is empty, then flushes; see the module
    /// documentation for polling and errors. Meant for the writer thread.
    pub fn drain_to<W: Write + ?Sized>(
        mut self,
        out: &mut W,
        format: LogFormatter<T>,
        options: WriterOptions,
    ) -> WriterReport {
        let mut report = WriterReport::default();
        let mut last_flush = Instant::now();
        let mut unflushed = false;
        loop {
            // Read the flag before draining: whatever was pushed before the
            // close is then in this drain.
            let closed = self.is_closed();
            while let Some(record) = self.consumer.dequeue() {
                if report.error.is_some() {
                    report.discarded += 1;
                    continue;
                }
                let mut dyn_out = DynWrite(out);
                match format(&record, &mut dyn_out) {
                    Ok(()) => {
                        report.written += 1;
                        unflushed = true;
                    }
                    Err(e) => {
                        report.discarded += 1;
                        report.error = Some(e.to_string());
                    }
                }
            }
            if closed {
                break;
            }
            if unflushed && report.error.is_none() && last_flush.elapsed() >= options.flush_every {
                if let Err(e) = out.flush() {
                    report.error = Some(e.to_string());
                }
                last_flush = Instant::now();
                unflushed = false;
            }
            std::thread::sleep(options.idle);
        }
        if report.error.is_none()
            && let Err(e) = out.flush()
        {
            report.error = Some(e.to_string());
        }
        report.dropped = self.shared.dropped.load(Ordering::Relaxed);
        report
    }
}

/// Lets a `?Sized` writer be passed as `&mut dyn Write`.
struct DynWrite<'a, W: Write + ?Sized>(&'a mut W);

impl<W: Write + ?Sized> Write for DynWrite<'_, W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.0.write(buf)
    }
    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.0.write_all(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.0.flush()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use std::sync::{Arc, Barrier};

    fn line(r: &u64, w: &mut dyn Write) -> io::Result<()> {
        writeln!(w, "{r}")
    }

    fn parse(bytes: &[u8]) -> Vec<u64> {
        std::str::from_utf8(bytes)
            .unwrap()
            .lines()
            .map(|l| l.parse().unwrap())
            .collect()
    }

    #[test]
    fn delivers_all_records_in_order() {
        let mut q: LogQueue<u64, 16_384> = LogQueue::new();
        let mut out = Vec::new();
        let (n, report) = q.run(&mut out, line, |tx| {
            let mut ok = 0;
            for k in 0..10_000u64 {
                ok += u64::from(tx.push(k));
            }
            ok
        });
        assert_eq!(n, 10_000);
        assert_eq!(report.written, 10_000);
        assert_eq!(report.dropped, 0);
        assert_eq!(report.error, None);
        assert_eq!(parse(&out), (0..10_000).collect::<Vec<_>>());
        // Reusable, and a small queue with a retrying producer loses nothing.
        let mut small: LogQueue<u64, 8> = LogQueue::new();
        let mut out2 = Vec::new();
        let ((), r2) = small.run(&mut out2, line, |tx| {
            for k in 0..2_000u64 {
                while !tx.push(k) {
                    std::thread::yield_now();
                }
            }
        });
        assert_eq!(r2.written, 2_000);
        assert_eq!(parse(&out2), (0..2_000).collect::<Vec<_>>());
    }

    #[test]
    fn counts_drops_when_the_writer_is_stalled() {
        // No writer at all while pushing: exactly the overflow is dropped.
        let mut q: LogQueue<u64, 16> = LogQueue::new();
        assert_eq!(LogQueue::<u64, 16>::CAPACITY, 15);
        let (mut tx, rx) = q.split();
        let accepted = (0..20u64).filter(|&k| tx.push(k)).count();
        assert_eq!(accepted, 15);
        assert_eq!(tx.dropped(), 5);
        assert_eq!(tx.free(), 0);
        drop(tx);
        let mut out = Vec::new();
        let report = rx.drain_to(&mut out, line, WriterOptions::default());
        assert_eq!((report.written, report.dropped), (15, 5));
        assert_eq!(parse(&out), (0..15).collect::<Vec<_>>());

        // A writer blocked inside `write`: the sender keeps going, drops.
        struct Stalled(Arc<Barrier>, Vec<u8>, bool);
        impl Write for Stalled {
            fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
                if !self.2 {
                    self.2 = true;
                    self.0.wait(); // stalled until the sender is done
                }
                self.1.extend_from_slice(buf);
                Ok(buf.len())
            }
            fn flush(&mut self) -> io::Result<()> {
                Ok(())
            }
        }
        let gate = Arc::new(Barrier::new(2));
        let mut q: LogQueue<u64, 32> = LogQueue::new();
        let ((accepted, dropped), report) =
            q.run(Stalled(gate.clone(), Vec::new(), false), line, |tx| {
                // Wait for the writer to take the first record and stall.
                assert!(tx.push(0));
                while tx.free() < LogQueue::<u64, 32>::CAPACITY {
                    std::thread::yield_now();
                }
                let accepted = (1..100u64).filter(|&k| tx.push(k)).count() as u64;
                let dropped = tx.dropped();
                gate.wait();
                (accepted, dropped)
            });
        assert_eq!(accepted, 31);
        assert_eq!(dropped, 99 - 31);
        assert_eq!(report.dropped, dropped);
        assert_eq!(report.written, 1 + accepted);
    }

    #[test]
    fn io_errors_are_reported_and_the_queue_still_drains() {
        struct Broken;
        impl Write for Broken {
            fn write(&mut self, _: &[u8]) -> io::Result<usize> {
                Err(io::Error::other("disk full"))
            }
            fn flush(&mut self) -> io::Result<()> {
                Ok(())
            }
        }
        let mut q: LogQueue<u64, 64> = LogQueue::new();
        let ((), report) = q.run(Broken, line, |tx| {
            for k in 0..50u64 {
                assert!(tx.push(k));
            }
        });
        assert_eq!(report.written, 0);
        assert_eq!(report.discarded, 50);
        assert!(report.error.as_deref().unwrap_or("").contains("disk full"));
        assert!(report.to_string().contains("disk full"));
    }

    #[test]
    fn a_panicking_loop_does_not_hang_the_writer() {
        let mut q: LogQueue<u64, 64> = LogQueue::new();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            q.run(io::sink(), line, |tx| {
                tx.push(1);
                panic!("loop failed");
            })
        }));
        assert!(r.is_err());
    }
}
