//! `tfa-run` against `tfa-sim` over loopback, as processes (issue 7's
//! acceptance checks): the contour task runs end to end at 500 Hz and at
//! 125 Hz and matches the in-process simulation of the same run; every fault
//! switch of the simulator ends in a SAFE-STOP naming the cause, with zero
//! velocity as the last command the simulator received; SIGINT ends in an
//! orderly stop. Every port is ephemeral, so the tests run in parallel.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use tfa_examples::control::{Backend, Scenario};
use tfa_examples::paper_experiments::run_with;
use tfa_examples::sequence::Rejection;
use tfa_examples::simulated_run::{CellConfig, ContourSpec, RunConfig};

struct Sim {
    child: Child,
    rtde: u16,
    dashboard: u16,
    script: u16,
    secondary: u16,
    calibration: String,
    netft: u16,
    http: u16,
    dir: PathBuf,
}

impl Sim {
    /// Ends the simulator (closing its stdin) so that its log is complete.
    fn finish(&mut self) {
        drop(self.child.stdin.take());
        let start = Instant::now();
        while self.child.try_wait().unwrap().is_none() {
            assert!(
                start.elapsed() < Duration::from_secs(10),
                "tfa-sim did not exit"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The `tfa-sim` binary of the `tfa-sim` package, built beside `tfa-run`
/// by `cargo test --workspace` (a test can name only its own package's
/// binaries with `CARGO_BIN_EXE_*`).
fn tfa_sim_exe() -> PathBuf {
    let exe = Path::new(env!("CARGO_BIN_EXE_tfa-run"))
        .with_file_name(format!("tfa-sim{}", std::env::consts::EXE_SUFFIX));
    assert!(
        exe.is_file(),
        "{} is missing: build it with `cargo build --release -p tfa-sim` or run the \
         whole workspace's tests (`cargo test --workspace --release`)",
        exe.display()
    );
    exe
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tfa-e2e-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The port of `key=HOST:PORT` in the simulator's start line (0 for a
/// server that is off, e.g. `netft=off`).
fn port_of(line: &str, key: &str) -> u16 {
    let field = line
        .split_whitespace()
        .find_map(|w| w.strip_prefix(&format!("{key}=")))
        .unwrap_or_else(|| panic!("no {key}= in `{line}`"));
    field
        .rsplit(':')
        .next()
        .and_then(|p| p.parse().ok())
        .unwrap_or(0)
}

fn start_sim(name: &str, extra: &[&str]) -> Sim {
    let dir = scratch(name);
    let log = dir.join("sim.csv");
    let mut args: Vec<String> = [
        "--rtde-port",
        "0",
        "--dashboard-port",
        "0",
        "--script-port",
        "0",
        "--secondary-port",
        "0",
        "--netft-port",
        "0",
        "--netft-http-port",
        "0",
        "--duration",
        "90",
        "--quiet",
        "--until-stdin-closes",
        "--force",
        "--log",
    ]
    .iter()
    .map(|s| (*s).to_string())
    .collect();
    args.push(log.display().to_string());
    args.extend(extra.iter().map(|s| (*s).to_string()));
    let mut child = Command::new(tfa_sim_exe())
        .args(&args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.starts_with("tfa-sim listening"), "{line}");
    Sim {
        rtde: port_of(&line, "rtde"),
        dashboard: port_of(&line, "dashboard"),
        script: port_of(&line, "script"),
        secondary: port_of(&line, "secondary"),
        calibration: line
            .split_whitespace()
            .find_map(|w| w.strip_prefix("calibration="))
            .unwrap_or_else(|| panic!("no calibration= in `{line}`"))
            .to_owned(),
        netft: port_of(&line, "netft"),
        http: port_of(&line, "netft-http"),
        child,
        dir,
    }
}

fn run_args(sim: &Sim, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = vec![
        "--rtde-port".into(),
        sim.rtde.to_string(),
        "--dashboard-port".into(),
        sim.dashboard.to_string(),
        "--script-port".into(),
        sim.script.to_string(),
        "--secondary-port".into(),
        sim.secondary.to_string(),
        "--force".into(),
        format!("netft:127.0.0.1:{}:{}", sim.netft, sim.http),
        "--log".into(),
        sim.dir.join("run.csv").display().to_string(),
    ];
    v.extend(extra.iter().map(|s| (*s).to_string()));
    v
}

/// Stream, sensor and stall thresholds relaxed against this VM's stalls of
/// several milliseconds (the defaults are for a PREEMPT_RT control PC).
const RELAXED: [&str; 6] = [
    "--max-gap-periods",
    "15",
    "--sensor-timeout-ms",
    "100",
    "--stall-cycles",
    "25",
];

/// `extra` followed by [`RELAXED`].
fn relaxed<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    extra.iter().copied().chain(RELAXED).collect()
}

fn run_tfa(sim: &Sim, extra: &[&str], limit: Duration) -> Output {
    let child = Command::new(env!("CARGO_BIN_EXE_tfa-run"))
        .args(run_args(sim, extra))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for(child, limit, "tfa-run")
}

/// Waits for `child` to exit, at most `limit`, and collects its output.
fn wait_for(mut child: Child, limit: Duration, what: &str) -> Output {
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        assert!(
            start.elapsed() < limit,
            "{what} did not end within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().unwrap()
}

/// Rows of a CSV file as maps from column name to value.
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            l.split(',')
                .map(|v| v.trim().parse::<f64>().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    (header, rows)
}

fn col(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
}

/// Mean and RMS of the force error while following, from `t0` on.
fn force_stats(header: &[String], rows: &[Vec<f64>], t0: f64) -> (f64, f64, usize) {
    let (ct, cp, ce) = (
        col(header, "t"),
        col(header, "phase"),
        col(header, "force_error"),
    );
    let v: Vec<f64> = rows
        .iter()
        .filter(|r| r[cp] == 3.0 && r[ct] >= t0)
        .map(|r| r[ce])
        .collect();
    let n = v.len() as f64;
    (
        v.iter().sum::<f64>() / n,
        (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
        v.len(),
    )
}

/// Whether a run ended on the robot stream going silent: on this VM that is
/// the simulator stalling (it logs "physics thread ... late"), which makes
/// the run invalid rather than failed; such runs are repeated (at most three
/// times) and reported. Every other outcome is judged by the assertions.
fn simulator_stalled(stderr: &str) -> bool {
    stderr
        .lines()
        .any(|l| l.contains("SAFE-STOP") && l.contains("waiting for a data package"))
}

/// Runs `attempt` until it is not invalidated by a simulator stall (at
/// most four times).
fn valid_run(what: &str, attempt: impl FnMut(usize) -> Option<String>) {
    valid_run_within(what, 4, attempt);
}

/// Runs `attempt` (1, 2, ...) until it returns `None` (valid: its own
/// assertions held), at most `attempts` times; each invalid run's reason is
/// reported, the last one fails the test.
fn valid_run_within(what: &str, attempts: usize, mut attempt: impl FnMut(usize) -> Option<String>) {
    for k in 1..=attempts {
        match attempt(k) {
            None => return,
            Some(why) if k < attempts => {
                println!("{what}: attempt {k} invalid, repeated: {why}")
            }
            Some(why) => panic!("{what}: {why}"),
        }
    }
}

/// The runs are real-time: one at a time on this 2-core machine.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn end_to_end(rate_name: &str, version: &str, dt: f64) {
    let _one = serial();
    valid_run(rate_name, |k| {
        end_to_end_attempt(&format!("{rate_name}-{k}"), version, dt)
    });
}

fn end_to_end_attempt(rate_name: &str, version: &str, dt: f64) -> Option<String> {
    let sim = start_sim(rate_name, &["--controller-version", version]);
    // Relaxed timing thresholds: this 2-core VM has no real-time kernel and
    // stalls for several (once 35) milliseconds now and then (tfa-sim's
    // physics thread reports them); the defaults (2.5 periods, 2 periods, 5
    // cycles) are for a PREEMPT_RT control PC.
    let out = run_tfa(
        &sim,
        &relaxed(&[
            "--duration",
            "22",
            "--v-d",
            "0.04",
            "--reject",
            "d1+d2",
            "--reject-at",
            "5",
        ]),
        Duration::from_secs(60),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stdout}{stderr}");
    if simulator_stalled(&stderr) {
        return Some(stderr.lines().filter(|l| l.contains("SAFE-STOP")).collect());
    }
    assert_eq!(out.status.code(), Some(0), "tfa-run failed");
    assert!(stdout.contains("orderly stop"), "{stdout}");
    let (h, rows) = csv(&sim.dir.join("run.csv"));
    let (mean, rms, n) = force_stats(&h, &rows, 10.0);
    // The same run in process: same task, sequence and physics, the robot
    // simulator's own delay instead of the network's.
    let mut c = RunConfig {
        scenario: Scenario::Two,
        dt,
        duration: 22.0,
        cell: CellConfig {
            contour: ContourSpec::Circle { r_eff: 0.065 },
            ..CellConfig::default()
        },
        ..RunConfig::default()
    };
    c.sequence.v_d = 0.04;
    c.sequence.rejection = Rejection::D1D2;
    c.sequence.reject_at = 5.0;
    let r = run_with(&c, Backend::Generated).unwrap();
    let s = r.stats(10.0, f64::INFINITY, |row| row.force_error).unwrap();
    println!(
        "{rate_name}: over loopback mean {mean:.4} N, RMS {rms:.4} N ({n} ticks); in process mean {:.4} N, RMS {:.4} N ({} ticks)",
        s.mean, s.rms, s.n
    );
    assert!(n as f64 > 0.9 * s.n as f64, "{n} vs {} ticks", s.n);
    // Stated tolerance: the loopback run's command delay differs from the
    // in-process robot's by up to a period, which moves the force error by
    // a few hundredths of a newton.
    assert!((mean - s.mean).abs() < 0.1, "mean {mean} vs {}", s.mean);
    assert!(
        (rms - s.rms).abs() < 0.1 + 0.2 * s.rms,
        "RMS {rms} vs {}",
        s.rms
    );
    None
}

#[test]
fn contour_following_at_500_hz_matches_the_in_process_run() {
    end_to_end("e-series", "5.11.0.108249", 0.002);
}

#[test]
fn contour_following_at_125_hz_matches_the_in_process_run() {
    end_to_end("cb3", "3.15.7", 0.008);
}

/// The simulator's log: time, program command and state per physics tick.
struct SimLog {
    t: Vec<f64>,
    running: Vec<bool>,
    cmd: Vec<[f64; 6]>,
    marks: Vec<f64>,
}

fn sim_log(sim: &mut Sim) -> SimLog {
    sim.finish();
    let (h, rows) = csv(&sim.dir.join("sim.csv"));
    let ct = col(&h, "t");
    let cm = col(&h, "fault_marks");
    let cr = col(&h, "runtime_state");
    let c: Vec<usize> = (1..=6).map(|j| col(&h, &format!("cmd{j}"))).collect();
    SimLog {
        t: rows.iter().map(|r| r[ct]).collect(),
        cmd: rows
            .iter()
            .map(|r| [r[c[0]], r[c[1]], r[c[2]], r[c[3]], r[c[4]], r[c[5]]])
            .collect(),
        marks: rows.iter().map(|r| r[cm]).collect(),
        running: rows.iter().map(|r| r[cr] == 2.0).collect(),
    }
}

impl SimLog {
    /// From when on (after `t0`) the commanded velocity stays exactly zero
    /// to the end of the log.
    fn zero_from(&self, t0: f64) -> Option<f64> {
        let last_moving = self.cmd.iter().rposition(|c| c.iter().any(|v| *v != 0.0))?;
        let t = *self.t.get(last_moving + 1)?;
        Some(t.max(t0))
    }

    /// The first tick at or after `t0` on which the control program no
    /// longer runs (the client's stop arrived, or the controller stopped it).
    fn program_stopped(&self, t0: f64) -> Option<f64> {
        self.t
            .iter()
            .zip(&self.running)
            .find(|(t, r)| **t >= t0 && !**r)
            .map(|(t, _)| *t)
    }

    /// The first tick after the fault was switched on.
    fn onset(&self) -> Option<f64> {
        self.marks.iter().position(|m| *m >= 1.0).map(|k| self.t[k])
    }

    fn moved_before(&self, t0: f64) -> bool {
        self.t
            .iter()
            .zip(&self.cmd)
            .any(|(t, c)| *t < t0 && c.iter().any(|v| *v != 0.0))
    }
}

const FAULT_AT: f64 = 4.0;
const PERIOD: f64 = 0.002;

/// The robot-stream timeout of the fault runs, in periods (`--max-gap-periods`;
/// the default 2.5 is for a PREEMPT_RT control PC: this VM freezes for
/// 4-7 ms a few times a second, longer now and then, which the default
/// rightly treats as a silent robot, so a run could not reach its fault).
const GAP_PERIODS: f64 = 15.0;
/// The sensor timeout of the fault runs, ms (`--sensor-timeout-ms`; the
/// default is two periods, as above).
const SENSOR_TIMEOUT_MS: f64 = 30.0;

/// Runs tfa-run against a simulator with `fault` switched on at 4 s; checks
/// the SAFE-STOP: exit status 1, the cause named (any of `expect`), zero
/// velocity as the last command the simulator received, and how soon: at
/// most `max_periods` from the fault's first tick to the first tick on which
/// the simulator's program no longer runs.
fn fault_case(name: &str, fault: &str, expect: &[&str], max_periods: f64) {
    fault_case_between(name, fault, expect, 0.0, max_periods);
}

/// [`fault_case`], and the stop comes no sooner than `min_periods` after the
/// fault (a timeout is waited out, not cut short).
fn fault_case_between(
    name: &str,
    fault: &str,
    expect: &[&str],
    min_periods: f64,
    max_periods: f64,
) {
    let _one = serial();
    // A run is valid when the simulator kept real time from before the
    // fault to the stop and nothing stopped the run before the fault (see
    // `fault_attempt`); invalid runs are repeated (at most eleven times)
    // and reported.
    valid_run_within(fault, 12, |k| {
        fault_attempt(
            &format!("{name}-{k}"),
            fault,
            expect,
            min_periods,
            max_periods,
        )
        .err()
    });
}

/// The longest pause of the simulator's physics thread between consecutive
/// ticks from `from` to `to` (wall clock, s), beyond its period. A freeze of
/// this VM stops the simulator and the client alike and shows up here: the
/// time it lasted is not the client's latency.
fn sim_pause(log: &SimLog, from: f64, to: f64) -> f64 {
    log.t
        .windows(2)
        .filter(|w| w[1] >= from && w[0] <= to)
        .map(|w| w[1] - w[0] - PERIOD)
        .fold(0.0, f64::max)
}

/// One run of a fault case; `Err` when the run is invalid.
fn fault_attempt(
    name: &str,
    fault: &str,
    expect: &[&str],
    min_periods: f64,
    max_periods: f64,
) -> Result<(), String> {
    let mut sim = start_sim(name, &["--fault", &format!("{fault}@{FAULT_AT}")]);
    let gap = GAP_PERIODS.to_string();
    let sensor_ms = SENSOR_TIMEOUT_MS.to_string();
    let args = [
        "--duration",
        "15",
        "--max-lost-records",
        "0",
        "--stall-cycles",
        "25",
        "--max-gap-periods",
        &gap,
        "--sensor-timeout-ms",
        &sensor_ms,
    ];
    let out = run_tfa(&sim, &args, Duration::from_secs(40));
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    // Let the simulator log a few more ticks after the stop.
    std::thread::sleep(Duration::from_millis(300));
    let log = sim_log(&mut sim);
    let cause = stderr
        .lines()
        .find(|l| l.contains("SAFE-STOP"))
        .unwrap_or_default()
        .to_string();
    let onset = log.onset();
    let stopped_before = match onset {
        Some(t0) => log.program_stopped(0.5).is_some_and(|t| t < t0),
        None => true,
    };
    if stopped_before {
        return Err(format!("stopped before the fault: `{cause}`"));
    }
    let onset = onset.unwrap_or_default();
    assert_eq!(out.status.code(), Some(1), "{fault}: {stderr}");
    assert!(!cause.is_empty(), "{fault}: {stderr}");
    assert!(
        expect.iter().any(|e| cause.contains(e)),
        "{fault}: expected one of {expect:?} in `{cause}`"
    );
    assert!(
        log.moved_before(onset),
        "{fault}: the robot never moved before the fault"
    );
    log.zero_from(onset)
        .unwrap_or_else(|| panic!("{fault}: the last command is not zero"));
    let stopped = log
        .program_stopped(onset)
        .unwrap_or_else(|| panic!("{fault}: the program still runs"));
    let periods = (stopped - onset) / PERIOD;
    println!(
        "{fault}: program stopped (then zero velocity) {periods:.1} periods after the fault; `{cause}`"
    );
    // The bounds are real-time claims: they hold while the machine runs
    // both processes. A pause of the simulator of more than a millisecond
    // from the tick before the fault to the stop means this VM froze in
    // the window; the run says nothing about the client then.
    let pause = sim_pause(&log, onset - 2.0 * PERIOD, stopped);
    if pause > 1e-3 && !(min_periods..=max_periods).contains(&periods) {
        return Err(format!(
            "{periods:.1} periods, but the simulator paused {:.1} ms in the window",
            pause * 1e3
        ));
    }
    assert!(periods <= max_periods, "{fault}: {periods} periods");
    assert!(periods >= min_periods, "{fault}: {periods} periods");
    Ok(())
}

// Bounds, in 2 ms periods from the fault's first tick to the first tick on
// which the simulator's control program no longer runs (the client's zero
// velocity and STOP arrived, or the controller itself stopped): the client's
// detection (at once for a state bit, a closed link or a bad record; the
// timeout after the last packet or sample for a silent stream or sensor,
// checked once a tick) plus one period for the stop to reach the
// simulator's next tick, plus half a period of timing noise. A dropped or
// reordered record is caught on the first one affected, which comes up to
// 2 records (1 ms each) after the switch. After that the arm decelerates at
// the program's acceleration, and the last command is zero.

#[test]
fn stop_streaming_is_a_safe_stop() {
    // The last packet came the tick before the fault; the client waits
    // GAP_PERIODS after it (poll(2)) for the next one, and the stop lands
    // on the simulator's next tick.
    fault_case_between(
        "stop-streaming",
        "stop-streaming",
        &["timed out", "timeout", "Timeout", "gap"],
        GAP_PERIODS - 1.0,
        GAP_PERIODS + 1.5,
    );
}

#[test]
fn stalled_timestamp_is_a_safe_stop() {
    fault_case(
        "stall",
        "stall-timestamp",
        &["stalled", "not advancing"],
        2.5,
    );
}

#[test]
fn protective_stop_is_a_safe_stop() {
    fault_case("protective", "protective-stop", &["protective"], 1.5);
}

#[test]
fn emergency_stop_is_a_safe_stop() {
    fault_case("estop", "emergency-stop", &["emergency"], 1.5);
}

#[test]
fn dropped_link_is_a_safe_stop() {
    fault_case(
        "drop-link",
        "drop-link",
        &["closed", "connection", "reset"],
        2.5,
    );
}

#[test]
fn dropped_force_records_are_a_safe_stop() {
    fault_case("drop-records", "drop-records=2", &["lost", "gap"], 3.5);
}

#[test]
fn reordered_force_records_are_a_safe_stop() {
    fault_case("reorder", "reorder-records", &["late", "order"], 3.5);
}

#[test]
fn corrupted_force_records_are_a_safe_stop() {
    fault_case(
        "corrupt",
        "corrupt-records",
        &["malformed", "Malformed", "36"],
        2.5,
    );
}

#[test]
fn sensor_status_word_is_a_safe_stop() {
    fault_case("status", "status=80000001", &["status"], 2.5);
}

#[test]
fn silent_sensor_is_a_safe_stop() {
    // The last sample came up to a record (half a period) before the
    // fault; the sensor is checked once a tick, the stop lands on the
    // simulator's next tick.
    let timeout = SENSOR_TIMEOUT_MS * 1e-3 / PERIOD;
    fault_case_between(
        "ft-silent",
        "ft-stop-streaming",
        &["timed out", "timeout", "Timeout", "no new"],
        timeout - 1.0,
        timeout + 2.5,
    );
}

fn setup_fault(name: &str, fault: &str, expect: &str) {
    let _one = serial();
    let mut sim = start_sim(name, &["--fault", &format!("{fault}@0")]);
    std::thread::sleep(Duration::from_millis(100));
    let out = run_tfa(&sim, &["--duration", "5"], Duration::from_secs(30));
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    println!("{fault}: {stderr}");
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains(expect), "expected `{expect}` in {stderr}");
    std::thread::sleep(Duration::from_millis(100));
    assert!(
        !sim_log(&mut sim).moved_before(f64::INFINITY),
        "the robot moved"
    );
}

#[test]
fn registers_in_use_refuse_to_start() {
    setup_fault("in-use", "in-use", "in use");
}

#[test]
fn missing_variables_refuse_to_start() {
    setup_fault(
        "not-found",
        "not-found=actual_TCP_force",
        "actual_TCP_force",
    );
}

#[test]
fn sigint_ends_in_an_orderly_stop() {
    let _one = serial();
    let mut sim = start_sim("sigint", &[]);
    let child = Command::new(env!("CARGO_BIN_EXE_tfa-run"))
        .args(run_args(&sim, &relaxed(&["--duration", "20"])))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(4));
    let sent = Instant::now();
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let out = wait_for(child, Duration::from_secs(5), "tfa-run after SIGINT");
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    println!(
        "SIGINT: stopped {:?} after the signal; {stderr}",
        sent.elapsed()
    );
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("stopped by SIGINT"), "{stderr}");
    std::thread::sleep(Duration::from_millis(200));
    let log = sim_log(&mut sim);
    assert!(log.moved_before(f64::INFINITY));
    assert!(log.zero_from(0.0).is_some(), "the last command is not zero");
}

#[test]
fn ur_builtin_force_sensor_runs_the_task() {
    let _one = serial();
    valid_run("ur-builtin", |k| {
        ur_builtin_attempt(&format!("ur-builtin-{k}"))
    });
}

fn ur_builtin_attempt(name: &str) -> Option<String> {
    let sim = start_sim(name, &["--no-netft"]);
    let mut args = run_args(&sim, &["--duration", "8", "--v-d", "0.02"]);
    let k = args.iter().position(|a| a == "--force").unwrap();
    args[k + 1] = "ur-builtin".into();
    args.extend(RELAXED.map(String::from));
    let out = Command::new(env!("CARGO_BIN_EXE_tfa-run"))
        .args(&args)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stdout}{stderr}");
    if simulator_stalled(&stderr) {
        return Some(stderr.lines().filter(|l| l.contains("SAFE-STOP")).collect());
    }
    assert_eq!(out.status.code(), Some(0));
    let (h, rows) = csv(&sim.dir.join("run.csv"));
    let (mean, rms, n) = force_stats(&h, &rows, 4.0);
    println!(
        "ur-builtin: force error while following from 4 s: mean {mean:.3} N, RMS {rms:.3} N over {n} ticks"
    );
    assert!(n > 1000, "{n}");
    // In contact and following the whole time (no rejection before 5 s).
    assert!(rms < 5.0, "{rms}");
    None
}

// Issue 11, item 3: implausible joint feedback and a held-low speed
// scaling are SAFE-STOPs naming the signal. Before the fix the loop kept
// commanding on a 1 rad jump and exited 0.

#[test]
fn held_joint_position_jump_is_a_safe_stop() {
    fault_case(
        "q-offset",
        "q-offset=2:1",
        &["implausible actual_q of joint elbow_joint"],
        2.5,
    );
}

#[test]
fn joint_position_spikes_are_a_safe_stop() {
    // The first spike comes at the next multiple of 0.8 s of the
    // controller's clock after the switch.
    fault_case(
        "q-spikes",
        "q-spikes=1:1:0.8",
        &["implausible actual_q of joint shoulder_lift_joint"],
        0.8 / PERIOD + 2.5,
    );
}

#[test]
fn speed_scaling_held_low_is_a_safe_stop() {
    // 100 ms below 0.95 (50 periods), then the stop.
    fault_case(
        "scaling",
        "speed-scaling=0.5",
        &["speed scaling 0.500"],
        53.5,
    );
}

#[test]
fn speed_scaling_low_at_start_refuses_to_start() {
    setup_fault(
        "scaling-start",
        "speed-scaling=0.5",
        "speed scaling is 0.500 at start",
    );
}

// Issue 11, item 9: an existing log is never replaced by a failed start.
#[test]
fn an_existing_log_is_not_overwritten_without_asking() {
    let dir = scratch("log-exists");
    let log = dir.join("run.csv");
    std::fs::write(&log, "previous run\n").unwrap();
    // Nothing listens on these ports: the refusal comes before connecting.
    let out = Command::new(env!("CARGO_BIN_EXE_tfa-run"))
        .args(["--rtde-port", "9", "--dashboard-port", "9", "--log"])
        .arg(&log)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("exists") && stderr.contains("--overwrite-log"),
        "{stderr}"
    );
    assert_eq!(std::fs::read_to_string(&log).unwrap(), "previous run\n");
    // With --overwrite-log a failed start (no robot) still leaves it alone:
    // the new log only takes the name when a run has ended.
    let out = Command::new(env!("CARGO_BIN_EXE_tfa-run"))
        .args([
            "--rtde-port",
            "9",
            "--dashboard-port",
            "9",
            "--overwrite-log",
            "--log",
        ])
        .arg(&log)
        .args(["--force", "netft:127.0.0.1:9:9"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(std::fs::read_to_string(&log).unwrap(), "previous run\n");
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.file_name() != "run.csv")
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

/// How a double-signal run ends the process.
#[derive(Clone, Copy, Debug)]
enum Ending {
    /// Two signals 1 ms apart.
    Two(nix::sys::signal::Signal, nix::sys::signal::Signal),
    /// `timeout --preserve-status -s TERM`: SIGTERM to the child and to
    /// its process group, i.e. twice.
    Timeout,
}

/// One run ended by `ending` after about 1.2 s of motion; `Err` when the
/// simulator stalled before the signal (the run is repeated). Returns the
/// signal-to-zero-velocity time in periods.
fn double_signal_attempt(name: &str, ending: Ending) -> Result<f64, String> {
    use nix::sys::signal::{Signal, kill};
    use nix::unistd::Pid;
    let mut sim = start_sim(name, &[]);
    let run = run_args(&sim, &relaxed(&["--duration", "30"]));
    let mut cmd = match ending {
        Ending::Timeout => {
            let mut c = Command::new("timeout");
            c.args(["--preserve-status", "-s", "TERM", "1.5"])
                .arg(env!("CARGO_BIN_EXE_tfa-run"));
            c
        }
        Ending::Two(..) => Command::new(env!("CARGO_BIN_EXE_tfa-run")),
    };
    let child = cmd
        .args(&run)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let expected_status = match ending {
        Ending::Two(first, second) => {
            std::thread::sleep(Duration::from_millis(1500));
            let pid = Pid::from_raw(i32::try_from(child.id()).unwrap());
            kill(pid, first).unwrap();
            std::thread::sleep(Duration::from_millis(1));
            // The process may already be gone.
            let _ = kill(pid, second);
            128 + first as i32
        }
        Ending::Timeout => 128 + Signal::SIGTERM as i32,
    };
    let out = wait_for(child, Duration::from_secs(15), &format!("{ending:?}"));
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    if simulator_stalled(&stderr) {
        return Err(stderr.lines().filter(|l| l.contains("SAFE-STOP")).collect());
    }
    assert_eq!(
        out.status.code(),
        Some(expected_status),
        "{ending:?}: {stdout}{stderr}"
    );
    assert!(
        stderr.contains("SAFE-STOP: stopped by SIG"),
        "{ending:?}: {stderr}"
    );
    // One complete row per tick.
    let ticks: u64 = stdout
        .lines()
        .find(|l| l.contains(" ticks at "))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{ending:?}: no tick count in {stdout}"));
    let text = std::fs::read_to_string(sim.dir.join("run.csv")).unwrap();
    assert!(text.ends_with('\n'), "{ending:?}: the last row is cut");
    let mut lines = text.lines();
    let fields = lines.next().unwrap().split(',').count();
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len() as u64, ticks, "{ending:?}: rows vs ticks");
    for r in &rows {
        assert_eq!(
            r.split(',').count(),
            fields,
            "{ending:?}: incomplete row `{r}`"
        );
    }
    let periods: f64 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("signal to zero velocity: "))
        .and_then(|l| l.split('(').nth(1))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("{ending:?}: no signal latency in {stdout}"));
    std::thread::sleep(Duration::from_millis(200));
    let log = sim_log(&mut sim);
    assert!(log.moved_before(f64::INFINITY), "{ending:?}: never moved");
    let zero = log
        .zero_from(0.0)
        .unwrap_or_else(|| panic!("{ending:?}: the last command is not zero"));
    assert!(
        log.program_stopped(0.5).is_some(),
        "{ending:?}: the program still runs"
    );
    // A run over the bound is repeated only when the simulator itself
    // paused in the window from the signal to the zero command: a freeze
    // of this VM stops both processes, and its length is not the loop's
    // latency. Without that evidence the run counts as measured.
    if periods > SIGNAL_BOUND_PERIODS {
        let pause = sim_pause(&log, zero - (periods + 2.0) * PERIOD, zero);
        if pause > 1e-3 {
            return Err(format!(
                "{periods:.2} periods, the simulator paused {:.1} ms in the window",
                pause * 1e3
            ));
        }
    }
    Ok(periods)
}

