//! The one error type of the UR client, [`UrError`].

use std::io;
use std::net::{IpAddr, SocketAddr};
use std::time::Duration;

use thiserror::Error;

use crate::proto::dashboard::{DashboardError, RobotMode, SafetyStatus};
use crate::proto::rtde::{ControllerVersion, MessageLevel, RtdeError, RtdeType};

use super::primary::PrimaryError;

/// Which UR server a network error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Service {
    /// Dashboard server (TCP 29999).
    Dashboard,
    /// RTDE (TCP 30004).
    Rtde,
    /// The interface the control script is sent to (TCP 30003).
    Script,
    /// The primary / secondary client interface (TCP 30001 / 30002).
    Primary,
}

impl std::fmt::Display for Service {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Service::Dashboard => "dashboard",
            Service::Rtde => "RTDE",
            Service::Script => "script interface",
            Service::Primary => "primary/secondary interface",
        })
    }
}

/// A latched robot fault: after [`crate::ur::UrRobot::read_state`] has
/// reported one, motion commands are refused until a new connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Fault {
    /// Protective stop (`safety_status_bits` bit 2).
    ProtectiveStop,
    /// Emergency stop (`safety_status_bits` bit 7).
    EmergencyStop,
    /// `safety_mode` other than NORMAL (the value).
    SafetyMode(i32),
    /// `runtime_state` other than PLAYING (the value).
    ProgramNotRunning(u32),
    /// The control script stopped because the sequence number stalled.
    ScriptStalled,
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Fault::ProtectiveStop => f.write_str("a protective stop"),
            Fault::EmergencyStop => f.write_str("an emergency stop"),
            Fault::SafetyMode(m) => write!(f, "safety mode {} ({m})", safety_mode_name(*m)),
            Fault::ProgramNotRunning(s) => {
                write!(f, "runtime state {} ({s})", runtime_state_name(*s))
            }
            Fault::ScriptStalled => f.write_str("a stalled control script"),
        }
    }
}

/// Name of a `safety_mode` value (`"UNKNOWN"` when not known).
pub fn safety_mode_name(mode: i32) -> &'static str {
    SafetyStatus::from_code(mode).map_or("UNKNOWN", SafetyStatus::name)
}

/// Name of a `robot_mode` value (`"UNKNOWN"` when not known).
pub fn robot_mode_name(mode: i32) -> &'static str {
    RobotMode::from_code(mode).map_or("UNKNOWN", RobotMode::name)
}

/// Name of a `runtime_state` value (`"UNKNOWN"` when not known).
pub fn runtime_state_name(state: u32) -> &'static str {
    match state {
        0 => "STOPPING",
        1 => "STOPPED",
        2 => "PLAYING",
        3 => "PAUSING",
        4 => "PAUSED",
        5 => "RESUMING",
        _ => "UNKNOWN",
    }
}

fn join(names: &[String]) -> String {
    names.join(", ")
}

