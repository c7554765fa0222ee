//! The real-time loop body makes no heap allocation: 10 000 cycles of
//! `CycleStats::record_tick` + `LogQueue` push of a 64-byte record, with
//! the writer thread draining concurrently.
//!
//! The counting allocator counts every thread's allocations, so the writer
//! must not allocate either during the measured window: its formatter
//! writes (with `core::fmt`, which does not allocate) into a preallocated
//! ring of bytes instead of a growing `Vec`. The writer thread's start-up
//! allocations are kept out of the window by waiting until it has written
//! a warm-up record. This binary holds this one test, so no other test
//! thread allocates meanwhile.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::io::{self, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use tfa_runtime::rt::log::LogQueue;
use tfa_runtime::rt::pace::{MonoTime, Tick};
use tfa_runtime::rt::signal::StopFlag;
use tfa_runtime::rt::stats::CycleStats;
use tfa_tests::alloc::{CountingAllocator, allocations};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// 64 bytes, like a real per-cycle record.
#[derive(Clone, Copy, Debug)]
struct Record {
    index: u64,
    woke_ns: u64,
    done_ns: u64,
    period_ns: u64,
    compute_ns: u64,
    overrun: u64,
    u: [f64; 2],
}

const _: () = assert!(std::mem::size_of::<Record>() == 64);

fn format(r: &Record, w: &mut dyn Write) -> io::Result<()> {
    writeln!(
        w,
        "{},{},{},{},{},{},{:.6},{:.6}",
        r.index, r.woke_ns, r.done_ns, r.period_ns, r.compute_ns, r.overrun, r.u[0], r.u[1]
    )
}

/// A preallocated byte ring: writes wrap around, nothing grows.
struct Ring {
    buf: Box<[u8]>,
    pos: usize,
    lines: Arc<AtomicU64>,
    bytes: u64,
}

impl Write for Ring {
    fn write(&mut self, data: &[u8]) -> io::Result<usize> {
        for &b in data {
            self.buf[self.pos] = b;
            self.pos = (self.pos + 1) % self.buf.len();
            if b == b'\n' {
                self.lines.fetch_add(1, Ordering::Release);
            }
        }
        self.bytes += data.len() as u64;
        Ok(data.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

#[test]
fn loop_body_allocates_nothing() {
    const CYCLES: u64 = 10_000;
    let period = Duration::from_millis(2);
    let mut stats = CycleStats::new(period, period);
    let mut queue: LogQueue<Record, 16_384> = LogQueue::new();
    let stop = StopFlag::new();
    let lines = Arc::new(AtomicU64::new(0));
    let ring = Ring {
        buf: vec![0u8; 1 << 16].into_boxed_slice(),
        pos: 0,
        lines: lines.clone(),
        bytes: 0,
    };

    let (window, report) = queue.run(ring, format, |log| {
        // Warm-up: wait until the writer thread is up and has formatted a
        // record, so its start-up allocations are behind us.
        assert!(log.push(Record {
            index: u64::MAX,
            woke_ns: 0,
            done_ns: 0,
            period_ns: 0,
            compute_ns: 0,
            overrun: 0,
            u: [0.0; 2],
        }));
        while lines.load(Ordering::Acquire) < 1 {
            std::thread::sleep(Duration::from_millis(1));
        }

        let before = allocations();
        let mut last: Option<MonoTime> = None;
        let mut acc = 0.0f64;
        for k in 0..CYCLES {
            if stop.is_set() {
                break;
            }
            let woke = MonoTime::now();
            // A little stand-in work.
            for j in 0..16 {
                acc = std::hint::black_box(acc + (k * 16 + j) as f64 * 1e-9);
            }
            let done = MonoTime::now();
            let tick = Tick {
                index: k,
                deadline: woke,
                woke_at: woke,
                lateness: Duration::ZERO,
                missed: 0,
                since_last: last.map(|l| woke.since(l)),
            };
            last = Some(woke);
            let overrun = stats.record_tick(&tick, done);
            let _ = stats.is_overrun_streak(5);
            log.push(Record {
                index: k,
                woke_ns: woke.as_nanos(),
                done_ns: done.as_nanos(),
                period_ns: tick.since_last.map_or(0, |p| p.as_nanos() as u64),
                compute_ns: done.nanos_since(woke),
                overrun: u64::from(overrun),
                u: [acc, -acc],
            });
        }
        // Let the writer drain the window's records inside the window, so
        // its formatting is counted too.
        while lines.load(Ordering::Acquire) < CYCLES + 1 {
            std::thread::sleep(Duration::from_millis(1));
        }
        allocations() - before
    });

    assert_eq!(window, 0, "allocations during {CYCLES} loop cycles");
    assert_eq!(report.error, None);
    assert_eq!(report.dropped, 0);
    assert_eq!(report.written, CYCLES + 1);
    assert_eq!(stats.cycles(), CYCLES);
    assert_eq!(stats.summary().period.count, CYCLES - 1);
}
