//! Test firmware for an emulated Cortex-M4F (QEMU `mps2-an386`): runs the
//! generated contour controller (`tfa_generated::contour_scenario2`) and
//! the Panda controller (`panda_reach`, emitted by `build.rs`) on 100 states
//! each, compares every output bit for bit with what the host computed for
//! the same states (`build.rs`), and times each tick with SysTick.
//!
//! Prints one line per controller over semihosting and exits QEMU with
//! success only if every output of every state matched. Under
//! `-icount shift=0` QEMU's virtual clock advances 1 ns per instruction and
//! SysTick counts the 25 MHz core clock of that virtual time: one count per
//! 40 instructions ([`INSTRUCTIONS_PER_COUNT`], checked at start-up against
//! a delay loop of known length).
#![no_std]
#![no_main]

mod case;

use case::{Case, Host};
use core::fmt::Write as _;
use core::hint::black_box;
use core::sync::atomic::{AtomicBool, AtomicUsize, Ordering, compiler_fence};
use cortex_m::peripheral::{SYST, syst::SystClkSource};
use cortex_m_rt::{ExceptionFrame, entry, exception};
use cortex_m_semihosting::{debug, hprintln};
use panic_semihosting as _;
use tfa_runtime::controller::Controller;

/// The Panda controller, emitted by `build.rs` from
/// `examples/panda-app/tasks/panda_reach.tfa`.
#[allow(missing_docs, dead_code, clippy::all)]
mod panda_reach {
    tfa_runtime::include_task!("panda_reach");
}

/// The states and the host's outputs (`build.rs`).
mod vectors {
    use crate::case::{Case, Host, State};
    include!(concat!(env!("OUT_DIR"), "/vectors.rs"));
}

/// Instructions per SysTick count: the mps2 core clock is 25 MHz, and
/// `-icount shift=0` makes one instruction 1 ns of virtual time.
const INSTRUCTIONS_PER_COUNT: u32 = 40;

/// SysTick's reload: the full 24 bits (a tick must take fewer counts).
const RELOAD: u32 = 0x00ff_ffff;

/// Most mismatching values printed per controller.
const MAX_REPORTED: usize = 12;

#[entry]
fn main() -> ! {
    let Some(peripherals) = cortex_m::Peripherals::take() else {
        hprintln!("error: the core peripherals were already taken");
        exit(false);
    };
    let mut syst = peripherals.SYST;
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(RELOAD);
    syst.clear_current();
    syst.enable_counter();

    let clock_ok = check_clock();
    hprintln!("contour states: {}", vectors::CONTOUR_ORIGIN);
    hprintln!("panda states: {}", vectors::PANDA_ORIGIN);
    hprintln!("contour_scenario2 operations per tick (generator): {}", vectors::OPS[0]);
    hprintln!("panda_reach operations per tick (generator): {}", vectors::OPS[1]);
    let tables = [
        &vectors::CONTOUR[..],
        &vectors::CONTOUR_INVALID,
        &vectors::PANDA,
        &vectors::PANDA_INVALID,
    ];
    let data: usize = tables
        .iter()
        .flat_map(|t| t.iter())
        .map(Case::bytes)
        .sum::<usize>()
        + vectors::S.iter().map(|s| s.len()).sum::<usize>();
    hprintln!(
        "flash taken by the states and the host's outputs: {} bytes",
        data
    );
    let contour = run::<tfa_generated::contour_scenario2::Controller>(
        "contour_scenario2",
        &vectors::CONTOUR,
        &vectors::CONTOUR_INVALID,
    );
    let panda =
        run::<panda_reach::Controller>("panda_reach", &vectors::PANDA, &vectors::PANDA_INVALID);
    // Stack: a second pass with the SysTick interrupt on (after the timed
    // one, which it would disturb).
    syst.set_reload(SAMPLE_PERIOD);
    syst.clear_current();
    syst.enable_interrupt();
    let contour_stack =
        stack_use::<tfa_generated::contour_scenario2::Controller>(&vectors::CONTOUR);
    let panda_stack = stack_use::<panda_reach::Controller>(&vectors::PANDA);
    syst.disable_interrupt();
    hprintln!(
        "stack of a tick (the controller held elsewhere), sampled every {} instructions: \
         contour_scenario2 {} bytes, panda_reach {} bytes",
        SAMPLE_PERIOD * INSTRUCTIONS_PER_COUNT,
        contour_stack,
        panda_stack
    );
    let ok = clock_ok && contour && panda;
    hprintln!("embedded: {}", if ok { "OK" } else { "FAILED" });
    exit(ok)
}

