//! The tfa control program: a short URScript that turns RTDE input
//! registers into `speedj` calls, and its upload.
//!
//! # Registers (offset `o`, default 24: the external-client range)
//!
//! | register | direction | meaning |
//! |---|---|---|
//! | `input_int_register_o` | client → robot | sequence number, incremented by the client every cycle; [`SEQ_STOP`] (-1) = STOP |
//! | `input_double_register_o` .. `o+5` | client → robot | joint velocities qd (rad/s), base first |
//! | `input_double_register_o+6` | client → robot | acceleration for `speedj` (rad/s²) |
//! | `output_int_register_o` | robot → client | the last sequence number acted on; [`ECHO_STOPPED`] (-1) after STOP, [`ECHO_STALLED`] (-2) when the script stopped on a stalled sequence number |
//!
//! # Program
//!
//! Once: `rtde_set_watchdog("input_int_register_o", watchdog_hz, "stop")`
//! (the controller stops the program when the client does not write the
//! sequence register at least `watchdog_hz` times a second).
//! Then every controller cycle:
//! 1. read the sequence register;
//! 2. if it is -1: write -1 to the output register, `stopj(accel)`, end;
//! 3. if it has not changed for `stall` cycles: write -2, `stopj(accel)`,
//!    end;
//! 4. otherwise write the sequence number to the output register and
//!    call `speedj(qd, a, t)` with `t = 1/rate`.
//!
//! `speedj(qd, a, t)` returns after `t` seconds, so with `t` = one cycle
//! it paces the loop at the stream rate (as the UR client library's
//! `speedThread` does with `get_steptime()`), and each call commands the
//! velocity for one cycle only: when the loop stops renewing it the arm
//! stops (`stopj` on every exit path). With the RTDE watchdog this gives
//! two independent deadmen on the robot side (see
//! `docs/protocols.md` §5.3).
//!
//! The loop uses a flag instead of `break` and consumes time in every
//! iteration that does not end it (URScript aborts a loop that does not).
//!
//! # Marker and parameter line
//!
//! The text starts with [`MARKER`] and carries its parameters on the
//! second line, `# tfa-params rate=500 offset=24 watchdog_hz=10
//! accel=4.0 stall=3` ([`PARAMS_PREFIX`]): the simulator cannot run
//! URScript, recognises the program by the marker and emulates it from
//! these values ([`ScriptConfig::from_script`] parses them back).

use std::fmt::Write as _;
use std::io::{ErrorKind, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use super::dashboard::nonzero;
use super::error::{Result, Service, UrError};

/// First line of the control program.
pub const MARKER: &str = "# tfa control program v1";
/// Start of the second line, followed by `key=value` pairs.
pub const PARAMS_PREFIX: &str = "# tfa-params ";
/// Sequence number that tells the script to stop.
pub const SEQ_STOP: i32 = -1;
/// Output register value after a STOP.
pub const ECHO_STOPPED: i32 = -1;
/// Output register value after the script stopped on a stalled sequence.
pub const ECHO_STALLED: i32 = -2;
/// TCP port of the UR real-time interface the script is sent to.
pub const SCRIPT_PORT: u16 = 30003;
/// Highest RTDE register number (registers 0..=47 exist).
pub const MAX_REGISTER: u8 = 47;
/// How long [`upload_script`] keeps the socket open after sending, so that
/// closing it does not reset the connection before the controller has
/// read the program (bounded by the upload timeout).
pub const UPLOAD_LINGER: Duration = Duration::from_millis(200);

/// Parameters of the control program.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScriptConfig {
    /// Loop rate in Hz: the RTDE output frequency (125 CB3, 500 e-series).
    pub rate_hz: u32,
    /// First register used (24 = external-client range); the program uses
    /// int `offset`, doubles `offset..=offset+6`.
    pub register_offset: u8,
    /// Minimum write frequency of the sequence register before the RTDE
    /// watchdog stops the program, in Hz.
    pub watchdog_hz: f64,
    /// Deceleration of `stopj` in rad/s² (the `speedj` acceleration comes
    /// from its register every cycle).
    pub acceleration: f64,
    /// Cycles with an unchanged sequence number before the script stops.
    pub stall_cycles: u32,
}

impl Default for ScriptConfig {
    fn default() -> Self {
        ScriptConfig {
            rate_hz: 500,
            register_offset: 24,
            watchdog_hz: 10.0,
            acceleration: 4.0,
            stall_cycles: 3,
        }
    }
}

fn invalid(what: String) -> UrError {
    UrError::InvalidConfig { what }
}

