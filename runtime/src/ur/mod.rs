//! Universal Robots client: dashboard, RTDE, the URScript control program.
//!
//! Layers (all blocking, `std::net`, one thread):
//! - [`DashboardClient`] (TCP 29999): typed dashboard commands;
//! - [`RtdeClient`] (TCP 30004): RTDE v2 handshake, recipes, streaming
//!   with a fixed receive buffer;
//! - [`script`]: the tfa control program (URScript) and its upload
//!   (TCP 30003);
//! - [`UrRobot`]: what an integrator uses: connect with checks, one
//!   [`RobotState`] per controller cycle, one velocity command per cycle,
//!   orderly stop;
//! - [`io`]: the robot's analog and digital inputs in the recipe (optional
//!   outputs) and [`RobotState::read_signal`], which reads any
//!   [`crate::signal::RobotSignal`] a task binds to.
//!
//! The design follows `docs/protocols.md` §3.9, §5 and §8: the robot
//! clock paces the caller ([`UrRobot::read_state`] blocks on the next data
//! package), the control script has two deadmen (RTDE watchdog and a
//! sequence-number stall counter), and every state is checked for
//! protective and emergency stops, safety mode, program state, a stalled
//! script and a stalled timestamp.
//!
//! A typical loop:
//!
//! ```no_run
//! use std::time::Duration;
//! use tfa_runtime::ur::{UrConfig, UrRobot};
//!
//! # fn main() -> Result<(), tfa_runtime::ur::UrError> {
//! let mut robot = UrRobot::connect(UrConfig::new([192, 168, 1, 10].into()))?;
//! let period = Duration::from_secs_f64(1.0 / f64::from(robot.rate_hz()));
//! for _ in 0..1000 {
//!     let state = robot.read_state(3 * period)?;
//!     let qd = [0.0; 6]; // the controller's output for `state`
//!     robot.command_velocity(qd)?;
//!     let _ = state;
//! }
//! robot.stop()?;
//! # Ok(())
//! # }
//! ```

pub mod dashboard;
pub mod error;
pub mod io;
pub mod primary;
pub mod rtde;
pub mod script;
pub mod stream_health;

#[cfg(test)]
mod tests;

use std::net::{IpAddr, SocketAddr};
use std::time::{Duration, Instant};

use crate::proto::dashboard::{DashboardError, RobotMode, SafetyStatus};
use crate::proto::rtde::{
    ControllerVersion, Recipe, RtdeType, RtdeValue, RuntimeState, safety_bits,
};

pub use dashboard::{DashboardClient, ProgramStatus, SoftwareVersion};
pub use error::{Fault, Result, Service, UrError};
pub use io::{IoOutput, IoOutputs, SignalReadError};
pub use primary::{Calibration, KinematicsInfo, PrimaryError, SECONDARY_PORT, read_kinematics};
pub use rtde::RtdeClient;
pub use script::{
    ECHO_STALLED, ECHO_STOPPED, Payload, PayloadCall, RobotSetup, SCRIPT_PORT, SEQ_STOP,
    ScriptConfig, control_script, control_script_with, upload_script,
};
pub use stream_health::{PacketCheck, StreamHealth};

/// TCP port of the dashboard server.
pub const DASHBOARD_PORT: u16 = 29999;
/// TCP port of RTDE.
pub const RTDE_PORT: u16 = 30004;
/// Default register offset (the external-client range 24..47).
pub const REGISTER_OFFSET: u8 = 24;

/// Which force/torque signal [`RobotState::wrench`] returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum FtChoice {
    /// None (an external sensor is used).
    #[default]
    None,
    /// `ft_raw_wrench`: raw sensor wrench in the flange frame, not
    /// compensated (e-series, PolyScope >= 5.9; connecting to an older
    /// controller fails).
    RawWrench,
    /// `actual_TCP_force`: wrench at the TCP in the base frame,
    /// payload-compensated (estimated from joint currents on CB3).
    TcpForce,
}

/// Configuration of [`UrRobot::connect`].
#[derive(Debug, Clone, PartialEq)]
pub struct UrConfig {
    /// Robot address.
    pub host: IpAddr,
    /// Dashboard port (29999).
    pub dashboard_port: u16,
    /// RTDE port (30004).
    pub rtde_port: u16,
    /// Port the script is sent to (30003, the real-time interface).
    pub script_port: u16,
    /// Timeout of connects, dashboard replies and RTDE setup replies.
    pub timeout: Duration,
    /// Longest wait for power on, brake release and the script to run.
    pub startup_timeout: Duration,
    /// Power the arm on when it is off.
    pub power_on: bool,
    /// Release the brakes when the arm is idle.
    pub brake_release: bool,
    /// Force/torque signal of interest.
    pub ft: FtChoice,
    /// RTDE output frequency in Hz; `None` = the controller rate (125 CB3,
    /// 500 e-series). Also the script's loop rate.
    pub frequency_hz: Option<u32>,
    /// Per-joint speed limit for [`UrRobot::command_velocity`], rad/s,
    /// base first.
    pub max_joint_speed: [f64; 6],
    /// Joint acceleration of `speedj` and deceleration of `stopj`, rad/s².
    pub acceleration: f64,
    /// First RTDE register used (24).
    pub register_offset: u8,
    /// Minimum command rate before the RTDE watchdog stops the program, Hz.
    pub watchdog_hz: f64,
    /// Cycles with an unchanged sequence number before the script stops.
    pub stall_cycles: u32,
    /// Port of the secondary client interface, where the factory
    /// calibration is read (30002).
    pub secondary_port: u16,
    /// Whether the robot's calibration is checked before the program is
    /// uploaded (default: not checked).
    pub calibration: CalibrationCheck,
    /// Payload, TCP and F/T zeroing the control program sets (its
    /// `payload_call` is chosen from the controller version at connect).
    pub setup: RobotSetup,
}

