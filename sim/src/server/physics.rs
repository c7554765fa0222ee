//! The physics thread: one controller tick per period, paced in real time
//! against absolute deadlines (`start + k * period`, so there is no drift;
//! more than two periods late, the schedule is re-based and the late ticks
//! are not made up: a real controller never runs ticks in a burst, and a
//! burst would starve the program of the client's commands).
//!
//! Tick `k` (timestamp `k / rate`): read the cell (contact, sensor, lasers)
//! at the current robot state; act on faults and dashboard requests; run
//! one cycle of the current program; step the motion generator; publish
//! the sample of this tick (state at `k / rate`, the command decided in
//! it, the analog and digital inputs) and wake the RTDE streams; command
//! the robot model and advance it by `1 / rate`.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use nalgebra::Isometry3;

use crate::plant::world::World;
use tfa_runtime::proto::dashboard::RobotMode;
use tfa_runtime::proto::rtde::{MessageLevel, RuntimeState};

use super::CellSnapshot;
use super::cell_log::{LogRow, LogSink};
use super::program::{StepCtx, StepOutcome};
use super::shared::{DOF, Hub, Outputs, Safety, lock};

/// Ticks of lateness after which the schedule is re-based.
const MAX_LATE_TICKS: u64 = 2;
/// POWER_ON lasts this long before IDLE, s.
const POWER_ON_TIME: f64 = 0.1;

fn six(v: &[f64]) -> [f64; DOF] {
    let mut out = [0.0; DOF];
    for (o, x) in out.iter_mut().zip(v) {
        *o = *x;
    }
    out
}

fn pose6(p: &Isometry3<f64>) -> [f64; 6] {
    let t = p.translation.vector;
    let r = p.rotation.scaled_axis();
    [t.x, t.y, t.z, r.x, r.y, r.z]
}

/// State of the physics loop between ticks.
pub(crate) struct Physics {
    hub: Arc<Hub>,
    world: World,
    log: Option<LogSink>,
    start: Instant,
    prev_pose: Isometry3<f64>,
    prev_reference: [f64; DOF],
    target_q: [f64; DOF],
    frozen: Option<Arc<Outputs>>,
    seen_pstop: u64,
    seen_drop: u64,
}

impl Physics {
    /// A loop over `world` (its robot at the start configuration).
    pub(crate) fn new(hub: Arc<Hub>, world: World, log: Option<LogSink>, start: Instant) -> Self {
        let prev_pose = world.robot.tool_pose();
        let target_q = six(world.robot.q());
        let seen_drop = hub.faults.drop_link_requests();
        Physics {
            hub,
            world,
            log,
            start,
            prev_pose,
            prev_reference: [0.0; DOF],
            target_q,
            frozen: None,
            seen_pstop: 0,
            seen_drop,
        }
    }

