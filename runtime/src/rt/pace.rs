//! Pacing of the control loop: by absolute deadlines at a set rate
//! ([`Pacer`]) or by the robot's stream ([`ExternalPacing`]); both hand the
//! loop the same [`Tick`], so [`CycleStats`](super::stats::CycleStats) is the
//! same either way.
//!
//! Times are [`MonoTime`]s, nanoseconds of `CLOCK_MONOTONIC` (the clock
//! `clock_nanosleep` sleeps on; `std::time::Instant` cannot be turned into
//! one).
//!
//! # Missed deadlines
//!
//! [`Pacer`] keeps a fixed grid of deadlines `anchor + k·period`. When
//! [`Pacer::wait_next`] is called after the next deadline has passed:
//!
//! - by at most one period: it returns at once, a late tick (its
//!   [`Tick::lateness`] says by how much), and the grid is unchanged, so the
//!   loop does not drift;
//! - by more than one period: it does **not** burst through the missed
//!   deadlines to catch up (that would send the robot a volley of commands
//!   computed from the same stale measurement). It skips them, counts them
//!   in [`Tick::missed`] and [`Pacer::overruns`], and sleeps to the next
//!   period boundary of the same grid, so the phase is kept.

use std::time::Duration;

/// Nanoseconds per second.
const NS_PER_S: u64 = 1_000_000_000;

/// A point of `CLOCK_MONOTONIC`, in nanoseconds since its (arbitrary) origin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct MonoTime(u64);

impl MonoTime {
    /// The time `ns` nanoseconds after the clock's origin.
    pub const fn from_nanos(ns: u64) -> Self {
        Self(ns)
    }

    /// Nanoseconds since the clock's origin.
    pub const fn as_nanos(self) -> u64 {
        self.0
    }

    /// Now, from `clock_gettime(CLOCK_MONOTONIC)` (no allocation, no
    /// blocking; a vDSO call on Linux).
    pub fn now() -> Self {
        match nix::time::clock_gettime(nix::time::ClockId::CLOCK_MONOTONIC) {
            Ok(ts) => {
                let s = u64::try_from(ts.tv_sec()).unwrap_or(0);
                let ns = u64::try_from(ts.tv_nsec()).unwrap_or(0);
                Self(s.saturating_mul(NS_PER_S).saturating_add(ns))
            }
            // CLOCK_MONOTONIC cannot fail on Linux; should it anywhere,
            // std's monotonic clock from a process-wide origin stands in.
            Err(_) => {
                Self(u64::try_from(fallback_origin().elapsed().as_nanos()).unwrap_or(u64::MAX))
            }
        }
    }

    /// Time from `earlier` to `self`, zero if `earlier` is later.
    pub const fn since(self, earlier: MonoTime) -> Duration {
        Duration::from_nanos(self.0.saturating_sub(earlier.0))
    }

    /// Nanoseconds from `earlier` to `self`, zero if `earlier` is later.
    pub const fn nanos_since(self, earlier: MonoTime) -> u64 {
        self.0.saturating_sub(earlier.0)
    }

    /// `self` plus `ns` nanoseconds (saturating).
    pub const fn add_nanos(self, ns: u64) -> Self {
        Self(self.0.saturating_add(ns))
    }
}

fn fallback_origin() -> std::time::Instant {
    static ORIGIN: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();
    *ORIGIN.get_or_init(std::time::Instant::now)
}

/// Sleeps until `t` of `CLOCK_MONOTONIC`: `clock_nanosleep(TIMER_ABSTIME)`,
/// restarted after a signal (`EINTR`); `std::thread::sleep` for the rest if
/// that is unavailable.
pub fn sleep_until(t: MonoTime) {
    #[cfg(any(target_os = "linux", target_os = "android"))]
    {
        use nix::errno::Errno;
        use nix::time::{ClockId, ClockNanosleepFlags, clock_nanosleep};
        let secs = i64::try_from(t.0 / NS_PER_S).unwrap_or(i64::MAX);
        let nanos = i64::try_from(t.0 % NS_PER_S).unwrap_or(0);
        let request = nix::sys::time::TimeSpec::new(secs, nanos);
        loop {
            match clock_nanosleep(
                ClockId::CLOCK_MONOTONIC,
                ClockNanosleepFlags::TIMER_ABSTIME,
                &request,
            ) {
                Ok(_) => return,
                Err(Errno::EINTR) => continue,
                Err(_) => break,
            }
        }
    }
    let now = MonoTime::now();
    if t > now {
        std::thread::sleep(t.since(now));
    }
}