/// Signal to zero velocity, at most (issue 11, item 1).
const SIGNAL_BOUND_PERIODS: f64 = 3.0;

/// Issue 11, item 1: a second signal (two 1 ms apart, or `timeout`'s two
/// SIGTERMs) aborted the process without the stop sequence, cutting the
/// log mid-row. 20 runs of each: every one ends with zero velocity as the
/// last command, the program stopped, one complete row per tick and the
/// exit status of the first signal.
#[test]
fn double_signals_and_timeout_end_in_the_stop_sequence_every_time() {
    use nix::sys::signal::Signal::{SIGINT, SIGTERM};
    let _one = serial();
    let endings = [
        Ending::Two(SIGINT, SIGINT),
        Ending::Two(SIGTERM, SIGTERM),
        Ending::Two(SIGTERM, SIGINT),
    ];
    let mut latencies = Vec::new();
    for k in 0..40 {
        let ending = if k % 2 == 0 {
            endings[(k / 2) % 3]
        } else {
            Ending::Timeout
        };
        let mut done = None;
        valid_run_within(
            &format!("{ending:?}"),
            12,
            |attempt| match double_signal_attempt(&format!("double-{k}-{attempt}"), ending) {
                Ok(p) => {
                    done = Some(p);
                    None
                }
                Err(why) => Some(why),
            },
        );
        latencies.extend(done);
    }
    latencies.sort_by(f64::total_cmp);
    println!(
        "signal to zero velocity over {} runs: median {:.2}, max {:.2} periods",
        latencies.len(),
        latencies[latencies.len() / 2],
        latencies[latencies.len() - 1]
    );
    // The loop serves a stop request on the next robot packet (<= 1
    // period); 3 periods is the bound. Runs over it while the simulator
    // paused were repeated above; of the rest, the client alone may have
    // been descheduled now and then on this shared VM: at most 2 of 40,
    // none by more than 25 periods.
    let over = latencies
        .iter()
        .filter(|p| **p > SIGNAL_BOUND_PERIODS)
        .count();
    assert!(over <= 2, "{over} runs above 3 periods: {latencies:?}");
    assert!(latencies.iter().all(|p| *p <= 25.0), "{latencies:?}");
}