    /// Runs ticks until shutdown.
    pub(crate) fn run(mut self) {
        // A real controller ticks on a real-time kernel: ask for SCHED_FIFO
        // (below the priority tfa-run asks for), quietly, as far as allowed.
        let _ = tfa_runtime::rt::setup::apply_rt(&tfa_runtime::rt::setup::RtSettings {
            priority: Some(70),
            cpu: None,
            lock_memory: false,
            prefault_stack_bytes: 0,
        });
        let rate = self.hub.settings.rate_hz;
        let period = Duration::from_secs(1) / rate.max(1);
        let period_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX);
        let mut base = self.start;
        let mut base_tick = 0u64;
        let mut tick = 0u64;
        while !self.hub.stopping() {
            self.tick(tick);
            tick += 1;
            let ahead = (tick - base_tick).saturating_mul(period_ns);
            let deadline = base + Duration::from_nanos(ahead);
            let now = Instant::now();
            if deadline > now {
                std::thread::sleep(deadline - now);
            } else if now.duration_since(deadline) > period * MAX_LATE_TICKS as u32 {
                base = now;
                base_tick = tick;
                self.hub.event(format!(
                    "physics thread more than {MAX_LATE_TICKS} periods late: schedule re-based"
                ));
            }
        }
        if let Some(log) = &self.log
            && log.dropped() > 0
        {
            self.hub.event(format!(
                "log: {} rows dropped (writer too slow)",
                log.dropped()
            ));
        }
    }

    fn tick(&mut self, tick: u64) {
        let hub = Arc::clone(&self.hub);
        let settings = &hub.settings;
        let rate = f64::from(settings.rate_hz);
        let dt = 1.0 / rate;
        let timestamp = tick as f64 / rate;

        // Sample the cell at the current state.
        let reading = self.world.read();
        let laser = self.world.read_laser(dt);
        let laser2 = self.world.read_laser2(dt);
        let q = six(self.world.robot.q());
        let qd = six(self.world.robot.qd());
        let pose = self.world.robot.tool_pose();
        let lin = (pose.translation.vector - self.prev_pose.translation.vector) / dt;
        let ang = (pose.rotation * self.prev_pose.rotation.inverse()).scaled_axis() / dt;
        self.prev_pose = pose;
        let f_world = [reading.f_world.x, reading.f_world.y, reading.f_world.z];
        *lock(&hub.sensor) = (reading.f_sensor, [0.0; 3]);

        let mut notes: Vec<(Option<MessageLevel>, String)> = Vec::new();
        let mut drop_links = false;
        let mut c = lock(&hub.controller);
        c.tick = tick;

        // Faults.
        let requests = hub.faults.protective_stop_requests();
        if requests != self.seen_pstop {
            self.seen_pstop = requests;
            if c.protective_stop("protective stop (fault injection)".into()) {
                notes.push((None, "protective stop (fault injection)".into()));
            }
        }
        let estop = hub.faults.emergency_stop();
        if estop && c.safety != Safety::EmergencyStop {
            c.power_off();
            c.safety = Safety::EmergencyStop;
            notes.push((None, "emergency stop pressed: robot powered off".into()));
        } else if !estop && c.safety == Safety::EmergencyStop {
            c.safety = Safety::Normal;
            notes.push((
                None,
                "emergency stop released (robot stays POWER_OFF)".into(),
            ));
        }
        let drops = hub.faults.drop_link_requests();
        if drops != self.seen_drop {
            self.seen_drop = drops;
            drop_links = true;
        }

        // Dashboard requests and timers.
        if c.release_requested {
            c.release_requested = false;
            self.world.robot.reset_protective_stop();
        }
        if let Some(ps) = self.world.robot.protective_stop() {
            let text = ps.to_string();
            if c.protective_stop(text.clone()) {
                notes.push((None, text));
            }
        }
        if c.robot_mode == RobotMode::PowerOn && c.idle_at.is_some_and(|t| tick >= t) {
            c.robot_mode = RobotMode::Idle;
            c.idle_at = None;
        }
        if c.robot_mode == RobotMode::PowerOn && c.idle_at.is_none() {
            c.idle_at = Some(tick + (POWER_ON_TIME * rate).round() as u64);
        }

        // Program.
        if c.program.is_some() && c.runtime == RuntimeState::Playing {
            if c.can_move() {
                let outcome = {
                    let c = &mut *c;
                    match c.program.as_mut() {
                        Some(program) => program.step(&mut StepCtx {
                            regs: &mut c.regs,
                            motion: &mut c.motion,
                            tick,
                            rate,
                            accel_limit: settings.accel_limit,
                        }),
                        None => StepOutcome::Continue,
                    }
                };
                if let StepOutcome::Exit { level, text } = outcome {
                    c.stop_program(settings.accel_limit);
                    notes.push((level, text));
                }
            } else {
                c.stop_program(settings.accel_limit);
            }
        }

        // Motion (the speed slider scales what the arm executes).
        let mut cmd = c.motion.step(tick, dt);
        let speed_scaling = hub.faults.speed_scaling();
        if speed_scaling < 1.0 {
            for v in &mut cmd {
                *v *= speed_scaling;
            }
        }
        if !c.can_move() {
            c.motion.halt();
            cmd = [0.0; DOF];
        }
        let mut target_qdd = [0.0; DOF];
        for ((a, r), p) in target_qdd.iter_mut().zip(&cmd).zip(&self.prev_reference) {
            *a = (r - p) / dt;
        }
        self.prev_reference = cmd;
        if cmd.iter().all(|v| *v == 0.0) {
            self.target_q = q;
        }
        let target_q = self.target_q;
        for (t, v) in self.target_q.iter_mut().zip(&cmd) {
            *t += v * dt;
        }

        // Publish. The laser is wired to standard analog input 0 (voltage
        // domain: bit 0 of analog_io_types), the second laser to input 1
        // (bit 1).
        let io = &settings.io;
        let mut standard_analog_in = io.standard_analog_inputs;
        let mut analog_io_types = io.analog_io_types;
        if let Some(l) = &laser {
            standard_analog_in[0] = l.voltage;
            analog_io_types |= 1;
        }
        if let Some(l) = &laser2 {
            standard_analog_in[1] = l.voltage;
            analog_io_types |= 2;
        }
        // actual_TCP_force: the contact, plus the weight the payload model
        // misses when the tool's true mass is known and differs from the
        // payload set, minus the offset of the last zero_ftsensor().
        let set_mass = c.setup.payload.map_or(0.0, |p| p.mass);
        let missing = settings.true_payload.map_or(0.0, |m| {
            (m - set_mass) * tfa_runtime::deploy::STANDARD_GRAVITY
        });
        let measured = [f_world[0], f_world[1], f_world[2] - missing];
        if c.zero_pending {
            c.zero_pending = false;
            c.ft_offset = measured;
        }
        let tcp_force = [
            measured[0] - c.ft_offset[0],
            measured[1] - c.ft_offset[1],
            measured[2] - c.ft_offset[2],
        ];
        let safety_mode = c.safety.mode();
        let joint_mode = c.joint_mode();
        let outputs = Outputs {
            timestamp,
            actual_q: hub.faults.published_q(timestamp, q),
            actual_qd: qd,
            target_q,
            target_qd: cmd,
            target_qdd,
            tcp_pose: pose6(&pose),
            tcp_speed: [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z],
            tcp_force: [tcp_force[0], tcp_force[1], tcp_force[2], 0.0, 0.0, 0.0],
            ft_raw: [
                reading.f_sensor[0],
                reading.f_sensor[1],
                reading.f_sensor[2],
                0.0,
                0.0,
                0.0,
            ],
            robot_mode: c.robot_mode.code(),
            safety_mode: safety_mode.code(),
            safety_status_bits: c.safety.bits(),
            robot_status_bits: c.robot_status_bits(),
            runtime_state: c.runtime.code(),
            speed_scaling,
            target_speed_fraction: speed_scaling,
            joint_mode: [joint_mode; DOF],
            out_int: c.regs.out_int,
            out_double: c.regs.out_double,
            out_bits: c.regs.out_bits,
            standard_analog_in,
            tool_analog_in: io.tool_analog_inputs,
            analog_io_types,
            tool_analog_input_types: io.tool_analog_input_types,
            digital_input_bits: hub.digital_inputs.load(Ordering::Relaxed),
        };
        c.snapshot = CellSnapshot {
            tick,
            timestamp,
            q,
            qd,
            qd_command: cmd,
            force: f_world,
            sensor_force: reading.f_sensor,
            runtime_state: c.runtime,
            safety_mode,
            safety_status_bits: c.safety.bits(),
            robot_mode: c.robot_mode,
            program: c.program_kind(),
            laser,
            laser2,
            setup: c.setup,
            tool0_pose: pose6(&pose),
        };
        let runtime_code = c.runtime.code();
        drop(c);

        // Texts first, so that they reach the clients before the sample
        // that shows their effect.
        for (level, text) in notes {
            hub.events.push(timestamp, text.clone());
            if let Some(level) = level {
                hub.bus.message(level, text);
            }
        }
        let sample = if hub.faults.stall_timestamp() {
            Arc::clone(self.frozen.get_or_insert_with(|| Arc::new(outputs)))
        } else {
            self.frozen = None;
            Arc::new(outputs)
        };
        hub.bus.publish(tick, sample);
        if drop_links {
            let n = hub.net.drop_all();
            hub.events
                .push(timestamp, format!("drop link: closed {n} connections"));
        }

        // Advance the robot.
        if let Err(e) = self.world.robot.command(&cmd) {
            hub.events
                .push(timestamp, format!("robot model rejected the command: {e}"));
        }
        self.world.robot.advance(dt);

        if let Some(log) = &mut self.log {
            log.push(LogRow {
                t: self.start.elapsed().as_secs_f64(),
                timestamp,
                q,
                qd,
                cmd,
                force: f_world,
                runtime_state: runtime_code,
                safety_mode: safety_mode.code(),
                fault_marks: hub.faults.marks(),
            });
        }
    }
}