/// Why a rate or period was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PaceError {
    /// The rate is not a finite number in (0, 1 MHz].
    #[error("loop rate {0} Hz is not a finite number in (0, 1e6]")]
    InvalidRate(f64),
    /// The period is zero.
    #[error("loop period must be positive")]
    ZeroPeriod,
}

fn period_from_rate(rate_hz: f64) -> Result<u64, PaceError> {
    if !rate_hz.is_finite() || rate_hz <= 0.0 || rate_hz > 1e6 {
        return Err(PaceError::InvalidRate(rate_hz));
    }
    // At least 1000 ns; a tiny rate gives a huge (even infinite) period: clamp.
    let ns = (1e9 / rate_hz).round();
    Ok(if ns >= u64::MAX as f64 {
        u64::MAX
    } else {
        ns as u64
    })
}

fn period_from_duration(period: Duration) -> Result<u64, PaceError> {
    match u64::try_from(period.as_nanos()) {
        Ok(0) => Err(PaceError::ZeroPeriod),
        Ok(ns) => Ok(ns),
        Err(_) => Ok(u64::MAX),
    }
}

/// One cycle of the loop, as handed out by [`Pacer::wait_next`] or
/// [`ExternalPacing::on_packet`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Slot number: for [`Pacer`], `k` of the deadline `anchor + k·period`
    /// (skipped slots make it jump); for [`ExternalPacing`], the packet
    /// count including the packets inferred missing.
    pub index: u64,
    /// When this tick should have started: the grid deadline, or for a
    /// stream the expected arrival (previous arrival + nominal period).
    pub deadline: MonoTime,
    /// When the loop actually woke (or the packet arrived).
    pub woke_at: MonoTime,
    /// `woke_at - deadline`, zero if early.
    pub lateness: Duration,
    /// Slots skipped just before this one (deadlines missed by more than a
    /// period, or packets missing from the stream).
    pub missed: u64,
    /// Time since the previous tick's wake-up (`None` on the first tick).
    pub since_last: Option<Duration>,
}

impl Tick {
    /// Time from this tick's wake-up to now: its compute time so far.
    pub fn elapsed(&self) -> Duration {
        MonoTime::now().since(self.woke_at)
    }
}

/// What [`Pacer::wait_next`] decided when called at some time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Slot {
    index: u64,
    deadline: MonoTime,
    missed: u64,
}

/// Wakes a loop on absolute deadlines of `CLOCK_MONOTONIC`, one period
/// apart; see the module documentation for missed deadlines.
#[derive(Debug, Clone)]
pub struct Pacer {
    period_ns: u64,
    /// Deadline of slot 0, set by the first `wait_next` after `new`/`reset`.
    anchor: Option<MonoTime>,
    next_index: u64,
    last_wake: Option<MonoTime>,
    ticks: u64,
    overruns: u64,
    missed: u64,
}

impl Pacer {
    /// A pacer at `rate_hz` (e.g. 200.0 or 500.0); the period is `1/rate`
    /// rounded to the nanosecond.
    pub fn new(rate_hz: f64) -> Result<Self, PaceError> {
        Ok(Self::with_period_ns(period_from_rate(rate_hz)?))
    }

    /// A pacer with the given period.
    pub fn with_period(period: Duration) -> Result<Self, PaceError> {
        Ok(Self::with_period_ns(period_from_duration(period)?))
    }

    fn with_period_ns(period_ns: u64) -> Self {
        Self {
            period_ns,
            anchor: None,
            next_index: 0,
            last_wake: None,
            ticks: 0,
            overruns: 0,
            missed: 0,
        }
    }