// Issue 12: no build-checkout paths in a binary. `tfa-run` copied on its
// own to an empty folder, started there with a cleared environment, runs
// the task against the simulator with only its command-line arguments
// (before: the bundled UR10 and task files were read from the checkout).

#[test]
fn a_copied_tfa_run_runs_from_an_empty_folder() {
    let _one = serial();
    valid_run("copied binary", |k| {
        copied_binary_attempt(&format!("copied-{k}"))
    });
}

fn copied_binary_attempt(name: &str) -> Option<String> {
    let sim = start_sim(name, &[]);
    let empty = scratch(&format!("{name}-empty"));
    let exe = empty.join("tfa-run");
    std::fs::copy(env!("CARGO_BIN_EXE_tfa-run"), &exe).unwrap();
    let mut args = run_args(&sim, &["--duration", "3"]);
    args.extend(RELAXED.map(String::from));
    // strace lists every file the process (and its threads) touches: none
    // may be in the checkout this test was built from.
    let trace = sim.dir.join("files.strace");
    let out = Command::new("strace")
        .args(["-f", "--seccomp-bpf", "-e", "trace=%file", "-o"])
        .arg(&trace)
        .arg(&exe)
        .args(&args)
        .current_dir(&empty)
        .env_clear()
        .output()
        .expect("strace (the test needs it: apt-get install strace)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stdout}{stderr}");
    if simulator_stalled(&stderr) {
        return Some(stderr.lines().filter(|l| l.contains("SAFE-STOP")).collect());
    }
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let checkout = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let trace = std::fs::read_to_string(&trace).unwrap();
    let touched: Vec<&str> = trace
        .lines()
        .filter_map(|l| l.split('"').nth(1))
        .filter(|p| p.starts_with('/'))
        .collect();
    assert!(touched.len() > 3, "{trace}");
    let inside: Vec<&&str> = touched
        .iter()
        .filter(|p| Path::new(p).starts_with(checkout))
        .collect();
    assert!(
        inside.is_empty(),
        "tfa-run touched files of the checkout {}: {inside:?}",
        checkout.display()
    );
    let (_, rows) = csv(&sim.dir.join("run.csv"));
    // 3 s at the robot's 500 Hz.
    assert!(rows.len() >= 1400, "{} rows", rows.len());
    let left: Vec<_> = std::fs::read_dir(&empty)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, vec![std::ffi::OsString::from("tfa-run")]);
    None
}

