//! CSV log of the simulated cell, one row per controller tick, written by
//! its own thread (the physics thread never blocks on the file).
//!
//! Columns: `t` (wall-clock seconds since start), `timestamp` (the
//! controller timestamp streamed over RTDE), `q1..q6` (rad), `qd1..qd6`
//! (rad/s), `cmd1..cmd6` (the joint-velocity command given to the robot
//! model in that tick, rad/s), `fx, fy, fz` (the contact force on the tool
//! in the base frame, N: `actual_TCP_force`), `runtime_state`,
//! `safety_mode`, `fault_marks` (fault switches so far, see
//! [`super::UrFaults::mark`]: the first row with a new count is the first
//! tick after the switch). `q`, `qd` and the force are the values streamed with
//! that timestamp. Numbers are written in Rust's shortest round-trip form,
//! so they parse back to the exact streamed doubles.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::Duration;

use super::shared::DOF;

/// Rows buffered between the physics thread and the writer.
const CHANNEL_ROWS: usize = 8192;

/// One logged tick.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LogRow {
    pub t: f64,
    pub timestamp: f64,
    pub q: [f64; DOF],
    pub qd: [f64; DOF],
    pub cmd: [f64; DOF],
    pub force: [f64; 3],
    pub runtime_state: u32,
    pub safety_mode: i32,
    pub fault_marks: u64,
}

/// The physics thread's end of the log.
#[derive(Debug)]
pub(crate) struct LogSink {
    tx: SyncSender<LogRow>,
    dropped: u64,
}

impl LogSink {
    /// Queues a row; never blocks (a full queue drops the row and counts it).
    pub(crate) fn push(&mut self, row: LogRow) {
        match self.tx.try_send(row) {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => self.dropped += 1,
        }
    }

    /// Rows dropped so far.
    pub(crate) fn dropped(&self) -> u64 {
        self.dropped
    }
}

fn header() -> String {
    let mut h = String::from("t,timestamp");
    for prefix in ["q", "qd", "cmd"] {
        for j in 1..=DOF {
            let _ = write!(h, ",{prefix}{j}");
        }
    }
    h.push_str(",fx,fy,fz,runtime_state,safety_mode,fault_marks\n");
    h
}

fn write_row(out: &mut impl Write, r: &LogRow, line: &mut String) -> io::Result<()> {
    line.clear();
    let _ = write!(line, "{},{}", r.t, r.timestamp);
    for v in r.q.iter().chain(&r.qd).chain(&r.cmd).chain(&r.force) {
        let _ = write!(line, ",{v}");
    }
    let _ = writeln!(
        line,
        ",{},{},{}",
        r.runtime_state, r.safety_mode, r.fault_marks
    );
    out.write_all(line.as_bytes())
}

fn writer_loop(rx: Receiver<LogRow>, mut out: BufWriter<File>) -> io::Result<()> {
    out.write_all(header().as_bytes())?;
    let mut line = String::with_capacity(512);
    let mut since_flush = 0usize;
    loop {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(row) => {
                write_row(&mut out, &row, &mut line)?;
                since_flush += 1;
                if since_flush >= 250 {
                    out.flush()?;
                    since_flush = 0;
                }
            }
            Err(RecvTimeoutError::Timeout) => {
                out.flush()?;
                since_flush = 0;
            }
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }
    out.flush()
}

/// Creates the file and starts the writer thread; the thread ends (after
/// flushing) when the [`LogSink`] is dropped.
pub(crate) fn start(path: &Path) -> io::Result<(LogSink, JoinHandle<()>)> {
    let file = File::create(path)?;
    let out = BufWriter::with_capacity(1 << 16, file);
    let (tx, rx) = sync_channel(CHANNEL_ROWS);
    let shown = path.display().to_string();
    let handle = std::thread::Builder::new()
        .name("tfa-sim-log".into())
        .spawn(move || {
            if let Err(e) = writer_loop(rx, out) {
                eprintln!("tfa-sim: writing the log {shown} failed: {e}");
            }
        })?;
    Ok((LogSink { tx, dropped: 0 }, handle))
}