/// The factory-calibration check of [`UrRobot::connect`].
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum CalibrationCheck {
    /// Not read, not checked.
    #[default]
    Off,
    /// Read the kinematics info from the secondary interface and compare
    /// its [`KinematicsInfo::hash`] with `expected` (the hash the
    /// controller was generated for): a mismatch is
    /// [`UrError::CalibrationMismatch`] unless `allow_mismatch`, when it
    /// is only reported ([`UrRobot::calibration_mismatch`]).
    Expect {
        /// The hash the controller was generated for.
        expected: String,
        /// Run anyway on a mismatch.
        allow_mismatch: bool,
    },
}

impl UrConfig {
    /// Defaults for `host`: ports 29999/30004/30003, 1 s timeout, 30 s
    /// startup timeout, no power on or brake release, no F/T, controller
    /// rate, 1.0 rad/s per joint, 4.0 rad/s², registers from 24,
    /// watchdog 10 Hz, stall after 3 cycles, secondary port 30002, no
    /// calibration check, no robot set-up.
    pub fn new(host: IpAddr) -> Self {
        UrConfig {
            host,
            dashboard_port: DASHBOARD_PORT,
            rtde_port: RTDE_PORT,
            script_port: SCRIPT_PORT,
            timeout: Duration::from_secs(1),
            startup_timeout: Duration::from_secs(30),
            power_on: false,
            brake_release: false,
            ft: FtChoice::None,
            frequency_hz: None,
            max_joint_speed: [1.0; 6],
            acceleration: 4.0,
            register_offset: REGISTER_OFFSET,
            watchdog_hz: 10.0,
            stall_cycles: 3,
            secondary_port: SECONDARY_PORT,
            calibration: CalibrationCheck::Off,
            setup: RobotSetup::default(),
        }
    }

    fn script_config(&self, rate_hz: u32) -> ScriptConfig {
        ScriptConfig {
            rate_hz,
            register_offset: self.register_offset,
            watchdog_hz: self.watchdog_hz,
            acceleration: self.acceleration,
            stall_cycles: self.stall_cycles,
        }
    }

    /// Checks the values that do not depend on the controller.
    pub fn validate(&self) -> Result<()> {
        for (joint, &limit) in self.max_joint_speed.iter().enumerate() {
            if !(limit.is_finite() && limit > 0.0) {
                return Err(UrError::InvalidConfig {
                    what: format!(
                        "joint {joint}: speed limit {limit} rad/s must be finite and > 0"
                    ),
                });
            }
        }
        if self.timeout.is_zero() || self.startup_timeout.is_zero() {
            return Err(UrError::InvalidConfig {
                what: "timeouts must be > 0".to_owned(),
            });
        }
        // The rate is at least 125 Hz unless set explicitly.
        self.setup.validate()?;
        self.script_config(self.frequency_hz.unwrap_or(125))
            .validate()
    }
}