/// `x` as URScript / parameter text: Rust's shortest round-trip decimal
/// (never an exponent), with `.0` for whole numbers.
pub fn float_text(x: f64) -> String {
    let s = format!("{x}");
    if s.contains('.') { s } else { s + ".0" }
}

impl ScriptConfig {
    /// Defaults with this loop rate.
    pub fn for_rate(rate_hz: u32) -> Self {
        ScriptConfig {
            rate_hz,
            ..ScriptConfig::default()
        }
    }

    /// Checks the ranges: rate 1..=500 Hz; offset such that doubles
    /// `offset..=offset+6` exist (`offset <= 41`); watchdog frequency
    /// finite, > 0 and <= rate; acceleration finite and > 0; stall >= 1.
    pub fn validate(&self) -> Result<()> {
        if self.rate_hz == 0 || self.rate_hz > 500 {
            return Err(invalid(format!(
                "script rate {} Hz is outside 1..=500",
                self.rate_hz
            )));
        }
        if self.register_offset > MAX_REGISTER - 6 {
            return Err(invalid(format!(
                "register offset {} leaves no room for input_double_register_{}..{} (max {MAX_REGISTER})",
                self.register_offset,
                self.register_offset,
                u16::from(self.register_offset) + 6
            )));
        }
        if !(self.watchdog_hz.is_finite()
            && self.watchdog_hz > 0.0
            && self.watchdog_hz <= f64::from(self.rate_hz))
        {
            return Err(invalid(format!(
                "watchdog frequency {} Hz must be > 0 and <= the rate {} Hz",
                self.watchdog_hz, self.rate_hz
            )));
        }
        if !(self.acceleration.is_finite() && self.acceleration > 0.0) {
            return Err(invalid(format!(
                "acceleration {} rad/s^2 must be finite and > 0",
                self.acceleration
            )));
        }
        if self.stall_cycles == 0 {
            return Err(invalid("stall cycles must be at least 1".to_owned()));
        }
        Ok(())
    }

    /// The parameter line (without newline), e.g.
    /// `# tfa-params rate=500 offset=24 watchdog_hz=10 accel=4.0 stall=3`.
    pub fn params_line(&self) -> String {
        format!(
            "{PARAMS_PREFIX}rate={} offset={} watchdog_hz={} accel={} stall={}",
            self.rate_hz,
            self.register_offset,
            self.watchdog_hz,
            float_text(self.acceleration),
            self.stall_cycles
        )
    }

    /// Reads the parameters back from a control program: the first line
    /// must be [`MARKER`], the second the parameter line with all five
    /// keys (any order; unknown keys are ignored). The result is
    /// validated.
    pub fn from_script(text: &str) -> Result<Self> {
        let mut lines = text.lines();
        if lines.next().map(str::trim_end) != Some(MARKER) {
            return Err(invalid(format!("script does not start with {MARKER:?}")));
        }
        let params = lines
            .next()
            .and_then(|l| l.trim_end().strip_prefix(PARAMS_PREFIX))
            .ok_or_else(|| invalid(format!("second line does not start with {PARAMS_PREFIX:?}")))?;
        let mut rate = None;
        let mut offset = None;
        let mut watchdog = None;
        let mut accel = None;
        let mut stall = None;
        for pair in params.split_whitespace() {
            let (key, value) = pair
                .split_once('=')
                .ok_or_else(|| invalid(format!("parameter {pair:?} is not key=value")))?;
            let bad = || invalid(format!("parameter {key} has an invalid value {value:?}"));
            match key {
                "rate" => rate = Some(value.parse::<u32>().map_err(|_| bad())?),
                "offset" => offset = Some(value.parse::<u8>().map_err(|_| bad())?),
                "watchdog_hz" => watchdog = Some(value.parse::<f64>().map_err(|_| bad())?),
                "accel" => accel = Some(value.parse::<f64>().map_err(|_| bad())?),
                "stall" => stall = Some(value.parse::<u32>().map_err(|_| bad())?),
                _ => {}
            }
        }
        let missing = |k: &str| invalid(format!("parameter line lacks {k}="));
        let cfg = ScriptConfig {
            rate_hz: rate.ok_or_else(|| missing("rate"))?,
            register_offset: offset.ok_or_else(|| missing("offset"))?,
            watchdog_hz: watchdog.ok_or_else(|| missing("watchdog_hz"))?,
            acceleration: accel.ok_or_else(|| missing("accel"))?,
            stall_cycles: stall.ok_or_else(|| missing("stall"))?,
        };
        cfg.validate()?;
        Ok(cfg)
    }
}

/// The tool's payload as the controller is told it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Payload {
    /// Mass beyond the flange, kg.
    pub mass: f64,
    /// Centre of gravity in the flange (tool0) frame, m.
    pub cog: [f64; 3],
}