/// Errors of the UR client (dashboard, RTDE, script upload, the
/// high-level [`UrRobot`](crate::ur::UrRobot)).
#[derive(Debug, Error)]
pub enum UrError {
    /// The TCP connection could not be opened.
    #[error("{service} {addr}: cannot connect: {source}")]
    Connect {
        /// Server.
        service: Service,
        /// Address.
        addr: SocketAddr,
        /// OS error.
        source: io::Error,
    },
    /// A socket operation failed.
    #[error("{service} {addr}: I/O error while {what}: {source}")]
    Io {
        /// Server.
        service: Service,
        /// Address.
        addr: SocketAddr,
        /// What was being done.
        what: &'static str,
        /// OS error.
        source: io::Error,
    },
    /// No (complete) answer arrived in time.
    #[error("{service} {addr}: timed out after {waited:?} waiting for {what}")]
    Timeout {
        /// Server.
        service: Service,
        /// Address.
        addr: SocketAddr,
        /// What was awaited.
        what: &'static str,
        /// The timeout that ran out.
        waited: Duration,
    },
    /// The peer closed the connection.
    #[error("{service} {addr}: connection closed by the peer while {what}")]
    ConnectionClosed {
        /// Server.
        service: Service,
        /// Address.
        addr: SocketAddr,
        /// What was being done.
        what: &'static str,
    },
    /// A dashboard reply that is a failure, unknown or not the answer to
    /// the command (the error carries the reply text).
    #[error("dashboard {addr}: `{command}`: {source}")]
    Dashboard {
        /// Address.
        addr: SocketAddr,
        /// Command sent (`<connect>` for the banner).
        command: &'static str,
        /// What was wrong with the reply.
        source: Box<DashboardError>,
    },
    /// An earlier dashboard reply timed out or was garbled, so replies
    /// can no longer be matched to commands.
    #[error("dashboard {addr}: replies are out of step after an earlier error; reconnect")]
    DashboardDesynchronized {
        /// Address.
        addr: SocketAddr,
    },
    /// An RTDE packet could not be encoded or decoded (bad framing, wrong
    /// recipe id or size, malformed reply, ...).
    #[error("RTDE {addr}: {source}")]
    Rtde {
        /// Address.
        addr: SocketAddr,
        /// Packet-layer error.
        source: Box<RtdeError>,
    },
    /// The controller refused RTDE protocol version 2.
    #[error("RTDE {addr}: the controller refused protocol version 2 (this client needs v2)")]
    ProtocolRefused {
        /// Address.
        addr: SocketAddr,
    },
    /// A packet of a type that does not fit here.
    #[error("RTDE {addr}: unexpected message '{}' while waiting for {expected}", char::from(*got))]
    UnexpectedMessage {
        /// Address.
        addr: SocketAddr,
        /// What was awaited.
        expected: &'static str,
        /// Type byte received.
        got: u8,
    },
    /// A call out of order (for example `receive` before `start`).
    #[error("RTDE {addr}: {what} needs {needed} first")]
    NotReady {
        /// Address.
        addr: SocketAddr,
        /// The call.
        what: &'static str,
        /// The missing step.
        needed: &'static str,
    },
    /// The controller answered `NOT_FOUND` for these variables.
    #[error("RTDE {addr}: variables not found by the controller: {}", join(names))]
    VariableNotFound {
        /// Address.
        addr: SocketAddr,
        /// The unknown names, in request order.
        names: Vec<String>,
    },
    /// The controller answered `IN_USE` for these input variables (owned
    /// by another RTDE client or a fieldbus).
    #[error(
        "RTDE {addr}: variables in use by another client or a fieldbus: {}",
        join(names)
    )]
    InUse {
        /// Address.
        addr: SocketAddr,
        /// The names, in request order.
        names: Vec<String>,
    },
    /// A variable has another type than this client needs.
    #[error("RTDE {addr}: variable {name} has type {got}, expected {expected}")]
    VariableType {
        /// Address.
        addr: SocketAddr,
        /// Variable.
        name: String,
        /// Type needed.
        expected: RtdeType,
        /// Type answered.
        got: RtdeType,
    },
    /// A data package whose values do not fit the output recipe this
    /// client set up.
    #[error("RTDE {addr}: data package does not match the output recipe")]
    StateLayout {
        /// Address.
        addr: SocketAddr,
    },
    /// The controller answered `accepted = 0` to start or pause.
    #[error("RTDE {addr}: the controller refused to {what}")]
    Refused {
        /// Address.
        addr: SocketAddr,
        /// `start` or `pause`.
        what: &'static str,
    },
    /// The controller sent a text message of level EXCEPTION or ERROR.
    #[error("RTDE {addr}: controller {level:?} message from {origin:?}: {text}")]
    ControllerMessage {
        /// Address.
        addr: SocketAddr,
        /// Level.
        level: MessageLevel,
        /// Message text.
        text: String,
        /// Source field of the message.
        origin: String,
    },
    /// A configuration value is out of range.
    #[error("invalid configuration: {what}")]
    InvalidConfig {
        /// What and why.
        what: String,
    },
    /// The robot is not in mode RUNNING and was not asked to get there.
    #[error("robot {host}: robot mode is {mode}, expected RUNNING ({hint})")]
    RobotNotRunning {
        /// Robot.
        host: IpAddr,
        /// Current mode.
        mode: RobotMode,
        /// What to do.
        hint: &'static str,
    },
    /// Power on / brake release did not reach the mode in time.
    #[error("robot {host}: robot mode still {mode} after {waited:?} waiting for {target}")]
    RobotModeTimeout {
        /// Robot.
        host: IpAddr,
        /// Last mode seen.
        mode: RobotMode,
        /// Mode waited for.
        target: RobotMode,
        /// Time waited.
        waited: Duration,
    },
    /// The dashboard safety status is not NORMAL at connect.
    #[error("robot {host}: safety status is {status}, expected NORMAL")]
    SafetyNotNormal {
        /// Robot.
        host: IpAddr,
        /// Status.
        status: SafetyStatus,
    },
    /// An e-series robot in local mode (`is in remote control` false).
    #[error("robot {host}: not in remote control (switch the teach pendant to Remote Control)")]
    NotInRemoteControl {
        /// Robot.
        host: IpAddr,
    },
    /// `FtChoice::RawWrench` on a controller without `ft_raw_wrench`.
    #[error(
        "robot {host}: ft_raw_wrench needs PolyScope 5.9 or newer, the controller is {version}"
    )]
    FtRawWrenchUnavailable {
        /// Robot.
        host: IpAddr,
        /// Controller version.
        version: ControllerVersion,
    },
    /// The control script did not report running in time.
    #[error(
        "robot {host}: control script not running after {waited:?} (runtime_state {} ({runtime_state}), \
         output_int_register_{offset} = {echoed}, waiting for an echo of {first_seq} or later)",
        runtime_state_name(*runtime_state)
    )]
    ScriptNotStarted {
        /// Robot.
        host: IpAddr,
        /// Time waited.
        waited: Duration,
        /// Last runtime state.
        runtime_state: u32,
        /// Register offset.
        offset: u8,
        /// Last echoed value.
        echoed: i32,
        /// First sequence number sent.
        first_seq: i32,
    },
    /// Protective stop (`safety_status_bits` bit 2).
    #[error("robot {host}: protective stop (safety_status_bits {bits:#x})")]
    ProtectiveStop {
        /// Robot.
        host: IpAddr,
        /// The bits.
        bits: u32,
    },
    /// Emergency stop (`safety_status_bits` bit 7).
    #[error("robot {host}: emergency stop (safety_status_bits {bits:#x})")]
    EmergencyStop {
        /// Robot.
        host: IpAddr,
        /// The bits.
        bits: u32,
    },
    /// `safety_mode` other than NORMAL.
    #[error("robot {host}: safety mode {} ({mode}), expected NORMAL", safety_mode_name(*mode))]
    SafetyMode {
        /// Robot.
        host: IpAddr,
        /// The mode value.
        mode: i32,
    },
    /// `runtime_state` other than PLAYING: the control program stopped.
    #[error("robot {host}: control program not running (runtime_state {} ({runtime_state}))", runtime_state_name(*runtime_state))]
    ProgramNotRunning {
        /// Robot.
        host: IpAddr,
        /// The state value.
        runtime_state: u32,
    },
    /// The control script reported a stalled sequence number (-2) and
    /// stopped the arm.
    #[error("robot {host}: the control script stopped the arm: sequence number stalled")]
    ScriptStalled {
        /// Robot.
        host: IpAddr,
    },
    /// The controller timestamp did not advance between two packets.
    #[error("robot {host}: controller timestamp not advancing ({timestamp} s after {previous} s)")]
    StreamStalled {
        /// Robot.
        host: IpAddr,
        /// New timestamp.
        timestamp: f64,
        /// Previous timestamp.
        previous: f64,
    },
    /// A commanded joint velocity is NaN or infinite.
    #[error("joint {joint}: commanded velocity {value} is not finite")]
    NonFiniteVelocity {
        /// Joint index (0 = base).
        joint: usize,
        /// Value.
        value: f64,
    },
    /// A commanded joint velocity is above the configured limit.
    #[error("joint {joint}: commanded velocity {value} rad/s exceeds the limit of {limit} rad/s")]
    JointSpeedLimit {
        /// Joint index (0 = base).
        joint: usize,
        /// Value.
        value: f64,
        /// Limit.
        limit: f64,
    },
    /// Motion commands are refused after a fault.
    #[error("robot {host}: command refused after {fault}; stop and reconnect")]
    Faulted {
        /// Robot.
        host: IpAddr,
        /// The fault.
        fault: Fault,
    },
    /// A primary-interface package could not be read.
    #[error("primary/secondary interface {addr}: {source}")]
    Primary {
        /// Address.
        addr: SocketAddr,
        /// What is wrong with the package.
        source: PrimaryError,
    },
    /// The robot's factory calibration is not the one the controller was
    /// generated for.
    #[error(
        "robot {host}: its calibration is {robot} but the controller was generated for {expected}; regenerate the controller from the robot's calibrated URDF (tfa-calibrate), or override with --allow-calibration-mismatch"
    )]
    CalibrationMismatch {
        /// Robot.
        host: IpAddr,
        /// The robot's kinematics hash.
        robot: String,
        /// The hash the controller was generated for.
        expected: String,
    },
    /// The robot client was stopped.
    #[error("robot {host}: the client is stopped")]
    Stopped {
        /// Robot.
        host: IpAddr,
    },
}