/// One controller cycle as seen by the client (SI units, radians).
///
/// Analog inputs the controller does not stream are NaN (see
/// [`io`](Self::io)), so `==` on such a state is false even with itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotState {
    /// Controller time, s since controller start.
    pub timestamp: f64,
    /// `actual_q`, rad.
    pub q: [f64; 6],
    /// `actual_qd`, rad/s.
    pub qd: [f64; 6],
    /// `target_q`, rad.
    pub target_q: [f64; 6],
    /// `actual_TCP_force`: force (N) and torque (N·m) at the TCP in the
    /// base frame, the wrench the robot exerts on the environment's
    /// opposite (UR convention: payload-compensated).
    pub tcp_force: [f64; 6],
    /// `ft_raw_wrench` (PolyScope >= 5.9): raw sensor wrench in the flange
    /// frame, N and N·m.
    pub ft_raw_wrench: Option<[f64; 6]>,
    /// `robot_mode` (7 = RUNNING).
    pub robot_mode: i32,
    /// `safety_mode` (1 = NORMAL).
    pub safety_mode: i32,
    /// `safety_status_bits` (see [`safety_bits`]).
    pub safety_status_bits: u32,
    /// `runtime_state` (2 = PLAYING).
    pub runtime_state: u32,
    /// `speed_scaling` (speed slider times safety scaling, 0..1).
    pub speed_scaling: f64,
    /// `output_int_register_<offset>`: the last sequence number the
    /// script acted on (-1 after STOP, -2 when stalled).
    pub echoed_seq: i32,
    /// `standard_analog_input0`, `standard_analog_input1`: the control-box
    /// analog inputs, in V or mA by `analog_io_types` (NaN when not
    /// streamed, see [`io`](Self::io)).
    pub analog_in: [f64; 2],
    /// `tool_analog_input0`, `tool_analog_input1`: the tool-flange analog
    /// inputs, in V or mA by `tool_analog_input_types` (NaN when not
    /// streamed).
    pub tool_analog_in: [f64; 2],
    /// `analog_io_types`: domains of the control-box analog I/O, bits 0-3
    /// = input 0, input 1, output 0, output 1; set = voltage (0 when not
    /// streamed).
    pub analog_io_types: u32,
    /// `tool_analog_input_types`: domains of the tool analog inputs, bits
    /// 0-1; set = voltage (0 when not streamed).
    pub tool_analog_input_types: u32,
    /// `actual_digital_input_bits`: bit n = digital input n (0-7
    /// standard, 8-15 configurable, 16-17 tool; 0 when not streamed).
    pub digital_in: u64,
    /// The I/O outputs the controller streams (the same in every state of
    /// a connection); the others hold the placeholders above, and
    /// [`read_signal`](Self::read_signal) refuses the signals that need
    /// them.
    pub io: IoOutputs,
}

impl RobotState {
    /// Robot mode, if known.
    pub fn mode(&self) -> Option<RobotMode> {
        RobotMode::from_code(self.robot_mode)
    }

    /// Safety mode, if known.
    pub fn safety(&self) -> Option<SafetyStatus> {
        SafetyStatus::from_code(self.safety_mode)
    }

    /// Runtime state, if known.
    pub fn runtime(&self) -> Option<RuntimeState> {
        RuntimeState::from_code(self.runtime_state)
    }

    /// Protective stop bit (2).
    pub fn is_protective_stopped(&self) -> bool {
        self.safety_status_bits & safety_bits::PROTECTIVE_STOPPED != 0
    }

    /// Emergency stop bits (5 system, 6 robot, 7 emergency stopped).
    pub fn is_emergency_stopped(&self) -> bool {
        self.safety_status_bits
            & (safety_bits::EMERGENCY_STOPPED
                | safety_bits::SYSTEM_EMERGENCY_STOPPED
                | safety_bits::ROBOT_EMERGENCY_STOPPED)
            != 0
    }

    /// The wrench selected by `choice`.
    pub fn wrench(&self, choice: FtChoice) -> Option<[f64; 6]> {
        match choice {
            FtChoice::None => None,
            FtChoice::RawWrench => self.ft_raw_wrench,
            FtChoice::TcpForce => Some(self.tcp_force),
        }
    }
}

/// Output variables before the echo register, with their types.
const STATE_OUTPUTS: [(&str, RtdeType); 10] = [
    ("timestamp", RtdeType::Double),
    ("actual_q", RtdeType::Vector6d),
    ("actual_qd", RtdeType::Vector6d),
    ("target_q", RtdeType::Vector6d),
    ("actual_TCP_force", RtdeType::Vector6d),
    ("robot_mode", RtdeType::Int32),
    ("safety_mode", RtdeType::Int32),
    ("safety_status_bits", RtdeType::Uint32),
    ("runtime_state", RtdeType::Uint32),
    ("speed_scaling", RtdeType::Double),
];

/// The required outputs of [`UrRobot`]'s recipe: `timestamp, actual_q,
/// actual_qd, target_q, actual_TCP_force, robot_mode, safety_mode,
/// safety_status_bits, runtime_state, speed_scaling,
/// output_int_register_<offset>` and `ft_raw_wrench` when `ft_raw` (the
/// names of [`crate::proto::rtde::PROJECT_OUTPUTS`] and
/// [`PROJECT_OUTPUTS_WITH_FT_RAW`](crate::proto::rtde::PROJECT_OUTPUTS_WITH_FT_RAW)).
/// The recipe continues with the optional I/O outputs, see
/// [`output_names_with_io`].
pub fn output_names(offset: u8, ft_raw: bool) -> Vec<String> {
    let mut v: Vec<String> = STATE_OUTPUTS.iter().map(|(n, _)| (*n).to_owned()).collect();
    v.push(format!("output_int_register_{offset}"));
    if ft_raw {
        v.push("ft_raw_wrench".to_owned());
    }
    v
}

/// The output recipe names of [`UrRobot`]: [`output_names`] followed by
/// the I/O outputs in `io`, in the order of [`IoOutput::ALL`].
/// [`UrRobot::connect`] asks for [`IoOutputs::supported_by`] the
/// controller first and, when it answers `NOT_FOUND` for some of these,
/// for the rest.
pub fn output_names_with_io(offset: u8, ft_raw: bool, io: IoOutputs) -> Vec<String> {
    OutputLayout { ft_raw, io }.names(offset)
}

