//! `tfa-run`: the contour-following task on a UR10 with a force/torque
//! sensor (or on `tfa-sim`, which speaks the same protocols), with the
//! generated controller (default) or a task file run interpreted.
//!
//! ```text
//! tfa-sim &                                    # or a real robot and sensor
//! tfa-run --robot 127.0.0.1 --force netft:127.0.0.1:49152:8080 --duration 30 --log run.csv
//! tfa-run --robot 192.168.1.10 --force netft:192.168.1.20 --dry-run
//! tfa-run --task examples/tasks/contour_scenario2.tfa --reject d1+d2 ...
//! ```
//!
//! Exit status: 0 after an orderly end (duration reached), 130 after Ctrl-C
//! or SIGTERM, 1 after any other SAFE-STOP (the cause is printed), 2 when
//! the set-up failed before the robot moved.

use std::net::IpAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use tfa_runtime::contour_loop::{LoopSettings, MonitorConfig};
use tfa_runtime::control::{self, ContourController, ContourParams, InterpretedContour, Scenario};
use tfa_runtime::deploy::{self, DeployConfig, ForceSource, Pacing, ToolLoad};
use tfa_runtime::rt::setup::RtSettings;
use tfa_runtime::rt::signal::StopFlag;
use tfa_runtime::sequence::{Rejection, SequenceConfig};
use tfa_runtime::ur::UrConfig;

/// Contour following on a UR10 with a force/torque sensor.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// The generated controller: 1 (scenario 1) or 2 (scenario 2).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
    scenario: u8,
    /// Run this task file interpreted instead (prototyping: no rebuild).
    #[arg(long)]
    task: Option<PathBuf>,
    /// Robot address.
    #[arg(long, default_value = "127.0.0.1")]
    robot: IpAddr,
    /// Dashboard port.
    #[arg(long, default_value_t = 29999)]
    dashboard_port: u16,
    /// RTDE port.
    #[arg(long, default_value_t = 30004)]
    rtde_port: u16,
    /// Port the control program is sent to.
    #[arg(long, default_value_t = 30003)]
    script_port: u16,
    /// Power on and release the brakes if the robot is not running.
    #[arg(long)]
    power_on: bool,
    /// Force source: `netft:HOST[:RDT_PORT[:HTTP_PORT]]` or `ur-builtin`.
    #[arg(long, default_value = "netft:127.0.0.1:49152:8080", value_parser = parse_force)]
    force: ForceSource,
    /// The sensor reports the opposite sign of the task's f_s.
    #[arg(long)]
    flip_force: bool,
    /// Loop rate: `robot` (paced by the RTDE stream) or a rate in Hz.
    #[arg(long, default_value = "robot", value_parser = parse_rate)]
    rate: Pacing,
    /// Joint velocity limit, rad/s (all joints).
    #[arg(long, default_value_t = 0.5)]
    max_joint_speed: f64,
    /// Joint acceleration limit, rad/s^2 (all joints).
    #[arg(long, default_value_t = 4.0)]
    max_joint_accel: f64,
    /// Abort above this force, N.
    #[arg(long, default_value_t = 50.0)]
    f_max: f64,
    /// Tool mass beyond the sensor for gravity compensation, kg.
    #[arg(long, default_value_t = 0.0)]
    tool_mass: f64,
    /// Tool centre of mass in the sensor frame, m.
    #[arg(long, num_args = 3, value_names = ["X", "Y", "Z"], default_values_t = [0.0, 0.0, 0.0])]
    tool_com: Vec<f64>,
    /// Desired normal force, N.
    #[arg(long, default_value_t = 10.0)]
    f_d: f64,
    /// Desired tangential velocity, m/s (0: approach and hold, no following).
    #[arg(long, default_value_t = 0.02)]
    v_d: f64,
    /// Disturbances rejected from --reject-at on: none, d1, d2, d1+d2.
    #[arg(long, default_value = "d1+d2", value_parser = parse_rejection)]
    reject: Rejection,
    /// When rejection is switched on, s after the start.
    #[arg(long, default_value_t = 5.0)]
    reject_at: f64,
    /// Prefilter order (0 = none) and cutoff (Hz).
    #[arg(long, default_value_t = 1)]
    prefilter_order: usize,
    /// Prefilter cutoff, Hz.
    #[arg(long, default_value_t = 1.0)]
    prefilter_cutoff: f64,
    /// SAFE-STOP when more than this many force records are lost between
    /// two ticks.
    #[arg(long, default_value_t = 2)]
    max_lost_records: u32,
    /// SAFE-STOP when the robot's stream is silent (or its timestamp jumps)
    /// for more than this many periods.
    #[arg(long, default_value_t = 2.5)]
    max_gap_periods: f64,
    /// SAFE-STOP when no new force sample arrived for this long, ms
    /// (default: two loop periods).
    #[arg(long)]
    sensor_timeout_ms: Option<f64>,
    /// The control program stops the arm after this many cycles without a
    /// new command.
    #[arg(long, default_value_t = 5)]
    stall_cycles: u32,
    /// Command zero velocity and print the measured state once a second.
    #[arg(long)]
    dry_run: bool,
    /// End after this long, s (Ctrl-C ends it any time).
    #[arg(long)]
    duration: Option<f64>,
    /// CSV log of every tick.
    #[arg(long)]
    log: Option<PathBuf>,
    /// SCHED_FIFO priority of the loop (0 = normal scheduling).
    #[arg(long, default_value_t = 80)]
    priority: u8,
    /// Pin the loop to this CPU.
    #[arg(long)]
    cpu: Option<usize>,
    /// Do not lock memory (mlockall).
    #[arg(long)]
    no_mlock: bool,
    /// The robot description.
    #[arg(long)]
    urdf: Option<PathBuf>,
}