/// Ends the run: QEMU exits with success or failure (the semihosting call
/// does not return there).
fn exit(ok: bool) -> ! {
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::wfi();
    }
}

/// SysTick counts between two readings (it counts down and wraps at
/// [`RELOAD`]).
fn elapsed(start: u32, end: u32) -> u32 {
    start.wrapping_sub(end) & RELOAD
}

/// Times `cortex_m::asm::delay(n)` for two lengths: in cortex-m 0.7.10 it
/// is `n + 1` iterations of `subs` + `bne`, `2 n + 2` instructions, so the
/// difference in counts times [`INSTRUCTIONS_PER_COUNT`] must be twice the
/// difference in `n`, within two counts.
fn check_clock() -> bool {
    let time = |n: u32| {
        let t0 = SYST::get_current();
        compiler_fence(Ordering::SeqCst);
        cortex_m::asm::delay(n);
        compiler_fence(Ordering::SeqCst);
        elapsed(t0, SYST::get_current())
    };
    let (short, long) = (100_000, 1_100_000);
    let (a, b) = (time(short), time(long));
    let measured = b.saturating_sub(a) * INSTRUCTIONS_PER_COUNT;
    let expected = 2 * (long - short);
    let ok = measured.abs_diff(expected) <= 2 * INSTRUCTIONS_PER_COUNT;
    hprintln!(
        "clock check: delay({short}) {a} counts, delay({long}) {b} counts: {measured} instructions \
         for {expected} ({})",
        if ok {
            "ok"
        } else {
            "MISMATCH: SysTick does not count 40 instructions"
        }
    );
    ok
}

/// SysTick counts between two stack samples.
const SAMPLE_PERIOD: u32 = 25;

/// The lowest stack address the SysTick handler saw while [`SAMPLING`].
static LOWEST_SP: AtomicUsize = AtomicUsize::new(usize::MAX);

/// Whether a tick is running (only its stack is sampled).
static SAMPLING: AtomicBool = AtomicBool::new(false);

/// Samples the stack pointer: the address of a local here, below the
/// interrupted frame and the exception frame (so an overestimate by the
/// handler's own few dozen bytes; a deeper point between samples is missed).
#[exception]
fn SysTick() {
    let marker = 0u8;
    let sp = black_box(&marker) as *const u8 as usize;
    if SAMPLING.load(Ordering::Relaxed) {
        LOWEST_SP.fetch_min(sp, Ordering::Relaxed);
    }
}

/// The address of a local in a frame of its own: the caller's stack
/// pointer, to a few bytes.
#[inline(never)]
fn stack_pointer() -> usize {
    let marker = 0u8;
    black_box(&marker) as *const u8 as usize
}