/// What the output recipe holds after the required outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct OutputLayout {
    ft_raw: bool,
    io: IoOutputs,
}

impl OutputLayout {
    fn names(&self, offset: u8) -> Vec<String> {
        let mut v = output_names(offset, self.ft_raw);
        v.extend(self.io.iter().map(|o| o.name().to_owned()));
        v
    }

    /// The types of the recipe's fields, in order.
    fn types(&self) -> Vec<RtdeType> {
        let mut v: Vec<RtdeType> = STATE_OUTPUTS.iter().map(|(_, t)| *t).collect();
        v.push(RtdeType::Int32);
        if self.ft_raw {
            v.push(RtdeType::Vector6d);
        }
        v.extend(self.io.iter().map(IoOutput::rtde_type));
        v
    }
}

/// The input recipe names of [`UrRobot`]: `input_int_register_<offset>`,
/// `input_double_register_<offset>..<offset+6>`.
pub fn input_names(offset: u8) -> Vec<String> {
    let o = u16::from(offset);
    let mut v = vec![format!("input_int_register_{o}")];
    v.extend((o..=o + 6).map(|i| format!("input_double_register_{i}")));
    v
}

fn check_types(
    addr: SocketAddr,
    recipe: &Recipe,
    expected: impl Fn(usize) -> RtdeType,
) -> Result<()> {
    for (i, f) in recipe.fields().iter().enumerate() {
        let want = expected(i);
        if f.ty != want {
            return Err(UrError::VariableType {
                addr,
                name: f.name.as_str().to_owned(),
                expected: want,
                got: f.ty,
            });
        }
    }
    Ok(())
}

/// Maps the values of one data package (order of
/// [`OutputLayout::names`]).
fn extract(values: &[RtdeValue], layout: OutputLayout) -> Option<RobotState> {
    let f = |i: usize| values.get(i).and_then(RtdeValue::as_f64);
    let v6 = |i: usize| values.get(i).and_then(RtdeValue::as_vector6d);
    let i32_ = |i: usize| values.get(i).and_then(RtdeValue::as_i32);
    let u32_ = |i: usize| values.get(i).and_then(RtdeValue::as_u32);
    let mut next = STATE_OUTPUTS.len() + 1;
    let ft_raw_wrench = if layout.ft_raw {
        next += 1;
        Some(v6(next - 1)?)
    } else {
        None
    };
    let mut s = RobotState {
        timestamp: f(0)?,
        q: v6(1)?,
        qd: v6(2)?,
        target_q: v6(3)?,
        tcp_force: v6(4)?,
        robot_mode: i32_(5)?,
        safety_mode: i32_(6)?,
        safety_status_bits: u32_(7)?,
        runtime_state: u32_(8)?,
        speed_scaling: f(9)?,
        echoed_seq: i32_(10)?,
        ft_raw_wrench,
        analog_in: [f64::NAN; 2],
        tool_analog_in: [f64::NAN; 2],
        analog_io_types: 0,
        tool_analog_input_types: 0,
        digital_in: 0,
        io: layout.io,
    };
    for o in layout.io.iter() {
        let i = next;
        next += 1;
        match o {
            IoOutput::StandardAnalogInput0 => s.analog_in[0] = f(i)?,
            IoOutput::StandardAnalogInput1 => s.analog_in[1] = f(i)?,
            IoOutput::ToolAnalogInput0 => s.tool_analog_in[0] = f(i)?,
            IoOutput::ToolAnalogInput1 => s.tool_analog_in[1] = f(i)?,
            IoOutput::AnalogIoTypes => s.analog_io_types = u32_(i)?,
            IoOutput::ToolAnalogInputTypes => s.tool_analog_input_types = u32_(i)?,
            IoOutput::DigitalInputBits => match values.get(i)? {
                RtdeValue::Uint64(bits) => s.digital_in = *bits,
                _ => return None,
            },
        }
    }
    Some(s)
}

/// Sets up the output recipe of `layout`; when the controller answers
/// `NOT_FOUND` only for I/O outputs, sets it up again without those.
/// Returns the recipe and the layout it has.
fn setup_state_outputs(
    rtde: &mut RtdeClient,
    offset: u8,
    layout: OutputLayout,
    frequency: f64,
) -> Result<(Recipe, OutputLayout)> {
    let setup = |rtde: &mut RtdeClient, layout: OutputLayout| {
        let names = layout.names(offset);
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        rtde.setup_outputs(&names, frequency)
    };
    match setup(rtde, layout) {
        Ok(recipe) => Ok((recipe, layout)),
        Err(UrError::VariableNotFound { addr, names }) => {
            let mut io = layout.io;
            for name in &names {
                match IoOutput::from_name(name) {
                    Some(o) => io = io.without(o),
                    // A required output is missing: that is the error.
                    None => return Err(UrError::VariableNotFound { addr, names }),
                }
            }
            let layout = OutputLayout { io, ..layout };
            setup(rtde, layout).map(|recipe| (recipe, layout))
        }
        Err(e) => Err(e),
    }
}

