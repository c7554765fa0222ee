//! Controller-level actions shared by the physics thread, the dashboard
//! and the script ports: starting and stopping programs, safety stops,
//! power, and the status words derived from the state.

use std::time::Instant;

use tfa_runtime::proto::dashboard::RobotMode;
use tfa_runtime::proto::rtde::{MessageLevel, RuntimeState};

use super::CellSnapshot;
use super::program::{Motion, Program, ProgramKind, Recognized};
use super::robot_setup::SetupCall;
use super::shared::{Controller, Hub, Registers, Safety, lock};

/// `robot_status_bits`: bit 0 power on, bit 1 program running.
const POWER_ON_BIT: u32 = 1 << 0;
const PROGRAM_RUNNING_BIT: u32 = 1 << 1;
/// `joint_mode` values (UR client library `JointMode`).
const JOINT_RUNNING: i32 = 253;
const JOINT_IDLE: i32 = 255;
const JOINT_POWER_OFF: i32 = 239;

impl Controller {
    /// A controller at rest in `robot_mode`.
    pub(crate) fn new(robot_mode: RobotMode, snapshot: CellSnapshot) -> Self {
        Controller {
            tick: 0,
            robot_mode,
            idle_at: None,
            safety: Safety::Normal,
            runtime: RuntimeState::Stopped,
            program: None,
            program_name: String::new(),
            motion: Motion::default(),
            regs: Registers::default(),
            claims: Default::default(),
            release_requested: false,
            snapshot,
            setup: super::RobotSetupState::default(),
            zero_pending: false,
            ft_offset: [0.0; 3],
        }
    }

    /// True when programs may run and the arm may move.
    pub(crate) fn can_move(&self) -> bool {
        self.robot_mode == RobotMode::Running && self.safety == Safety::Normal
    }

    /// Stops the running (or paused) program, decelerating at `accel`.
    /// Returns the program that was stopped.
    pub(crate) fn stop_program(&mut self, accel: f64) -> Option<ProgramKind> {
        let stopped = self.program.take().map(|p| p.kind());
        self.runtime = RuntimeState::Stopped;
        if !self.motion.target_is_zero() || self.motion.expires.is_some() {
            self.motion.stopj(accel);
        }
        stopped
    }

    /// Applies a starting program's set-up calls, in order.
    pub(crate) fn apply_setup(&mut self, calls: &[SetupCall]) {
        for call in calls {
            match call {
                SetupCall::Tcp(t) => self.setup.tcp = Some(*t),
                SetupCall::Payload(p) => self.setup.payload = Some(*p),
                SetupCall::ZeroFtSensor => {
                    self.setup.ft_zeroed += 1;
                    self.zero_pending = true;
                }
            }
        }
    }

    /// Starts `program` (the caller stopped the previous one).
    pub(crate) fn start_program(&mut self, mut program: Program) {
        program.start(&mut self.regs, self.tick);
        self.program_name = program.kind().name().to_owned();
        self.program = Some(program);
        self.runtime = RuntimeState::Playing;
    }

    /// Enters a protective stop (no effect during another safety stop).
    pub(crate) fn protective_stop(&mut self, reason: String) -> bool {
        if self.safety != Safety::Normal {
            return false;
        }
        self.safety = Safety::ProtectiveStop {
            since: Instant::now(),
            reason,
        };
        self.program = None;
        self.runtime = RuntimeState::Stopped;
        self.motion.halt();
        true
    }

    /// Powers the arm off: program stopped, brakes on.
    pub(crate) fn power_off(&mut self) {
        self.program = None;
        self.runtime = RuntimeState::Stopped;
        self.motion.halt();
        self.robot_mode = RobotMode::PowerOff;
        self.idle_at = None;
    }

    /// `robot_status_bits`.
    pub(crate) fn robot_status_bits(&self) -> u32 {
        let mut bits = 0;
        if matches!(
            self.robot_mode,
            RobotMode::PowerOn | RobotMode::Idle | RobotMode::Running | RobotMode::Backdrive
        ) {
            bits |= POWER_ON_BIT;
        }
        if self.runtime == RuntimeState::Playing {
            bits |= PROGRAM_RUNNING_BIT;
        }
        bits
    }

    /// `joint_mode` of every joint.
    pub(crate) fn joint_mode(&self) -> i32 {
        match self.robot_mode {
            RobotMode::Running => JOINT_RUNNING,
            RobotMode::PowerOn | RobotMode::Idle | RobotMode::Backdrive => JOINT_IDLE,
            _ => JOINT_POWER_OFF,
        }
    }

    /// The running program's kind, for snapshots.
    pub(crate) fn program_kind(&self) -> Option<ProgramKind> {
        self.program.as_ref().map(Program::kind)
    }
}

/// Runs a script received on a script port: the running program is
/// preempted; a recognised program starts if the arm can move; anything
/// else is reported on the RTDE connections.
pub(crate) fn submit_script(hub: &Hub, text: &str, port_name: &str) {
    let rate = f64::from(hub.settings.rate_hz);
    let accel = hub.settings.accel_limit;
    let recognized = super::program::recognize(text, rate);
    let mut c = lock(&hub.controller);
    let ts = c.snapshot.timestamp;
    let preempted = c.stop_program(accel);
    let mut note: Option<(MessageLevel, String)> = None;
    let mut event = match preempted {
        Some(k) => format!("{port_name}: new script preempts {}; ", k.name()),
        None => format!("{port_name}: "),
    };
    let mut setup = Vec::new();
    let recognized = match recognized {
        Recognized::Tfa(p) => match super::robot_setup::parse(text) {
            Ok(calls) => {
                setup = calls;
                Recognized::Tfa(p)
            }
            Err(why) => Recognized::Invalid {
                kind: ProgramKind::Tfa,
                why,
            },
        },
        other => other,
    };
    let program = match recognized {
        Recognized::Tfa(p) => Some((Program::tfa(p), format!("tfa control program {p:?}"))),
        Recognized::UrRtde { offset } => Some((
            Program::ur_rtde(offset),
            format!("ur_rtde rtde_control script (register offset {offset})"),
        )),
        Recognized::Invalid { kind, why } => {
            let text = format!("{} not started: {why}", kind.name());
            event.push_str(&text);
            note = Some((MessageLevel::Error, text));
            None
        }
        Recognized::Unknown { first_line } => {
            let text = format!(
                "script not run: the simulator runs only the tfa control program and \
                 ur_rtde's rtde_control script (first line {first_line:?})"
            );
            event.push_str(&text);
            note = Some((MessageLevel::Warning, text));
            None
        }
    };
    if let Some((program, what)) = program {
        if c.can_move() {
            event.push_str(&format!("started {what}"));
            if !setup.is_empty() {
                event.push_str(&format!("; set-up {setup:?}"));
            }
            c.apply_setup(&setup);
            c.start_program(program);
        } else {
            let text = format!(
                "{} not started: robot mode {}, safety mode {}",
                program.kind().name(),
                c.robot_mode,
                c.safety.mode()
            );
            event.push_str(&text);
            note = Some((MessageLevel::Error, text));
        }
    }
    drop(c);
    hub.events.push(ts, event);
    if let Some((level, text)) = note {
        hub.bus.message(level, text);
    }
}
