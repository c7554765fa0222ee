//! Faults of the simulated UR controller, switchable at run time from any
//! thread (atomics and one mutex; share them as `Arc<UrFaults>`).
//!
//! Each fault reproduces one failure mode of notes `shared/ROBOT_IO.md`
//! §5.7 on the wire, so that a client's reaction (SAFE-STOP) can be tested:
//!
//! | fault | kind | what the client sees |
//! |---|---|---|
//! | [`stop_streaming`](UrFaults::set_stop_streaming) | on/off | no more RTDE `U` packets on any connection; the connections stay open and still answer requests (`v`, `O`, ...) |
//! | [`stall_timestamp`](UrFaults::set_stall_timestamp) | on/off | `U` packets keep coming at their rate but carry the state frozen at the moment the fault was switched on (same `timestamp`, same `actual_q`, ...); the physics and the running program go on underneath |
//! | [`protective_stop`](UrFaults::trigger_protective_stop) | one shot | a protective stop now: the program stops, `safety_mode` = 3, `safety_status_bits` bit 2; recovery through the dashboard (`unlock protective stop`, not earlier than the unlock delay) |
//! | [`emergency_stop`](UrFaults::set_emergency_stop) | on/off | while on: `safety_mode` = 7 (ROBOT_EMERGENCY_STOP), `safety_status_bits` bits 6 and 7, program stopped, robot mode POWER_OFF; after release the robot stays POWER_OFF (`power on` + `brake release` needed) |
//! | [`drop_link`](UrFaults::trigger_drop_link) | one shot | every open TCP connection (RTDE, dashboard, script ports) is closed now; the listeners keep accepting new ones |
//! | [`in_use`](UrFaults::set_in_use) | on/off | every RTDE input setup (`I`) is answered `IN_USE` for every name (as with a fieldbus owning the registers) |
//! | [`not_found`](UrFaults::add_not_found) | name list | the listed variable names are answered `NOT_FOUND` in output and input setups |
//!
//! One-shot faults are counters: the physics thread acts on every
//! increment within one controller period.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Mutex, PoisonError};

/// The switchable faults (see the module documentation).
#[derive(Debug, Default)]
pub struct UrFaults {
    stop_streaming: AtomicBool,
    stall_timestamp: AtomicBool,
    protective_stop_requests: AtomicU64,
    emergency_stop: AtomicBool,
    drop_link_requests: AtomicU64,
    in_use: AtomicBool,
    not_found: Mutex<Vec<String>>,
    marks: AtomicU64,
}

impl UrFaults {
    /// No fault active.
    pub fn new() -> Self {
        Self::default()
    }

    /// Switches the "no more `U` packets" fault on or off.
    pub fn set_stop_streaming(&self, on: bool) {
        self.stop_streaming.store(on, Ordering::SeqCst);
    }

    /// Whether `U` streaming is suppressed.
    pub fn stop_streaming(&self) -> bool {
        self.stop_streaming.load(Ordering::SeqCst)
    }

    /// Switches the "frozen timestamp and state" fault on or off.
    pub fn set_stall_timestamp(&self, on: bool) {
        self.stall_timestamp.store(on, Ordering::SeqCst);
    }

    /// Whether the streamed state is frozen.
    pub fn stall_timestamp(&self) -> bool {
        self.stall_timestamp.load(Ordering::SeqCst)
    }

    /// Requests a protective stop (acted on at the next controller tick).
    pub fn trigger_protective_stop(&self) {
        self.protective_stop_requests.fetch_add(1, Ordering::SeqCst);
    }

    /// Number of protective stops requested so far.
    pub fn protective_stop_requests(&self) -> u64 {
        self.protective_stop_requests.load(Ordering::SeqCst)
    }

    /// Presses (`true`) or releases (`false`) the emergency stop.
    pub fn set_emergency_stop(&self, on: bool) {
        self.emergency_stop.store(on, Ordering::SeqCst);
    }

    /// Whether the emergency stop is pressed.
    pub fn emergency_stop(&self) -> bool {
        self.emergency_stop.load(Ordering::SeqCst)
    }

    /// Requests that every open TCP connection be closed (acted on at the
    /// next controller tick).
    pub fn trigger_drop_link(&self) {
        self.drop_link_requests.fetch_add(1, Ordering::SeqCst);
    }

    /// Number of link drops requested so far.
    pub fn drop_link_requests(&self) -> u64 {
        self.drop_link_requests.load(Ordering::SeqCst)
    }

    /// Switches "every input setup is `IN_USE`" on or off.
    pub fn set_in_use(&self, on: bool) {
        self.in_use.store(on, Ordering::SeqCst);
    }