/// True for a dashboard `could not understand` reply (command missing in
/// this PolyScope version).
fn not_understood(e: &UrError) -> bool {
    matches!(
        e.dashboard_error(),
        Some(DashboardError::CouldNotUnderstand { .. })
    )
}

fn keep_first(first: &mut Option<UrError>, r: Result<()>) {
    if let Err(e) = r
        && first.is_none()
    {
        *first = Some(e);
    }
}

/// The high-level UR client: a connected, checked robot running the tfa
/// control program.
///
/// [`connect`](Self::connect) leaves the program running and commanding
/// zero velocity. Then, per controller cycle, call
/// [`read_state`](Self::read_state) (blocks on the next data package) and
/// [`command_velocity`](Self::command_velocity) once. If commands stop,
/// the script stops the arm after `stall_cycles` cycles and the RTDE
/// watchdog after `1 / watchdog_hz` s. [`stop`](Self::stop) (also run on
/// drop) stops the arm and closes the connections.
#[derive(Debug)]
pub struct UrRobot {
    config: UrConfig,
    dashboard: Option<DashboardClient>,
    rtde: RtdeClient,
    version: ControllerVersion,
    polyscope: SoftwareVersion,
    rate_hz: u32,
    layout: OutputLayout,
    seq: i32,
    monitor: StreamHealth,
    last_state: Option<RobotState>,
    fault: Option<Fault>,
    stopped: bool,
    script: String,
    calibration: Option<Calibration>,
    calibration_mismatch: bool,
}

/// Shortest wait for the kinematics info (the secondary interface sends a
/// robot state every 100 ms).
pub const CALIBRATION_TIMEOUT: Duration = Duration::from_secs(2);

impl UrRobot {
    /// Connects and starts the control program:
    ///
    /// 1. dashboard: `PolyscopeVersion`; on e-series `is in remote
    ///    control` must be true; `safetystatus` must be NORMAL; `robotmode`
    ///    must be RUNNING, or is brought there with `power on` /
    ///    `brake release` when [`UrConfig::power_on`] /
    ///    [`UrConfig::brake_release`] ask for it (waiting up to
    ///    `startup_timeout`); with [`CalibrationCheck::Expect`], before
    ///    that, the kinematics info is read from the secondary interface
    ///    (within the longer of `timeout` and [`CALIBRATION_TIMEOUT`]) and
    ///    its hash compared ([`UrError::CalibrationMismatch`]);
    /// 2. RTDE: negotiate v2, outputs ([`output_names_with_io`]: the
    ///    required ones and the I/O outputs [`IoOutputs::supported_by`]
    ///    the controller) at the stream rate, inputs ([`input_names`]),
    ///    start. When the controller answers `NOT_FOUND` only for I/O
    ///    outputs, the outputs are set up again without those (see
    ///    [`io_outputs`](Self::io_outputs)); a missing required output
    ///    is [`UrError::VariableNotFound`];
    /// 3. first command (sequence 1, qd = 0), upload of the control
    ///    script (with [`UrConfig::setup`], its payload call chosen by
    ///    [`PayloadCall::for_version`]), then zero-velocity commands every cycle until
    ///    `runtime_state` is PLAYING and the script echoes a sequence
    ///    number sent (within `startup_timeout`).
    ///
    /// An error after step 2 stops the program again (as [`stop`](Self::stop)).
    pub fn connect(config: UrConfig) -> Result<Self> {
        config.validate()?;
        let host = config.host;
        let mut dash =
            DashboardClient::connect(SocketAddr::new(host, config.dashboard_port), config.timeout)?;
        let polyscope = dash.polyscope_version()?;
        if polyscope.major >= 5 {
            match dash.is_in_remote_control() {
                Ok(true) => {}
                Ok(false) => return Err(UrError::NotInRemoteControl { host }),
                // Before 5.6 the command (and local/remote mode) does not exist.
                Err(e) if not_understood(&e) => {}
                Err(e) => return Err(e),
            }
        }
        let status = match dash.safety_status() {
            Ok(s) => s,
            // `safetystatus` is missing before 3.10 / 5.4.
            Err(e) if not_understood(&e) => dash.safety_mode()?,
            Err(e) => return Err(e),
        };
        if status != SafetyStatus::Normal {
            return Err(UrError::SafetyNotNormal { host, status });
        }
        let (calibration, calibration_mismatch) = match &config.calibration {
            CalibrationCheck::Off => (None, false),
            CalibrationCheck::Expect {
                expected,
                allow_mismatch,
            } => {
                let addr = SocketAddr::new(host, config.secondary_port);
                let limit = config.timeout.max(CALIBRATION_TIMEOUT);
                let c = read_kinematics(addr, limit)?;
                let robot = c.kinematics.hash();
                let mismatch = robot != *expected;
                if mismatch && !allow_mismatch {
                    return Err(UrError::CalibrationMismatch {
                        host,
                        robot,
                        expected: expected.clone(),
                    });
                }
                (Some(c), mismatch)
            }
        };
        bring_to_running(&mut dash, &config)?;

        let rtde_addr = SocketAddr::new(host, config.rtde_port);
        let mut rtde = RtdeClient::connect(rtde_addr, config.timeout)?;
        let version = rtde.negotiate()?;
        let ft_raw = version.has_ft_raw_wrench();
        if config.ft == FtChoice::RawWrench && !ft_raw {
            return Err(UrError::FtRawWrenchUnavailable { host, version });
        }
        let controller_rate = version.stream_rate_hz();
        let rate_hz = match config.frequency_hz {
            None => controller_rate,
            Some(f) if (1..=controller_rate).contains(&f) => f,
            Some(f) => {
                return Err(UrError::InvalidConfig {
                    what: format!(
                        "output frequency {f} Hz is outside 1..={controller_rate} Hz for controller {version}"
                    ),
                });
            }
        };
        let setup = RobotSetup {
            payload_call: PayloadCall::for_version(&version),
            ..config.setup
        };
        let script = control_script_with(&config.script_config(rate_hz), &setup)?;
        let offset = config.register_offset;
        let wanted = OutputLayout {
            ft_raw,
            io: IoOutputs::supported_by(&version),
        };
        let (out_recipe, layout) =
            setup_state_outputs(&mut rtde, offset, wanted, f64::from(rate_hz))?;
        let types = layout.types();
        check_types(rtde_addr, &out_recipe, |i| {
            types.get(i).copied().unwrap_or(RtdeType::Vector6d)
        })?;
        let inputs = input_names(offset);
        let inputs: Vec<&str> = inputs.iter().map(String::as_str).collect();
        let in_recipe = rtde.setup_inputs(&inputs)?;
        check_types(rtde_addr, &in_recipe, |i| {
            if i == 0 {
                RtdeType::Int32
            } else {
                RtdeType::Double
            }
        })?;
        rtde.start()?;

        let mut robot = UrRobot {
            config,
            dashboard: Some(dash),
            rtde,
            version,
            polyscope,
            rate_hz,
            layout,
            seq: 0,
            monitor: StreamHealth::new(rate_hz),
            last_state: None,
            fault: None,
            stopped: false,
            script,
            calibration,
            calibration_mismatch,
        };
        // From here on, dropping `robot` on an error runs `stop`.
        robot.send_command([0.0; 6])?;
        let first_seq = robot.seq;
        upload_script(
            SocketAddr::new(host, robot.config.script_port),
            &robot.script,
            robot.config.timeout,
        )?;
        robot.wait_for_script(first_seq)?;
        Ok(robot)
    }