fn parse_force(s: &str) -> Result<ForceSource, String> {
    if s == "ur-builtin" {
        return Ok(ForceSource::UrBuiltin);
    }
    let rest = s.strip_prefix("netft:").ok_or_else(|| {
        format!("`{s}`: expected netft:HOST[:RDT_PORT[:HTTP_PORT]] or ur-builtin")
    })?;
    let mut parts = rest.split(':');
    let host: IpAddr = parts
        .next()
        .unwrap_or_default()
        .parse()
        .map_err(|e| format!("`{s}`: host: {e}"))?;
    let port = |p: Option<&str>, default: u16| -> Result<u16, String> {
        p.map_or(Ok(default), |p| {
            p.parse().map_err(|e| format!("`{s}`: port `{p}`: {e}"))
        })
    };
    let rdt_port = port(parts.next(), 49152)?;
    let http_port = port(parts.next(), 80)?;
    if parts.next().is_some() {
        return Err(format!("`{s}`: too many fields"));
    }
    Ok(ForceSource::NetFt {
        host,
        rdt_port,
        http_port,
    })
}

fn parse_rate(s: &str) -> Result<Pacing, String> {
    if s == "robot" {
        return Ok(Pacing::Robot);
    }
    let hz: f64 = s
        .parse()
        .map_err(|e| format!("`{s}`: expected `robot` or a rate in Hz: {e}"))?;
    Ok(Pacing::Fixed(hz))
}

fn parse_rejection(s: &str) -> Result<Rejection, String> {
    Rejection::parse(s).ok_or_else(|| format!("`{s}`: expected none, d1, d2 or d1+d2"))
}

fn main() -> ExitCode {
    let args = Args::parse();
    let stop = match StopFlag::on_termination_signals() {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: cannot install the signal handlers: {e}");
            return ExitCode::from(2);
        }
    };
    let mut controller: Box<dyn ContourController> = match &args.task {
        Some(path) => match InterpretedContour::load(path) {
            Ok(c) => Box::new(c),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
        },
        None => control::generated(if args.scenario == 1 {
            Scenario::One
        } else {
            Scenario::Two
        }),
    };
    let mut robot = UrConfig::new(args.robot);
    robot.dashboard_port = args.dashboard_port;
    robot.rtde_port = args.rtde_port;
    robot.script_port = args.script_port;
    robot.power_on = args.power_on;
    robot.brake_release = args.power_on;
    robot.stall_cycles = args.stall_cycles;
    let params = ContourParams {
        f_max: args.f_max,
        ..ContourParams::default()
    };
    let loop_settings = LoopSettings {
        dt: 0.002,
        sequence: SequenceConfig {
            v_d: args.v_d,
            f_d: args.f_d,
            reject_at: args.reject_at,
            rejection: args.reject,
            ..SequenceConfig::default()
        },
        params,
        prefilter_order: args.prefilter_order,
        prefilter_cutoff: args.prefilter_cutoff,
        monitors: MonitorConfig {
            f_max: args.f_max,
            ..MonitorConfig::default()
        },
    };
    let mut cfg = DeployConfig::new(robot, args.force, loop_settings);
    cfg.force_sign = if args.flip_force { -1.0 } else { 1.0 };
    cfg.pacing = args.rate;
    cfg.max_joint_speed = [args.max_joint_speed; 6];
    cfg.max_joint_accel = [args.max_joint_accel; 6];
    cfg.tool = ToolLoad {
        mass: args.tool_mass,
        com: [args.tool_com[0], args.tool_com[1], args.tool_com[2]],
    };
    cfg.dry_run = args.dry_run;
    cfg.max_lost_records = args.max_lost_records;
    cfg.max_gap_periods = args.max_gap_periods;
    cfg.sensor_timeout = args
        .sensor_timeout_ms
        .map(|ms| std::time::Duration::from_secs_f64(ms / 1e3));
    cfg.duration = args.duration;
    cfg.log = args.log.clone();
    cfg.rt = RtSettings {
        priority: (args.priority > 0).then_some(args.priority),
        cpu: args.cpu,
        lock_memory: !args.no_mlock,
        ..RtSettings::default()
    };
    if let Some(u) = &args.urdf {
        cfg.urdf = u.clone();
    }
    println!(
        "tfa-run: {} on {} (force: {:?}, rate: {:?}{})",
        controller.label(),
        args.robot,
        args.force,
        args.rate,
        if args.dry_run {
            ", DRY RUN: zero velocity"
        } else {
            ""
        }
    );
    match deploy::run(&cfg, controller.as_mut(), &stop) {
        Ok(report) => {
            println!("{}", report.stats);
            println!(
                "{} ticks at {} Hz over {:.3} s; {} commands clamped; force error while following: mean {:.3} N, RMS {:.3} N over {} ticks",
                report.ticks,
                report.rate_hz,
                report.duration,
                report.clamped,
                report.force_error.0,
                report.force_error.1,
                report.force_error.2
            );
            if let Some(l) = &report.log {
                println!("log: {l}");
            }
            if let Some(e) = &report.stop_sequence_error {
                eprintln!("warning: stop sequence: {e}");
            }
            match &report.stop {
                None => println!("orderly stop: duration reached"),
                Some(cause) => eprintln!("{cause}"),
            }
            ExitCode::from(report.exit_code())
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