    /// Whether input setups are answered `IN_USE`.
    pub fn in_use(&self) -> bool {
        self.in_use.load(Ordering::SeqCst)
    }

    /// Adds a variable name answered `NOT_FOUND` in setups.
    pub fn add_not_found(&self, name: &str) {
        let mut list = self
            .not_found
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        if !list.iter().any(|n| n == name) {
            list.push(name.to_owned());
        }
    }

    /// Replaces the list of names answered `NOT_FOUND`.
    pub fn set_not_found(&self, names: &[&str]) {
        let mut list = self
            .not_found
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        list.clear();
        list.extend(names.iter().map(|n| (*n).to_owned()));
    }

    /// Whether `name` is answered `NOT_FOUND` because of the fault.
    pub fn is_not_found(&self, name: &str) -> bool {
        self.not_found
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .iter()
            .any(|n| n == name)
    }

    /// Switches every on/off fault off and empties the `NOT_FOUND` list
    /// (one-shot faults already acted on are not undone).
    pub fn clear(&self) {
        self.set_stop_streaming(false);
        self.set_stall_timestamp(false);
        self.set_emergency_stop(false);
        self.set_in_use(false);
        self.set_not_found(&[]);
    }

    /// Counts a fault switch (of the robot or of the Net F/T box) so that
    /// the simulator's log shows when it happened (column `fault_marks`).
    pub fn mark(&self) {
        self.marks.fetch_add(1, Ordering::SeqCst);
    }

    /// Fault switches counted by [`UrFaults::mark`] so far.
    pub fn marks(&self) -> u64 {
        self.marks.load(Ordering::SeqCst)
    }

    /// Applies one scheduled fault action.
    pub fn apply(&self, fault: &UrFault) {
        match fault {
            UrFault::StopStreaming(on) => self.set_stop_streaming(*on),
            UrFault::StallTimestamp(on) => self.set_stall_timestamp(*on),
            UrFault::ProtectiveStop => self.trigger_protective_stop(),
            UrFault::EmergencyStop(on) => self.set_emergency_stop(*on),
            UrFault::DropLink => self.trigger_drop_link(),
            UrFault::InUse(on) => self.set_in_use(*on),
            UrFault::NotFound(name) => self.add_not_found(name),
        }
    }
}

/// One fault action, as scheduled by `tfa-sim --fault NAME@SECONDS`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum UrFault {
    /// `stop-streaming` (on) / `stop-streaming=off`.
    StopStreaming(bool),
    /// `stall-timestamp` (on) / `stall-timestamp=off`.
    StallTimestamp(bool),
    /// `protective-stop`.
    ProtectiveStop,
    /// `emergency-stop` (pressed) / `emergency-stop=off` (released).
    EmergencyStop(bool),
    /// `drop-link`.
    DropLink,
    /// `in-use` (on) / `in-use=off`.
    InUse(bool),
    /// `not-found=NAME`.
    NotFound(String),
}

/// `NAME=ARG` or `NAME` of a fault spec (`--fault`, without `@SECONDS`).
pub fn split_fault_spec(spec: &str) -> (&str, Option<&str>) {
    match spec.split_once('=') {
        Some((n, a)) => (n, Some(a)),
        None => (spec, None),
    }
}

/// The argument of an on/off fault: none or `on` is on, `off` is off.
pub fn parse_switch(arg: Option<&str>) -> Option<bool> {
    match arg {
        None | Some("on") => Some(true),
        Some("off") => Some(false),
        Some(_) => None,
    }
}

impl UrFault {
    /// Parses a fault name as on the command line (`stop-streaming`,
    /// `stall-timestamp`, `protective-stop`, `emergency-stop`, `drop-link`,
    /// `in-use`, `not-found=NAME`; the on/off ones also take `=on` /
    /// `=off`). `None` when the name is not a UR fault.
    pub fn parse(spec: &str) -> Option<Self> {
        let (name, arg) = split_fault_spec(spec);
        let switch = parse_switch;
        match name {
            "stop-streaming" => switch(arg).map(UrFault::StopStreaming),
            "stall-timestamp" => switch(arg).map(UrFault::StallTimestamp),
            "protective-stop" if arg.is_none() => Some(UrFault::ProtectiveStop),
            "emergency-stop" => switch(arg).map(UrFault::EmergencyStop),
            "drop-link" if arg.is_none() => Some(UrFault::DropLink),
            "in-use" => switch(arg).map(UrFault::InUse),
            "not-found" => match arg {
                Some(n) if !n.is_empty() => Some(UrFault::NotFound(n.to_owned())),
                _ => None,
            },
            _ => None,
        }
    }
}