    fn wait_for_script(&mut self, first_seq: i32) -> Result<()> {
        let started = Instant::now();
        let limit = self.config.startup_timeout;
        loop {
            let remaining = limit.saturating_sub(started.elapsed());
            let last = self.last_state;
            if remaining.is_zero() {
                return Err(UrError::ScriptNotStarted {
                    host: self.config.host,
                    waited: limit,
                    runtime_state: last.map_or(u32::MAX, |s| s.runtime_state),
                    offset: self.config.register_offset,
                    echoed: last.map_or(0, |s| s.echoed_seq),
                    first_seq,
                });
            }
            let state = match self.receive_state(remaining.min(self.config.timeout)) {
                Ok(s) => s,
                Err(UrError::Timeout { .. }) if started.elapsed() >= limit => continue,
                Err(e) => return Err(e),
            };
            self.check_safety(&state)?;
            if state.runtime_state == RuntimeState::Playing.code()
                && (first_seq..=self.seq).contains(&state.echoed_seq)
            {
                return Ok(());
            }
            self.send_command([0.0; 6])?;
        }
    }

    /// Next data package as a state; updates the monitor and `last_state`.
    fn receive_state(&mut self, timeout: Duration) -> Result<RobotState> {
        let values = match self.rtde.receive(timeout) {
            Ok(v) => v,
            Err(e) => {
                if matches!(e, UrError::Timeout { .. }) {
                    self.monitor.on_timeout();
                }
                return Err(e);
            }
        };
        let state = extract(values, self.layout).ok_or(UrError::StateLayout {
            addr: self.rtde.addr(),
        })?;
        self.last_state = Some(state);
        Ok(state)
    }

    fn latch(&mut self, fault: Fault, e: UrError) -> UrError {
        self.fault.get_or_insert(fault);
        e
    }

    fn check_safety(&mut self, s: &RobotState) -> Result<()> {
        let host = self.config.host;
        let bits = s.safety_status_bits;
        if s.is_emergency_stopped() {
            return Err(self.latch(Fault::EmergencyStop, UrError::EmergencyStop { host, bits }));
        }
        if s.is_protective_stopped() {
            return Err(self.latch(
                Fault::ProtectiveStop,
                UrError::ProtectiveStop { host, bits },
            ));
        }
        if s.safety_mode != SafetyStatus::Normal.code() {
            let mode = s.safety_mode;
            return Err(self.latch(Fault::SafetyMode(mode), UrError::SafetyMode { host, mode }));
        }
        Ok(())
    }