impl UrError {
    /// The dashboard-layer error inside [`UrError::Dashboard`].
    pub fn dashboard_error(&self) -> Option<&DashboardError> {
        match self {
            UrError::Dashboard { source, .. } => Some(source),
            _ => None,
        }
    }

    /// The packet-layer error inside [`UrError::Rtde`].
    pub fn rtde_error(&self) -> Option<&RtdeError> {
        match self {
            UrError::Rtde { source, .. } => Some(source),
            _ => None,
        }
    }

    /// [`UrError::Dashboard`] for `command` at `addr`.
    pub(crate) fn dashboard(addr: SocketAddr, command: &'static str, e: DashboardError) -> Self {
        UrError::Dashboard {
            addr,
            command,
            source: Box::new(e),
        }
    }

    /// [`UrError::Rtde`] at `addr`.
    pub(crate) fn rtde(addr: SocketAddr, e: RtdeError) -> Self {
        UrError::Rtde {
            addr,
            source: Box::new(e),
        }
    }

    /// Maps an I/O error of `service` at `addr`: timeouts become
    /// [`UrError::Timeout`], resets and broken pipes
    /// [`UrError::ConnectionClosed`], the rest [`UrError::Io`].
    pub(crate) fn from_io(
        service: Service,
        addr: SocketAddr,
        what: &'static str,
        waited: Duration,
        e: io::Error,
    ) -> Self {
        match e.kind() {
            io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut => UrError::Timeout {
                service,
                addr,
                what,
                waited,
            },
            io::ErrorKind::ConnectionReset
            | io::ErrorKind::ConnectionAborted
            | io::ErrorKind::BrokenPipe
            | io::ErrorKind::UnexpectedEof
            | io::ErrorKind::NotConnected => UrError::ConnectionClosed {
                service,
                addr,
                what,
            },
            _ => UrError::Io {
                service,
                addr,
                what,
                source: e,
            },
        }
    }
}

/// Result with [`UrError`].
pub type Result<T, E = UrError> = std::result::Result<T, E>;