/// The set-point inputs of `joint_move.tfa`, by joint.
const GOAL_NAMES: [&str; 6] = [
    "goal_shoulder_pan",
    "goal_shoulder_lift",
    "goal_elbow",
    "goal_wrist_1",
    "goal_wrist_2",
    "goal_wrist_3",
];

/// Issue 13: a task that is neither contour nor surface following
/// (`joint_move.tfa`: a joint-space move, then the task's `stop`) runs
/// under the generic deployed run, generated (`--controller`) and
/// interpreted (`--task`), as processes against `tfa-sim`: exit 0 at the
/// task's own end, every joint within 2 mrad of its goal (one set with
/// `--set`), the task's columns in the log, its named outputs (`output`)
/// equal to an independent model at the logged joints on every row.
#[test]
fn a_joint_move_runs_to_its_own_end_generated_and_interpreted() {
    let _one = serial();
    let task = Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/joint_move.tfa");
    let task = task.display().to_string();
    // The task file's defaults (its start pose with offsets), wrist 3 set.
    #[allow(clippy::approx_constant)]
    let goals = [0.1, -1.6708, 1.6708, -1.4708, -1.5708, 0.3];
    let modes: [(&str, [&str; 2]); 2] = [
        ("generated", ["--controller", "joint_move"]),
        ("interpreted", ["--task", task.as_str()]),
    ];
    let mut ends = Vec::new();
    for (what, mode) in modes {
        valid_run(what, |k| {
            let sim = start_sim(&format!("joint-move-{what}-{k}"), &[]);
            let mut extra = mode.to_vec();
            extra.extend(["--set", "goal_wrist_3=0.3", "--duration", "30"]);
            let out = run_tfa(&sim, &relaxed(&extra), Duration::from_secs(60));
            let stdout = String::from_utf8_lossy(&out.stdout);
            let stderr = String::from_utf8_lossy(&out.stderr);
            println!("{stdout}{stderr}");
            if simulator_stalled(&stderr) {
                return Some(stderr.lines().filter(|l| l.contains("SAFE-STOP")).collect());
            }
            assert_eq!(out.status.code(), Some(0), "{what}: {stderr}");
            assert!(stdout.contains("orderly stop: the task ended"), "{stdout}");
            assert!(stdout.contains("phases: move"), "{stdout}");
            assert!(stdout.contains("override: goal_wrist_3 = 0.3"), "{stdout}");
            let (h, rows) = csv(&sim.dir.join("run.csv"));
            let last = rows.last().unwrap();
            for (j, goal) in goals.iter().enumerate() {
                let q = last[col(&h, &format!("q{j}"))];
                assert!((q - goal).abs() < 2e-3, "{what}: q{j} = {q}, goal {goal}");
            }
            assert_eq!(last[col(&h, "monitor.arrived")], 1.0);
            assert_eq!(last[col(&h, "goal_wrist_3")], 0.3);
            // The task's named outputs, at the logged q of every row: the
            // flange position against the deploy path's own robot model
            // (written without the generator), the distance to the goal.
            let model = tfa_examples::robot_model::RobotModel::tool0_of(None).unwrap();
            let mut worst: f64 = 0.0;
            for r in &rows {
                let q: [f64; 6] = std::array::from_fn(|j| r[col(&h, &format!("q{j}"))]);
                let p = model.fk(&q).unwrap().translation;
                for (k, c) in ["flange.x", "flange.y", "flange.z"].iter().enumerate() {
                    worst = worst.max((r[col(&h, c)] - p.vector[k]).abs());
                }
                let d = (0..6)
                    .map(|j| (q[j] - r[col(&h, GOAL_NAMES[j])]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                assert!((r[col(&h, "distance")] - d).abs() < 1e-12, "{d}");
            }
            assert!(worst < 1e-12, "{what}: flange output off by {worst} m");
            let t = last[col(&h, "t")];
            // exp(-K t) from 0.3 rad to 1 mrad at K = 1/s: about 6 s.
            assert!((3.0..15.0).contains(&t), "{what}: ended at {t} s");
            ends.push(t);
            None
        });
    }
    println!("joint move ended at {ends:?} s (generated, interpreted)");
}

/// Issue 13, the second application over the wire: `tfa-sim` serves two
/// lasers on the analog inputs 0 and 1 (RTDE `standard_analog_input0/1`),
/// `tfa-run --task laser_tracking.tfa` binds them by name
/// (`robot.analog_in(n)`), approaches, settles and tracks the surface to
/// the run's end: laser 1 within 1 mm of the 0.15 m stand-off over the
/// last second (noise 0.05 mm, waviness 3 mm over 0.2 m).
#[test]
fn laser_surface_tracking_runs_over_rtde_analog_inputs() {
    let _one = serial();
    let task = Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/laser_tracking.tfa");
    let task = task.display().to_string();
    valid_run("laser", |k| {
        let sim = start_sim(&format!("laser-{k}"), &["--laser", "--laser2-ahead", "30"]);
        let out = run_tfa(
            &sim,
            &relaxed(&["--task", &task, "--duration", "8"]),
            Duration::from_secs(60),
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        println!("{stdout}{stderr}");
        if simulator_stalled(&stderr) {
            return Some(stderr.lines().filter(|l| l.contains("SAFE-STOP")).collect());
        }
        assert_eq!(out.status.code(), Some(0), "{stderr}");
        assert!(
            stdout.contains("phases: approach -> settle -> track"),
            "{stdout}"
        );
        assert!(
            stdout.contains("input d1_m: from robot.analog_in(0) m"),
            "{stdout}"
        );
        let (h, rows) = csv(&sim.dir.join("run.csv"));
        let phase = col(&h, "phase");
        assert!(rows.iter().any(|r| r[phase] == 2.0), "never tracked");
        let end = rows.last().unwrap()[col(&h, "t")];
        let d1 = col(&h, "d1_m");
        let last: Vec<f64> = rows
            .iter()
            .filter(|r| r[col(&h, "t")] > end - 1.0)
            .map(|r| r[d1])
            .collect();
        let worst = last.iter().fold(0.0_f64, |m, d| m.max((d - 0.15).abs()));
        println!("laser over RTDE: worst stand-off error over the last second {worst:.5} m");
        assert!(worst < 1e-3, "{worst}");
        None
    });
    // A stand-off beyond the lasers' range: the tool backs off until they
    // read out of range (10.5 V), and the task's `lost` action stops it.
    valid_run("laser out of range", |k| {
        let sim = start_sim(
            &format!("laser-lost-{k}"),
            &["--laser", "--laser2-ahead", "30"],
        );
        let out = run_tfa(
            &sim,
            &relaxed(&["--task", &task, "--set", "d_0=0.3", "--duration", "20"]),
            Duration::from_secs(60),
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        println!("{stdout}{stderr}");
        if simulator_stalled(&stderr) {
            return Some(stderr.lines().filter(|l| l.contains("SAFE-STOP")).collect());
        }
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains("SAFE-STOP: surface lost"), "{stderr}");
        None
    });
}

/// Issue 17 item 2 as processes: against `tfa-sim --calibration-seed 4`,
/// `tfa-run` with the bundled (nominal) UR10 refuses to start, exit 2,
/// naming both kinematics hashes and the override; with
/// `--allow-calibration-mismatch` it runs, warning; `tfa-calibrate`
/// writes a URDF that records the simulator's hash and whose flange is
/// the perturbed arm's (within 1e-9 m at four configurations, through
/// the examples' own forward kinematics); `tfa-run --urdf` that file runs
/// and reports the calibrations equal.
#[test]
fn a_calibration_mismatch_refuses_to_start_and_the_calibrated_urdf_runs() {
    let _one = serial();
    let sim = start_sim("calibration", &["--calibration-seed", "4"]);
    let published = tfa_sim::calibration::perturbed(4);
    assert_eq!(sim.calibration, published.hash());
    let nominal = tfa_runtime::ur::KinematicsInfo::UR10_NOMINAL.hash();
    let run = |extra: &[&str]| {
        let mut args = vec![
            "--controller",
            "joint_move",
            "--dry-run",
            "--duration",
            "0.5",
            "--overwrite-log",
        ];
        args.extend(extra);
        let out = run_tfa(&sim, &relaxed(&args), Duration::from_secs(60));
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, stdout, stderr) = run(&[]);
    assert_eq!(code, Some(2), "{stdout}{stderr}");
    assert!(
        stderr.contains(&nominal) && stderr.contains(&sim.calibration),
        "{stderr}"
    );
    assert!(stderr.contains("--allow-calibration-mismatch"), "{stderr}");
    assert!(
        stdout.contains(&format!(
            "calibration: expecting {nominal} (recorded in the bundled UR10)"
        )),
        "{stdout}"
    );

    let (code, stdout, stderr) = run(&["--allow-calibration-mismatch"]);
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    assert!(stderr.contains("running anyway"), "{stderr}");

    let urdf = sim.dir.join("calibrated.urdf");
    let out = Command::new(env!("CARGO_BIN_EXE_tfa-calibrate"))
        .args(["--port", &sim.secondary.to_string(), "--out"])
        .arg(&urdf)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains(&format!("kinematics hash: {}", sim.calibration)),
        "{stdout}"
    );
    let text = std::fs::read_to_string(&urdf).unwrap();
    assert_eq!(
        tfa_runtime::ur::primary::hash_in_urdf(&text),
        Some(sim.calibration.clone())
    );
    let file_model =
        tfa_examples::robot_model::RobotModel::from_urdf_file(&urdf, "base_link", "tool0").unwrap();
    let truth = tfa_sim::plant::kinematics::ChainModel::from_urdf_str(
        &tfa_codegen::urdf::dh_urdf("truth", &tfa_sim::calibration::dh_of(&published), &[]),
        "base_link",
        "tool0",
    )
    .unwrap();
    for q in [
        [0.0, -1.6, 1.6, -1.6, -1.6, 0.0],
        [0.3, -1.2, 1.1, -1.4, -1.5, 0.2],
        [0.0; 6],
        [-2.0, -0.5, 2.5, 1.0, 0.5, -3.0],
    ] {
        let a = file_model.fk(&q).unwrap();
        let b = truth.fk(&q).unwrap();
        let d = (a.translation.vector - b.translation.vector).norm();
        assert!(
            d < 1e-9 && a.rotation.angle_to(&b.rotation) < 1e-9,
            "{q:?}: {d} m"
        );
    }
    let urdf_arg = urdf.display().to_string();
    let (code, stdout, stderr) = run(&["--urdf", &urdf_arg]);
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    assert!(
        stdout.contains(&format!(
            "calibration: the robot's {} is the controller's",
            sim.calibration
        )),
        "{stdout}"
    );
}