    fn check_program(&mut self, s: &RobotState) -> Result<()> {
        let host = self.config.host;
        if s.echoed_seq == ECHO_STALLED {
            return Err(self.latch(Fault::ScriptStalled, UrError::ScriptStalled { host }));
        }
        if s.runtime_state != RuntimeState::Playing.code() {
            let runtime_state = s.runtime_state;
            return Err(self.latch(
                Fault::ProgramNotRunning(runtime_state),
                UrError::ProgramNotRunning {
                    host,
                    runtime_state,
                },
            ));
        }
        Ok(())
    }

    /// Blocks until the next data package (at most `timeout`; a timeout is
    /// counted by the [`stream_health`](Self::stream_health) and returned as
    /// [`UrError::Timeout`]) and returns the state, after these checks,
    /// each its own error: emergency stop ([`UrError::EmergencyStop`]),
    /// protective stop ([`UrError::ProtectiveStop`]), safety mode not
    /// NORMAL ([`UrError::SafetyMode`]), the script reporting a stall
    /// ([`UrError::ScriptStalled`]), `runtime_state` not PLAYING
    /// ([`UrError::ProgramNotRunning`]) and a timestamp that did not
    /// advance ([`UrError::StreamStalled`]). The first five latch a
    /// [`Fault`] that makes [`command_velocity`](Self::command_velocity)
    /// refuse; timestamp gaps are only counted by the monitor. The state
    /// is kept in [`last_state`](Self::last_state) even when a check
    /// fails.
    pub fn read_state(&mut self, timeout: Duration) -> Result<RobotState> {
        if self.stopped {
            return Err(UrError::Stopped {
                host: self.config.host,
            });
        }
        let state = self.receive_state(timeout)?;
        let check = self.monitor.on_packet(state.timestamp);
        self.check_safety(&state)?;
        self.check_program(&state)?;
        if let PacketCheck::NotAdvancing { previous } = check {
            return Err(UrError::StreamStalled {
                host: self.config.host,
                timestamp: state.timestamp,
                previous,
            });
        }
        Ok(state)
    }

    /// Next sequence number (1, 2, ...; wraps to 1 after `i32::MAX`).
    fn next_seq(&mut self) -> i32 {
        self.seq = match self.seq.checked_add(1) {
            Some(n) if n >= 1 => n,
            _ => 1,
        };
        self.seq
    }

    fn send_raw(&mut self, seq: i32, qd: [f64; 6]) -> Result<()> {
        let values = [
            RtdeValue::Int32(seq),
            RtdeValue::Double(qd[0]),
            RtdeValue::Double(qd[1]),
            RtdeValue::Double(qd[2]),
            RtdeValue::Double(qd[3]),
            RtdeValue::Double(qd[4]),
            RtdeValue::Double(qd[5]),
            RtdeValue::Double(self.config.acceleration),
        ];
        self.rtde.send_inputs(&values)
    }

    fn send_command(&mut self, qd: [f64; 6]) -> Result<()> {
        let seq = self.next_seq();
        self.send_raw(seq, qd)
    }

    /// Commands joint velocities `qd` (rad/s, base first) for the next
    /// cycle: one data package with the next sequence number, the
    /// velocities and the configured acceleration. Refuses non-finite
    /// values ([`UrError::NonFiniteVelocity`]) and values above
    /// [`UrConfig::max_joint_speed`] ([`UrError::JointSpeedLimit`]), both
    /// naming the joint, and any command after a latched fault
    /// ([`UrError::Faulted`]) or after [`stop`](Self::stop).
    pub fn command_velocity(&mut self, qd: [f64; 6]) -> Result<()> {
        let host = self.config.host;
        if self.stopped {
            return Err(UrError::Stopped { host });
        }
        if let Some(fault) = self.fault {
            return Err(UrError::Faulted { host, fault });
        }
        for (joint, (&value, &limit)) in qd.iter().zip(&self.config.max_joint_speed).enumerate() {
            if !value.is_finite() {
                return Err(UrError::NonFiniteVelocity { joint, value });
            }
            if value.abs() > limit {
                return Err(UrError::JointSpeedLimit {
                    joint,
                    value,
                    limit,
                });
            }
        }
        self.send_command(qd)
    }

    /// Orderly stop: writes qd = 0 once (next sequence number), then the
    /// STOP sequence number (-1, the script runs `stopj` and ends), pauses
    /// RTDE (`P`) and closes the sockets. Every step is attempted; the
    /// first error is returned. Later calls return `Ok` and do nothing.
    /// Blocks at most about two [`UrConfig::timeout`]s (the writes and the
    /// pause reply); the robot-side deadmen stop the arm anyway when the
    /// link is gone.
    pub fn stop(&mut self) -> Result<()> {
        if self.stopped {
            return Ok(());
        }
        self.stopped = true;
        let mut first = None;
        let seq = self.next_seq();
        let r = self.send_raw(seq, [0.0; 6]);
        keep_first(&mut first, r);
        let r = self.send_raw(SEQ_STOP, [0.0; 6]);
        keep_first(&mut first, r);
        let r = self.rtde.pause();
        keep_first(&mut first, r);
        self.rtde.shutdown();
        if let Some(d) = self.dashboard.take() {
            d.close();
        }
        first.map_or(Ok(()), Err)
    }