    /// The period.
    pub fn period(&self) -> Duration {
        Duration::from_nanos(self.period_ns)
    }

    /// The rate, in Hz.
    pub fn rate_hz(&self) -> f64 {
        NS_PER_S as f64 / self.period_ns as f64
    }

    /// Deadline of slot 0, once the first tick has been asked for.
    pub fn anchor(&self) -> Option<MonoTime> {
        self.anchor
    }

    /// Ticks handed out so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Times a deadline was missed by more than one period (each time the
    /// pacer skipped ahead instead of bursting).
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Slots skipped in all, over all overruns.
    pub fn missed_slots(&self) -> u64 {
        self.missed
    }

    /// Forgets the grid: the next [`wait_next`](Self::wait_next) starts a
    /// new one a period from then (after a deliberate pause, say). The
    /// counters are kept.
    pub fn reset(&mut self) {
        self.anchor = None;
        self.next_index = 0;
        self.last_wake = None;
    }

    /// The slot to wait for when called at `now` (anchoring the grid at
    /// `now + period` on the first call).
    fn schedule(&mut self, now: MonoTime) -> Slot {
        let anchor = *self.anchor.get_or_insert(now.add_nanos(self.period_ns));
        let p = self.period_ns;
        let due = anchor.add_nanos(self.next_index.saturating_mul(p));
        if now.nanos_since(due) <= p {
            return Slot {
                index: self.next_index,
                deadline: due,
                missed: 0,
            };
        }
        // Missed by more than a period: the first grid point at or after now.
        let k = now.nanos_since(anchor).div_ceil(p);
        Slot {
            index: k,
            deadline: anchor.add_nanos(k.saturating_mul(p)),
            missed: k - self.next_index,
        }
    }

    /// Sleeps until the next deadline (or returns at once when it passed
    /// less than a period ago) and returns the tick. Allocates nothing;
    /// blocks only in `clock_nanosleep`.
    pub fn wait_next(&mut self) -> Tick {
        let slot = self.schedule(MonoTime::now());
        sleep_until(slot.deadline);
        let woke_at = MonoTime::now();
        self.finish(slot, woke_at)
    }

    fn finish(&mut self, slot: Slot, woke_at: MonoTime) -> Tick {
        if slot.missed > 0 {
            self.overruns += 1;
            self.missed += slot.missed;
        }
        self.next_index = slot.index + 1;
        self.ticks += 1;
        let since_last = self.last_wake.map(|w| woke_at.since(w));
        self.last_wake = Some(woke_at);
        Tick {
            index: slot.index,
            deadline: slot.deadline,
            woke_at,
            lateness: woke_at.since(slot.deadline),
            missed: slot.missed,
            since_last,
        }
    }
}

/// The [`Pacer`] counterpart for a loop paced by the robot's stream (RTDE at
/// 125 or 500 Hz): the caller says when each packet arrived and gets the
/// same [`Tick`]. The "deadline" of a packet is its expected arrival, the
/// previous arrival plus the nominal period; an interval of more than 1.5
/// periods counts the packets in between as missing (`Tick::missed`, a gap).
#[derive(Debug, Clone)]
pub struct ExternalPacing {
    period_ns: u64,
    last_arrival: Option<MonoTime>,
    next_index: u64,
    ticks: u64,
    gaps: u64,
    missed: u64,
}

impl ExternalPacing {
    /// A stream at nominal `rate_hz` (e.g. 500.0 for an e-series, 125.0 for
    /// a CB3).
    pub fn new(rate_hz: f64) -> Result<Self, PaceError> {
        Ok(Self::with_period_ns(period_from_rate(rate_hz)?))
    }

    /// A stream with the given nominal period.
    pub fn with_period(period: Duration) -> Result<Self, PaceError> {
        Ok(Self::with_period_ns(period_from_duration(period)?))
    }

    fn with_period_ns(period_ns: u64) -> Self {
        Self {
            period_ns,
            last_arrival: None,
            next_index: 0,
            ticks: 0,
            gaps: 0,
            missed: 0,
        }
    }

