//! Real-time plumbing of the deployable runtime: thread set-up, pacing,
//! per-cycle statistics, a lock-free log path and a stop flag.
//!
//! The pieces and how a control loop uses them:
//!
//! - [`setup::apply_rt`] turns the *calling* thread into the real-time
//!   thread: `mlockall`, a pre-faulted stack, CPU affinity and
//!   `SCHED_FIFO`. Each step that the OS refuses becomes a warning with the
//!   OS error and the remedy; nothing fails, and
//!   [`setup::RtReport::print_warnings`] prints them as a banner.
//! - [`pace::Pacer`] wakes the loop on absolute deadlines of
//!   `CLOCK_MONOTONIC` at a set rate (e.g. 200 Hz), without bursting after a
//!   missed deadline; [`pace::ExternalPacing`] produces the same
//!   [`pace::Tick`]s for a loop paced by the robot's RTDE stream (125 or
//!   500 Hz), where the caller says when each packet arrived.
//! - [`stats::CycleStats`] records the period (time between wake-ups), the
//!   wake-up lateness and the compute time (wake-up to end of the tick's
//!   work) of every cycle into fixed histograms, counts overruns
//!   (compute > budget) and their streaks, and summarises them as a table.
//! - [`log::LogQueue`] carries fixed-size `Copy` records from the real-time
//!   thread to a writer thread through heapless's lock-free SPSC queue; the
//!   real-time side never blocks and never allocates, a full queue drops the
//!   record and counts it.
//! - [`signal::StopFlag`] is set by SIGINT/SIGTERM and checked once a tick.
//!
//! A loop then looks like this (nothing in the tick allocates or blocks):
//!
//! ```no_run
//! use std::time::Duration;
//! use tfa_runtime::rt::{log::LogQueue, pace::{MonoTime, Pacer}, setup, signal::StopFlag,
//!     stats::CycleStats};
//!
//! #[derive(Clone, Copy)]
//! struct Rec { index: u64, compute_ns: u64 }
//! fn fmt(r: &Rec, w: &mut dyn std::io::Write) -> std::io::Result<()> {
//!     writeln!(w, "{},{}", r.index, r.compute_ns)
//! }
//!
//! let report = setup::apply_rt(&setup::RtSettings::default());
//! report.print_warnings();
//! let stop = StopFlag::on_termination_signals()?;
//! let mut pacer = Pacer::new(200.0)?;
//! let mut stats = CycleStats::new(pacer.period(), pacer.period());
//! let mut queue: LogQueue<Rec, 4096> = LogQueue::new();
//! let out = std::io::BufWriter::new(std::fs::File::create("run.csv")?);
//! let ((), writer) = queue.run(out, fmt, |log| {
//!     while !stop.is_set() {
//!         let tick = pacer.wait_next();
//!         // ... read sensors, controller step, send command ...
//!         let done = MonoTime::now();
//!         stats.record_tick(&tick, done);
//!         log.push(Rec { index: tick.index, compute_ns: done.since(tick.woke_at).as_nanos() as u64 });
//!         if stats.is_overrun_streak(5) { break; /* safe stop */ }
//!     }
//! });
//! println!("{}", stats.summary());
//! println!("{writer}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Linux only in practice (`clock_nanosleep`, `sched_setaffinity`,
//! `SCHED_FIFO`); on other Unixes the pacer falls back to
//! `std::thread::sleep` and the set-up steps report what they could not do.

pub mod log;
pub mod pace;
pub mod setup;
pub mod signal;
pub mod stats;