    /// Configuration.
    pub fn config(&self) -> &UrConfig {
        &self.config
    }

    /// Controller version from RTDE.
    pub fn controller_version(&self) -> ControllerVersion {
        self.version
    }

    /// PolyScope version from the dashboard.
    pub fn polyscope_version(&self) -> SoftwareVersion {
        self.polyscope
    }

    /// Stream rate (RTDE output frequency and script loop rate), Hz.
    pub fn rate_hz(&self) -> u32 {
        self.rate_hz
    }

    /// The I/O outputs the recipe streams (those the controller did not
    /// answer `NOT_FOUND` for); [`RobotState::io`] of every state.
    pub fn io_outputs(&self) -> IoOutputs {
        self.layout.io
    }

    /// Whether every state will have what `s` needs (check a task's
    /// bindings before the loop).
    ///
    /// # Errors
    /// As [`IoOutputs::check`]: [`SignalReadError::Unavailable`] naming
    /// the missing RTDE output, [`SignalReadError::NoSuchInput`].
    pub fn check_signal(
        &self,
        s: crate::signal::RobotSignal,
    ) -> std::result::Result<(), SignalReadError> {
        self.layout.io.check(s)
    }

    /// Last sequence number sent.
    pub fn seq(&self) -> i32 {
        self.seq
    }

    /// The calibration read at connect (with
    /// [`CalibrationCheck::Expect`]).
    pub fn calibration(&self) -> Option<&Calibration> {
        self.calibration.as_ref()
    }

    /// The robot's calibration differed from the expected one and the
    /// mismatch was allowed.
    pub fn calibration_mismatch(&self) -> bool {
        self.calibration_mismatch
    }

    /// The control program that was uploaded.
    pub fn script(&self) -> &str {
        &self.script
    }

    /// Last state received (also when its checks failed).
    pub fn last_state(&self) -> Option<RobotState> {
        self.last_state
    }

    /// Controller timestamp of the last state returned or checked by
    /// [`read_state`](Self::read_state), s (`None` before the first).
    pub fn last_timestamp(&self) -> Option<f64> {
        self.monitor.last_timestamp()
    }

    /// Stream health counters (of the states read by
    /// [`read_state`](Self::read_state); start-up is not counted).
    pub fn stream_health(&self) -> &StreamHealth {
        &self.monitor
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<Fault> {
        self.fault
    }

    /// True after [`stop`](Self::stop).
    pub fn is_stopped(&self) -> bool {
        self.stopped
    }

    /// The dashboard connection (for recovery commands), until
    /// [`stop`](Self::stop).
    pub fn dashboard(&mut self) -> Option<&mut DashboardClient> {
        self.dashboard.as_mut()
    }

    /// The RTDE connection (skipped text messages, recipes).
    pub fn rtde(&self) -> &RtdeClient {
        &self.rtde
    }
}

impl Drop for UrRobot {
    fn drop(&mut self) {
        if !self.stopped {
            let _ = self.stop();
        }
    }
}

/// Polls `robotmode` until it is one of `targets` or `deadline`.
fn wait_mode(
    dash: &mut DashboardClient,
    host: IpAddr,
    targets: &[RobotMode],
    started: Instant,
    limit: Duration,
) -> Result<RobotMode> {
    loop {
        let mode = dash.robot_mode()?;
        if targets.contains(&mode) {
            return Ok(mode);
        }
        if started.elapsed() >= limit {
            return Err(UrError::RobotModeTimeout {
                host,
                mode,
                target: targets.first().copied().unwrap_or(RobotMode::Running),
                waited: limit,
            });
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Brings the arm to RUNNING with `power on` / `brake release` as the
/// configuration allows.
fn bring_to_running(dash: &mut DashboardClient, config: &UrConfig) -> Result<()> {
    let host = config.host;
    let started = Instant::now();
    let limit = config.startup_timeout;
    let mut mode = dash.robot_mode()?;
    match mode {
        RobotMode::Running => return Ok(()),
        RobotMode::PowerOff | RobotMode::Booting | RobotMode::PowerOn => {
            if !config.power_on {
                return Err(UrError::RobotNotRunning {
                    host,
                    mode,
                    hint: "power the arm on, or set power_on",
                });
            }
            if mode == RobotMode::PowerOff {
                dash.power_on()?;
            }
            mode = wait_mode(
                dash,
                host,
                &[RobotMode::Idle, RobotMode::Running],
                started,
                limit,
            )?;
        }
        _ => {}
    }
    if mode == RobotMode::Idle {
        if !config.brake_release {
            return Err(UrError::RobotNotRunning {
                host,
                mode,
                hint: "release the brakes, or set brake_release",
            });
        }
        dash.brake_release()?;
        mode = wait_mode(dash, host, &[RobotMode::Running], started, limit)?;
    }
    if mode != RobotMode::Running {
        return Err(UrError::RobotNotRunning {
            host,
            mode,
            hint: "the arm must be powered on with the brakes released",
        });
    }
    Ok(())
}