/// How the program sets the payload: `set_target_payload(m, cog)`
/// (PolyScope 5.10 and later; `set_payload` is deprecated there) or
/// `set_payload(m, cog)` (CB3 and older e-series).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PayloadCall {
    /// `set_target_payload(m, cog)`.
    #[default]
    SetTargetPayload,
    /// `set_payload(m, cog)`.
    SetPayload,
}

impl PayloadCall {
    /// The call a controller of this version knows.
    pub fn for_version(v: &crate::proto::rtde::ControllerVersion) -> Self {
        if v.major > 5 || (v.major == 5 && v.minor >= 10) {
            PayloadCall::SetTargetPayload
        } else {
            PayloadCall::SetPayload
        }
    }
}

/// Largest payload mass accepted, kg (the UR30's rated payload).
pub const MAX_PAYLOAD_KG: f64 = 35.0;
/// Largest centre-of-gravity or TCP offset from the flange accepted, m.
pub const MAX_TOOL_OFFSET_M: f64 = 1.0;

/// What the control program sets on the controller before its loop (the
/// robot set-up): the payload (so that the robot's own safety functions
/// and its built-in F/T sensor see the real tool), the TCP, and a zeroing
/// of the built-in force/torque sensor. Each is emitted only when set.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobotSetup {
    /// `set_target_payload` / `set_payload`.
    pub payload: Option<Payload>,
    /// Which payload call.
    pub payload_call: PayloadCall,
    /// `set_tcp(p[x, y, z, rx, ry, rz])`: the TCP in the flange frame (m,
    /// rotation vector in rad).
    pub tcp: Option<[f64; 6]>,
    /// `zero_ftsensor()` (after the payload and TCP are set; the arm must
    /// be still, which it is when the program starts).
    pub zero_ftsensor: bool,
}

impl RobotSetup {
    /// Checks the ranges: mass finite in 0..=[`MAX_PAYLOAD_KG`]; centre of
    /// gravity and TCP translation finite, each at most
    /// [`MAX_TOOL_OFFSET_M`] from the flange; TCP rotation vector finite,
    /// at most 2 pi.
    pub fn validate(&self) -> Result<()> {
        if let Some(p) = &self.payload {
            if !(p.mass.is_finite() && (0.0..=MAX_PAYLOAD_KG).contains(&p.mass)) {
                return Err(invalid(format!(
                    "payload mass {} kg must be finite and in [0, {MAX_PAYLOAD_KG}]",
                    p.mass
                )));
            }
            let n = p.cog.iter().map(|c| c * c).sum::<f64>().sqrt();
            if !(n.is_finite() && n <= MAX_TOOL_OFFSET_M) {
                return Err(invalid(format!(
                    "payload centre of gravity {:?} m must be finite and within {MAX_TOOL_OFFSET_M} m of the flange",
                    p.cog
                )));
            }
        }
        if let Some(t) = &self.tcp {
            let n = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
            let r = (t[3] * t[3] + t[4] * t[4] + t[5] * t[5]).sqrt();
            if !(n.is_finite() && n <= MAX_TOOL_OFFSET_M) {
                return Err(invalid(format!(
                    "TCP translation {:?} m must be finite and within {MAX_TOOL_OFFSET_M} m of the flange",
                    [t[0], t[1], t[2]]
                )));
            }
            if !(r.is_finite() && r <= 2.0 * core::f64::consts::PI) {
                return Err(invalid(format!(
                    "TCP rotation vector {:?} rad must be finite and at most 2 pi long",
                    [t[3], t[4], t[5]]
                )));
            }
        }
        Ok(())
    }