/// How far below this function's frame the stack went while the ticks of
/// `cases` ran (on fresh controllers held in this frame), as [`SysTick`]
/// sampled it: what [`tick`], `step` and the solver need.
#[inline(never)]
fn stack_use<C: Controller + Default>(cases: &[Case<'_>]) -> usize {
    let top = stack_pointer();
    LOWEST_SP.store(usize::MAX, Ordering::Relaxed);
    for case in cases {
        if let Ok((mut c, inputs)) = case::prepare::<C>(&case.state) {
            SAMPLING.store(true, Ordering::SeqCst);
            let _ = black_box(tick(&mut c, black_box(&inputs)));
            SAMPLING.store(false, Ordering::SeqCst);
        }
    }
    top.saturating_sub(LOWEST_SP.load(Ordering::Relaxed))
}

/// One tick on a fresh controller, kept out of line so that the timer
/// readings around it bracket exactly the call.
#[inline(never)]
fn tick<C: Controller>(c: &mut C, inputs: &C::Inputs) -> Result<C::Outputs, tfa_runtime::Error> {
    c.step(inputs)
}

/// Runs every case on a fresh controller, compares with the host and
/// prints the summary line; true if every output of every case matched.
/// The ticks of `cases` are timed; `invalid` are states both sides must
/// refuse alike.
fn run<C: Controller + Default>(name: &str, cases: &[Case<'_>], invalid: &[Case<'_>]) -> bool {
    let mut counts = [0u32; 128];
    let mut timed = 0;
    let (mut equal, mut relaxed, mut refused, mut reported) = (0, 0, 0, 0);
    for (k, case) in cases.iter().chain(invalid).enumerate() {
        let (mut c, inputs) = match case::prepare::<C>(&case.state) {
            Ok(p) => p,
            Err(e) => {
                hprintln!(
                    "  {name} case {k}: the controller refuses the state: {:?}",
                    e
                );
                continue;
            }
        };
        let t0 = SYST::get_current();
        compiler_fence(Ordering::SeqCst);
        let r = black_box(tick(&mut c, black_box(&inputs)));
        compiler_fence(Ordering::SeqCst);
        let t1 = SYST::get_current();
        let label = Label {
            name,
            k,
            timed: cases.len(),
        };
        let same = compare::<C>(&label, &case.host, &r, &mut reported) == 0;
        if k < cases.len() {
            if let Some(slot) = counts.get_mut(timed) {
                *slot = elapsed(t0, t1);
                timed += 1;
            }
            equal += usize::from(same);
            relaxed += usize::from(
                r.as_ref()
                    .is_ok_and(|o| C::output_slots(o).relaxed_task_rows.iter().any(|&f| f)),
            );
        } else {
            refused += usize::from(same && r.is_err());
        }
    }
    let counts = &mut counts[..timed];
    counts.sort_unstable();
    let instructions = |c: Option<&u32>| c.map_or(0, |c| c * INSTRUCTIONS_PER_COUNT);
    hprintln!(
        "{name}: {equal}/{} states bitwise equal ({relaxed} relaxed), {refused}/{} invalid states \
         refused alike; instructions per tick median {}, min {}, max {}; controller {} bytes, \
         outputs {} bytes",
        cases.len(),
        invalid.len(),
        instructions(counts.get(counts.len() / 2)),
        instructions(counts.first()),
        instructions(counts.last()),
        core::mem::size_of::<C>(),
        core::mem::size_of::<C::Outputs>(),
    );
    !cases.is_empty() && equal == cases.len() && refused == invalid.len()
}

/// Which case: `state k` of the timed ones, `invalid state k` after them.
struct Label<'a> {
    name: &'a str,
    k: usize,
    timed: usize,
}

impl core::fmt::Display for Label<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.k.checked_sub(self.timed) {
            None => write!(f, "{} state {}", self.name, self.k),
            Some(k) => write!(f, "{} invalid state {k}", self.name),
        }
    }
}

