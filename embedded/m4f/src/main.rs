//! Test firmware for an emulated Cortex-M4F (QEMU `mps2-an386`): runs the
//! generated contour controller (`tfa_generated::contour_scenario2`), the
//! same controller computing in f32 (`contour_scenario2_f32`, on the same
//! states rounded to f32) and the Panda controller (`panda_reach`, emitted
//! by `build.rs`) on 100 states each, compares every output bit for bit
//! with what the host computed for the same states (`build.rs`), and times
//! each tick with SysTick.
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
use tfa_runtime::real::Real;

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
    hprintln!("contour f32 states: {}", vectors::CONTOUR_F32_ORIGIN);
    hprintln!("panda states: {}", vectors::PANDA_ORIGIN);
    hprintln!(
        "contour_scenario2 operations per tick (generator): {}",
        vectors::OPS[0]
    );
    hprintln!("contour_scenario2_f32 operations per tick (generator): the same, in f32");
    hprintln!(
        "panda_reach operations per tick (generator): {}",
        vectors::OPS[1]
    );
    // The f32 tables refer to the contour tables' states.
    let tables = [
        (&vectors::CONTOUR[..], true),
        (&vectors::CONTOUR_INVALID, true),
        (&vectors::CONTOUR_F32, false),
        (&vectors::CONTOUR_F32_INVALID, false),
        (&vectors::PANDA, true),
        (&vectors::PANDA_INVALID, true),
    ];
    let data: usize = tables
        .iter()
        .flat_map(|&(t, with_state)| t.iter().map(move |c| c.bytes(with_state)))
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
    let contour_f32 = run::<tfa_generated::contour_scenario2_f32::Controller>(
        "contour_scenario2_f32",
        &vectors::CONTOUR_F32,
        &vectors::CONTOUR_F32_INVALID,
    );
    let panda =
        run::<panda_reach::Controller>("panda_reach", &vectors::PANDA, &vectors::PANDA_INVALID);
    libm_costs(&vectors::CONTOUR);
    // Stack: a second pass with the SysTick interrupt on (after the timed
    // one, which it would disturb).
    syst.set_reload(SAMPLE_PERIOD);
    syst.clear_current();
    syst.enable_interrupt();
    let contour_stack =
        stack_use::<tfa_generated::contour_scenario2::Controller>(&vectors::CONTOUR);
    let contour_f32_stack =
        stack_use::<tfa_generated::contour_scenario2_f32::Controller>(&vectors::CONTOUR_F32);
    let panda_stack = stack_use::<panda_reach::Controller>(&vectors::PANDA);
    syst.disable_interrupt();
    hprintln!(
        "stack of a tick (the controller held elsewhere), sampled every {} instructions: \
         contour_scenario2 {} bytes, contour_scenario2_f32 {} bytes, panda_reach {} bytes",
        SAMPLE_PERIOD * INSTRUCTIONS_PER_COUNT,
        contour_stack,
        contour_f32_stack,
        panda_stack
    );
    let ok = clock_ok && contour && contour_f32 && panda;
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
                hprintln!("  {name} case {k}: the controller refuses the state: {}", e);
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

/// Times the f32 functions the f32 contour tick calls, on the joint
/// angles of `cases` rounded to f32 (the first input slots), and prints
/// the mean instructions per call: libm's (`sincosf` and `hypotf` compute
/// in f64 inside, musl's kernels, which is software on this FPU; `atan2f`
/// and `sqrtf` stay in f32), and `tfa_runtime`'s `sincosf` and `hypotf`,
/// which compute in f32 and are the ones generated code calls.
fn libm_costs(cases: &[Case<'_>]) {
    let angles = || {
        cases
            .iter()
            .flat_map(|c| {
                let joints = tfa_generated::contour_scenario2::N_Q;
                c.state.values.get(..joints).unwrap_or(&[])
            })
            .map(|&v| f32::from_f64(v))
    };
    let time = |f: &dyn Fn(f32, f32) -> f32| {
        let (mut calls, mut counts) = (0u32, 0u32);
        let mut prev = 1.0f32;
        for x in angles() {
            let t0 = SYST::get_current();
            compiler_fence(Ordering::SeqCst);
            black_box(f(black_box(x), black_box(prev)));
            compiler_fence(Ordering::SeqCst);
            counts += elapsed(t0, SYST::get_current());
            calls += 1;
            prev = x;
        }
        (counts * INSTRUCTIONS_PER_COUNT)
            .checked_div(calls)
            .unwrap_or(0)
    };
    let sincosf = time(&|x, _| {
        let (s, c) = libm::sincosf(x);
        s + c
    });
    let hypotf = time(&|x, y| libm::hypotf(x, y));
    let atan2f = time(&|x, y| libm::atan2f(x, y));
    let sqrtf = time(&|x, _| libm::sqrtf(libm::fabsf(x)));
    let own_sincosf = time(&|x, _| {
        let (s, c) = tfa_runtime::real::libm::sincosf(x);
        s + c
    });
    let own_hypotf = time(&|x, y| tfa_runtime::real::libm::hypotf(x, y));
    hprintln!(
        "libm f32 functions, mean instructions per call on the contour joint angles \
         (call and timer reading included): sincosf {sincosf}, hypotf {hypotf} (both compute \
         in f64 inside: software here), atan2f {atan2f}, sqrtf {sqrtf}; tfa_runtime's, in f32 \
         (what generated code calls): sincosf {own_sincosf}, hypotf {own_hypotf}"
    );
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

/// Counts the outputs of `r` that differ from the host's (real outputs bit
/// for bit, widened to f64; flags, status and errors exactly) and prints
/// the first few.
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
                    if host.map(f64::to_bits) != Some(ours.to_f64().to_bits()) {
                        report(&RealDiff {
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

/// One differing real output (of the controller's type `T`; the host's
/// value is of that type too, widened to f64).
struct RealDiff<T> {
    group: &'static str,
    i: usize,
    host: Option<f64>,
    ours: T,
}

impl<T: Real> core::fmt::Display for RealDiff<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let (group, i, ours) = (self.group, self.i, self.ours.to_f64());
        let Some(host) = self.host else {
            return write!(f, "{group}[{i}] = {ours:e} has no host value");
        };
        write!(
            f,
            "{group}[{i}] = {ours:e} (0x{:0w$x}), host {host:e} (0x{:0w$x}): differ by {:e}, \
             {} ulp of {}",
            self.ours.bits(),
            T::from_f64(host).bits(),
            ours - host,
            ordered(self.ours) - ordered(T::from_f64(host)),
            T::NAME,
            w = 2 * size_of::<T>(),
        )
    }
}

/// `x` as an integer that orders as the values of `T` do (`-0` and `0`
/// alike), for distances in ulp of `T`.
fn ordered<T: Real>(x: T) -> i128 {
    let magnitude = i128::from(x.abs_bits());
    if x.bits() == x.abs_bits() {
        magnitude
    } else {
        -magnitude
    }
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