    /// The URScript lines (two-space indented, without newlines).
    pub fn lines(&self) -> Vec<String> {
        let list = |v: &[f64]| {
            v.iter()
                .map(|x| float_text(*x))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut out = Vec::new();
        if let Some(t) = &self.tcp {
            out.push(format!("  set_tcp(p[{}])", list(t)));
        }
        if let Some(p) = &self.payload {
            let call = match self.payload_call {
                PayloadCall::SetTargetPayload => "set_target_payload",
                PayloadCall::SetPayload => "set_payload",
            };
            out.push(format!(
                "  {call}({}, [{}])",
                float_text(p.mass),
                list(&p.cog)
            ));
        }
        if self.zero_ftsensor {
            out.push("  zero_ftsensor()".to_owned());
        }
        out
    }
}

/// The control program for `cfg` (see the module docs for its semantics)
/// without robot set-up. Fails when `cfg` is out of range
/// ([`ScriptConfig::validate`]).
pub fn control_script(cfg: &ScriptConfig) -> Result<String> {
    control_script_with(cfg, &RobotSetup::default())
}

/// The control program for `cfg`, setting up the robot as `setup` says
/// before the RTDE watchdog and the loop. Fails when either is out of
/// range.
pub fn control_script_with(cfg: &ScriptConfig, setup: &RobotSetup) -> Result<String> {
    cfg.validate()?;
    setup.validate()?;
    let o = u16::from(cfg.register_offset);
    let a = float_text(cfg.acceleration);
    let t = float_text(1.0 / f64::from(cfg.rate_hz));
    let mut qd = String::new();
    for j in 0..6 {
        if j > 0 {
            qd.push_str(", ");
        }
        let _ = write!(qd, "read_input_float_register({})", o + j);
    }
    let mut s = String::with_capacity(2048);
    let mut line = |text: &str| {
        s.push_str(text);
        s.push('\n');
    };
    line(MARKER);
    line(&cfg.params_line());
    line(&format!(
        "# in: input_int_register_{o} = sequence (-1 = STOP), input_double_register_{o}..{} = qd (rad/s), input_double_register_{} = a (rad/s^2)",
        o + 5,
        o + 6
    ));
    line(&format!(
        "# out: output_int_register_{o} = last sequence acted on (-1 after STOP, -2 when stalled)"
    ));
    line("def tfa_control():");
    for l in setup.lines() {
        line(&l);
    }
    line(&format!(
        "  rtde_set_watchdog(\"input_int_register_{o}\", {}, \"stop\")",
        cfg.watchdog_hz
    ));
    line("  textmsg(\"tfa control program v1: started\")");
    line(&format!("  last_seq = read_input_integer_register({o})"));
    line("  unchanged = 0");
    line("  active = True");
    line("  while active:");
    line(&format!("    seq = read_input_integer_register({o})"));
    line("    if seq == last_seq:");
    line("      unchanged = unchanged + 1");
    line("    else:");
    line("      unchanged = 0");
    line("    end");
    line("    last_seq = seq");
    line("    if seq == -1:");
    line(&format!("      write_output_integer_register({o}, -1)"));
    line("      active = False");
    line(&format!("    elif unchanged >= {}:", cfg.stall_cycles));
    line(&format!("      write_output_integer_register({o}, -2)"));
    line("      textmsg(\"tfa control program v1: sequence number stalled\")");
    line("      active = False");
    line("    else:");
    line(&format!("      write_output_integer_register({o}, seq)"));
    line(&format!(
        "      speedj([{qd}], read_input_float_register({}), {t})",
        o + 6
    ));
    line("    end");
    line("  end");
    line(&format!("  stopj({a})"));
    line("  textmsg(\"tfa control program v1: stopped\")");
    line("end");
    Ok(s)
}

/// Sends `text` to `addr` (the real-time interface, port
/// [`SCRIPT_PORT`], on a robot) and closes the connection: connect with
/// `timeout`, write (with a trailing newline), half-close, then read and
/// discard what the controller sends until it closes or for at most
/// [`UPLOAD_LINGER`] (bounded by `timeout`), so that closing does not
/// reset the connection before the program was read.
pub fn upload_script(addr: SocketAddr, text: &str, timeout: Duration) -> Result<()> {
    let timeout = nonzero(timeout);
    let mut stream =
        TcpStream::connect_timeout(&addr, timeout).map_err(|source| UrError::Connect {
            service: Service::Script,
            addr,
            source,
        })?;
    let io =
        |what: &'static str| move |e| UrError::from_io(Service::Script, addr, what, timeout, e);
    stream
        .set_write_timeout(Some(timeout))
        .map_err(io("configuring the socket"))?;
    stream
        .write_all(text.as_bytes())
        .map_err(io("sending the control script"))?;
    if !text.ends_with('\n') {
        stream
            .write_all(b"\n")
            .map_err(io("sending the control script"))?;
    }
    stream.flush().map_err(io("sending the control script"))?;
    stream
        .shutdown(Shutdown::Write)
        .map_err(io("closing the script connection"))?;
    let linger = UPLOAD_LINGER.min(timeout);
    let started = Instant::now();
    let mut sink = [0u8; 2048];
    loop {
        let remaining = linger.saturating_sub(started.elapsed());
        if remaining.is_zero() {
            break;
        }
        if stream.set_read_timeout(Some(remaining)).is_err() {
            break;
        }
        match stream.read(&mut sink) {
            Ok(0) => break,
            Ok(_) => {}
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(_) => break,
        }
    }
    let _ = stream.shutdown(Shutdown::Both);
    Ok(())
}