/// Counts the outputs of `r` that differ from the host's (f64s bit for
/// bit; flags, status and errors exactly) and prints the first few.
fn compare<C: Controller>(
    label: &Label<'_>,
    host: &Host<'_>,
    r: &Result<C::Outputs, tfa_runtime::Error>,
    reported: &mut usize,
) -> usize {
    let mut diffs = 0;
    let mut report = |what: &dyn core::fmt::Display| {
        if *reported < MAX_REPORTED {
            hprintln!("  {label}: {what}");
        }
        *reported += 1;
        diffs += 1;
    };
    match (host, r) {
        (
            Host::Ok {
                f64s,
                flags,
                status,
            },
            Ok(o),
        ) => {
            let o = C::output_slots(o);
            let mut host_f64s = f64s.iter().copied();
            for (group, values) in case::f64_outputs(&o) {
                for (i, &ours) in values.iter().enumerate() {
                    let host = host_f64s.next();
                    if host.map(f64::to_bits) != Some(ours.to_bits()) {
                        report(&F64Diff {
                            group,
                            i,
                            host,
                            ours,
                        });
                    }
                }
            }
            let mut host_flags = flags.iter().copied();
            for (group, values) in case::flag_outputs(&o) {
                for (i, &ours) in values.iter().enumerate() {
                    let host = host_flags.next();
                    if host != Some(ours) {
                        report(&format_args!("{group}[{i}] = {ours}, host {host:?}"));
                    }
                }
            }
            if host_f64s.next().is_some() || host_flags.next().is_some() {
                report(&"the host has more outputs");
            }
            if !debug_is(&o.status, status) {
                report(&format_args!("status {:?}, host {status}", o.status));
            }
        }
        (Host::Err(e), Err(ours)) => {
            if !debug_is(ours, e) {
                report(&format_args!("error {ours:?}, host {e}"));
            }
        }
        (Host::Ok { .. }, Err(ours)) => report(&format_args!("error {ours:?}, the host ticked")),
        (Host::Err(e), Ok(_)) => report(&format_args!("ticked, the host failed: {e}")),
    }
    diffs
}

/// One differing f64 output.
struct F64Diff {
    group: &'static str,
    i: usize,
    host: Option<f64>,
    ours: f64,
}

impl core::fmt::Display for F64Diff {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let (group, i, ours) = (self.group, self.i, self.ours);
        let Some(host) = self.host else {
            return write!(f, "{group}[{i}] = {ours:e} has no host value");
        };
        write!(
            f,
            "{group}[{i}] = {ours:e} (0x{:016x}), host {host:e} (0x{:016x}): differ by {:e}, {} ulp",
            ours.to_bits(),
            host.to_bits(),
            ours - host,
            ordered(ours) - ordered(host)
        )
    }
}

/// `x` as an integer that orders as the f64s do (`-0` and `0` alike), for
/// distances in ulp.
fn ordered(x: f64) -> i128 {
    let b = x.to_bits() as i64;
    i128::from(if b < 0 { i64::MIN - b } else { b })
}

/// Whether `{:?}` of `value` is `expected` (written into a fixed buffer;
/// a text that does not fit counts as different).
fn debug_is(value: &dyn core::fmt::Debug, expected: &str) -> bool {
    let mut buf = Buf {
        bytes: [0; 512],
        len: 0,
    };
    write!(buf, "{value:?}").is_ok() && buf.bytes.get(..buf.len) == Some(expected.as_bytes())
}

/// A fixed-size `fmt::Write` sink.
struct Buf {
    bytes: [u8; 512],
    len: usize,
}

impl core::fmt::Write for Buf {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let end = self.len + s.len();
        let dst = self.bytes.get_mut(self.len..end).ok_or(core::fmt::Error)?;
        dst.copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

/// Prints the fault and exits QEMU with failure: a fault never hangs the
/// run.
// cortex-m-rt requires this handler to be declared `unsafe fn`.
#[allow(unsafe_code)]
#[exception]
unsafe fn HardFault(frame: &ExceptionFrame) -> ! {
    hprintln!("HardFault: {:?}", frame);
    exit(false)
}

/// Any other exception or interrupt (none is enabled): print and fail.
// cortex-m-rt requires this handler to be declared `unsafe fn`.
#[allow(unsafe_code)]
#[exception]
unsafe fn DefaultHandler(irqn: i16) -> ! {
    hprintln!("unexpected exception or interrupt {}", irqn);
    exit(false)
}