    /// The nominal period.
    pub fn period(&self) -> Duration {
        Duration::from_nanos(self.period_ns)
    }

    /// Packets seen so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Gaps seen (intervals of more than 1.5 nominal periods).
    pub fn gaps(&self) -> u64 {
        self.gaps
    }

    /// Packets inferred missing, over all gaps.
    pub fn missed_slots(&self) -> u64 {
        self.missed
    }

    /// Forgets the previous arrival (after a reconnection, say); the
    /// counters are kept.
    pub fn reset(&mut self) {
        self.last_arrival = None;
        self.next_index = 0;
    }

    /// A packet arrived now.
    pub fn on_packet_now(&mut self) -> Tick {
        self.on_packet(MonoTime::now())
    }

    /// A packet arrived at `arrived` (when the read returned).
    pub fn on_packet(&mut self, arrived: MonoTime) -> Tick {
        let p = self.period_ns;
        let (deadline, missed, since_last) = match self.last_arrival {
            None => (arrived, 0, None),
            Some(last) => {
                let interval = arrived.nanos_since(last);
                // Whole periods in the interval, rounded to nearest; more
                // than one means packets went missing.
                let periods = interval.saturating_add(p / 2) / p;
                let missed = periods.saturating_sub(1);
                let expected = last.add_nanos(p.saturating_mul(missed + 1));
                (expected, missed, Some(Duration::from_nanos(interval)))
            }
        };
        if missed > 0 {
            self.gaps += 1;
            self.missed += missed;
        }
        let index = self.next_index + missed;
        self.next_index = index + 1;
        self.ticks += 1;
        self.last_arrival = Some(arrived);
        Tick {
            index,
            deadline,
            woke_at: arrived,
            lateness: arrived.since(deadline),
            missed,
            since_last,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn rates_and_periods() {
        let p = Pacer::new(500.0).unwrap();
        assert_eq!(p.period(), Duration::from_millis(2));
        assert!((p.rate_hz() - 500.0).abs() < 1e-9);
        assert_eq!(Pacer::new(3.0).unwrap().period().as_nanos(), 333_333_333);
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 2e6] {
            assert!(Pacer::new(bad).is_err(), "{bad}");
            assert!(ExternalPacing::new(bad).is_err(), "{bad}");
        }
        assert_eq!(
            Pacer::with_period(Duration::ZERO).unwrap_err(),
            PaceError::ZeroPeriod
        );
    }

    #[test]
    fn schedule_on_time_late_and_overrun() {
        let mut p = Pacer::with_period(Duration::from_millis(2)).unwrap();
        let t0 = MonoTime::from_nanos(1_000 * MS);
        // First call anchors slot 0 one period ahead.
        let s = p.schedule(t0);
        assert_eq!(s.index, 0);
        assert_eq!(s.deadline, t0.add_nanos(2 * MS));
        let t = p.finish(s, s.deadline);
        assert_eq!(t.lateness, Duration::ZERO);
        // Early call: the next grid point.
        let s = p.schedule(t0.add_nanos(2 * MS + 100));
        assert_eq!((s.index, s.missed), (1, 0));
        assert_eq!(s.deadline, t0.add_nanos(4 * MS));
        p.finish(s, s.deadline);
        // Late by less than a period: same grid point, late tick.
        let s = p.schedule(t0.add_nanos(6 * MS + MS / 2));
        assert_eq!((s.index, s.missed), (2, 0));
        assert_eq!(s.deadline, t0.add_nanos(6 * MS));
        let t = p.finish(s, t0.add_nanos(6 * MS + MS / 2));
        assert_eq!(t.lateness, Duration::from_micros(500));
        // Late by 2.5 periods: skip to the next boundary of the same grid.
        let now = t0.add_nanos(8 * MS + 5 * MS);
        let s = p.schedule(now);
        assert_eq!(s.deadline, t0.add_nanos(14 * MS));
        assert_eq!((s.index, s.missed), (6, 3));
        p.finish(s, s.deadline);
        assert_eq!((p.overruns(), p.missed_slots(), p.ticks()), (1, 3, 4));
        // Exactly on a boundary after an overrun: that boundary.
        let s = p.schedule(t0.add_nanos(20 * MS));
        assert_eq!((s.index, s.missed), (9, 2));
        assert_eq!(s.deadline, t0.add_nanos(20 * MS));
    }

    #[test]
    fn deadlines_are_one_period_apart_and_monotone() {
        let mut p = Pacer::new(2000.0).unwrap();
        let period = p.period();
        let mut prev: Option<Tick> = None;
        for _ in 0..20 {
            let before = MonoTime::now();
            let t = p.wait_next();
            assert!(t.woke_at >= t.deadline, "woke before the deadline");
            assert!(t.woke_at >= before);
            if let Some(q) = prev {
                // A slow machine may miss a slot; the grid still holds.
                assert!(t.deadline > q.deadline);
                assert_eq!(
                    t.deadline.nanos_since(q.deadline),
                    (t.index - q.index) * period.as_nanos() as u64
                );
                assert_eq!(t.index - q.index, t.missed + 1);
                assert!(t.since_last.is_some());
            } else {
                assert!(t.since_last.is_none());
                assert_eq!(t.index, 0);
            }
            prev = Some(t);
        }
    }

    #[test]
    fn re_anchors_after_a_simulated_overrun() {
        let mut p = Pacer::new(1000.0).unwrap();
        let period = p.period().as_nanos() as u64;
        let first = p.wait_next();
        let anchor = p.anchor().unwrap();
        assert_eq!(first.deadline, anchor);
        // The tick's work overruns by five periods.
        std::thread::sleep(Duration::from_millis(5));
        let called = MonoTime::now();
        let t = p.wait_next();
        assert!(t.missed >= 3, "missed {}", t.missed);
        assert_eq!(t.index, first.index + 1 + t.missed);
        assert_eq!(t.deadline.nanos_since(anchor) % period, 0, "off the grid");
        // No burst: the tick's deadline is not in the past of the call (how
        // far ahead depends on the load; `schedule_on_time_late_and_overrun`
        // checks that it is the next boundary).
        assert!(t.deadline >= called);
        assert_eq!(p.overruns(), 1);
        assert_eq!(p.missed_slots(), t.missed);
        // And it carries on one period apart.
        let u = p.wait_next();
        if u.missed == 0 {
            assert_eq!(u.deadline.nanos_since(t.deadline), period);
        }
        p.reset();
        assert!(p.anchor().is_none());
        let v = p.wait_next();
        assert_eq!(v.index, 0);
    }

    #[test]
    fn external_pacing_counts_gaps() {
        let mut e = ExternalPacing::new(500.0).unwrap();
        let t0 = MonoTime::from_nanos(10 * MS);
        let a = e.on_packet(t0);
        assert_eq!((a.index, a.missed, a.since_last), (0, 0, None));
        assert_eq!(a.lateness, Duration::ZERO);
        // 2.1 ms later: on time, 0.1 ms late.
        let b = e.on_packet(t0.add_nanos(2 * MS + MS / 10));
        assert_eq!((b.index, b.missed), (1, 0));
        assert_eq!(b.lateness, Duration::from_micros(100));
        assert_eq!(b.since_last, Some(Duration::from_micros(2100)));
        // Early packet: no lateness.
        let c = e.on_packet(t0.add_nanos(3 * MS + 900_000));
        assert_eq!(c.lateness, Duration::ZERO);
        // A 6 ms silence: two packets missing.
        let d = e.on_packet(t0.add_nanos(9 * MS + 900_000));
        assert_eq!((d.index, d.missed), (5, 2));
        assert_eq!((e.gaps(), e.missed_slots(), e.ticks()), (1, 2, 4));
        e.reset();
        let f = e.on_packet_now();
        assert_eq!(f.index, 0);
        assert!(f.since_last.is_none());
    }

    #[test]
    fn sleep_until_the_past_returns() {
        sleep_until(MonoTime::from_nanos(0));
        let t = MonoTime::now().add_nanos(200_000);
        sleep_until(t);
        assert!(MonoTime::now() >= t);
    }
}
