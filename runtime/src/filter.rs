//! Low-pass prefilters and bias removal for measured forces.
//!
//! Everything here is meant to run inside the control tick (200-500 Hz):
//! fixed-size storage, no allocation, no panicking paths after construction.
//!
//! - [`LowPass`]: a digital Butterworth low-pass of order 1..=8 on `N`
//!   independent channels, as a cascade of at most four sections in Direct
//!   Form II transposed, designed by the bilinear transform with frequency
//!   pre-warping, so that the -3 dB point is exactly at the cutoff.
//! - [`Prefilter`]: either no filter (pass-through) or a [`LowPass`]; order 0
//!   in [`Prefilter::from_order`] means pass-through.
//! - [`BiasEstimator`]: the mean of the first `count` finite samples, then
//!   subtracted from every later sample (sensor offset removal at start-up).
//!
//! The filters are sign-agnostic: they act on whatever force convention the
//! caller uses, channel by channel.

use thiserror::Error;

/// Highest supported Butterworth order.
pub const MAX_ORDER: usize = 8;

/// Lowest cutoff as a fraction of the sample rate (`cutoff_hz * dt`). Below
/// it the poles crowd z = 1 so closely that double precision cannot place
/// them (the relative error of the coefficients grows like
/// `eps / (pi cutoff_hz dt)^2`, about 2e-5 here; at `cutoff_hz * dt` of
/// 3e-9 the filter would output zero).
pub const MIN_RELATIVE_CUTOFF: f64 = 1e-6;

/// Number of sections needed for [`MAX_ORDER`] (second-order sections, the
/// last one first-order for odd orders).
pub const MAX_SECTIONS: usize = MAX_ORDER.div_ceil(2);

/// Error building a filter or feeding the bias estimator.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FilterError {
    /// The Butterworth order is outside `1..=8`.
    #[error("filter order {order} is out of range: must be in 1..={max}")]
    OrderOutOfRange {
        /// The order that was asked for.
        order: usize,
        /// The highest supported order.
        max: usize,
    },
    /// The sample period is not a finite positive number of seconds.
    #[error("sample period dt = {dt} s is invalid: must be finite and > 0")]
    InvalidSamplePeriod {
        /// The sample period that was given, in s.
        dt: f64,
    },
    /// The cutoff frequency is not at least [`MIN_RELATIVE_CUTOFF`] times the
    /// sample rate, or not below the Nyquist frequency `1 / (2 dt)`.
    #[error(
        "cutoff frequency {cutoff_hz} Hz is invalid: must be finite, >= {min_hz} Hz ({MIN_RELATIVE_CUTOFF:e} of the sample rate) and < the Nyquist frequency {nyquist_hz} Hz"
    )]
    CutoffOutOfRange {
        /// The cutoff that was given, in Hz.
        cutoff_hz: f64,
        /// The lowest cutoff for this sample period, `MIN_RELATIVE_CUTOFF / dt`, in Hz.
        min_hz: f64,
        /// The Nyquist frequency `1 / (2 dt)` for the given sample period, in Hz.
        nyquist_hz: f64,
    },
    /// A sample pushed into the bias estimator was NaN or infinite; it was
    /// not used.
    #[error("bias estimator refused non-finite sample {value} on channel {channel}")]
    NonFiniteSample {
        /// Index of the first non-finite channel in the sample.
        channel: usize,
        /// Its value.
        value: f64,
    },
}

/// Coefficients of one section, normalised so that `a0 = 1`:
/// `H(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)`.
/// A first-order section has `b2 = a2 = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Section {
    b0: f64,
    b1: f64,
    b2: f64,
    a1: f64,
    a2: f64,
}

impl Section {
    /// The identity section (unused slots).
    const IDENTITY: Self = Self {
        b0: 1.0,
        b1: 0.0,
        b2: 0.0,
        a1: 0.0,
        a2: 0.0,
    };

    /// Bilinear transform of the normalised analog section
    /// `1 / (s^2 + damping s + 1)` with `s = (1/k) (1 - z^-1) / (1 + z^-1)`,
    /// `k = tan(pi fc dt)`.
    fn second_order(k: f64, damping: f64) -> Self {
        let k2 = k * k;
        let norm = 1.0 / (1.0 + damping * k + k2);
        let a1 = 2.0 * (k2 - 1.0) * norm;
        let a2 = (1.0 - damping * k + k2) * norm;
        // b0 = k^2 norm mathematically; taking it from the rounded a1, a2
        // makes the DC gain 4 b0 / (1 + a1 + a2) one to rounding, which the
        // direct formula misses by ~eps / k^2 for low cutoffs. (For low
        // cutoffs a1 is near -2 and a2 near 1, so 1 + a1 + a2 is exact.)
        let b0 = (1.0 + a1 + a2) * 0.25;
        Self {
            b0,
            b1: 2.0 * b0,
            b2: b0,
            a1,
            a2,
        }
    }

    /// Bilinear transform of the normalised analog section `1 / (s + 1)`.
    fn first_order(k: f64) -> Self {
        let a1 = (k - 1.0) / (k + 1.0);
        // b0 = k / (1 + k) mathematically; from a1 for exact unity DC gain.
        let b0 = (1.0 + a1) * 0.5;
        Self {
            b0,
            b1: b0,
            b2: 0.0,
            a1,
            a2: 0.0,
        }
    }

    /// One Direct Form II transposed step on state `s`.
    #[inline]
    fn step(&self, s: &mut [f64; 2], x: f64) -> f64 {
        let y = self.b0 * x + s[0];
        s[0] = self.b1 * x - self.a1 * y + s[1];
        s[1] = self.b2 * x - self.a2 * y;
        y
    }

    /// Sets `s` to the steady state for a constant input `x`; returns the
    /// steady-state output (`x` times the section's DC gain, as computed from
    /// the coefficients themselves so the state is exactly stationary).
    fn set_steady(&self, s: &mut [f64; 2], x: f64) -> f64 {
        let gain = (self.b0 + self.b1 + self.b2) / (1.0 + self.a1 + self.a2);
        let y = gain * x;
        s[1] = self.b2 * x - self.a2 * y;
        s[0] = self.b1 * x - self.a1 * y + s[1];
        y
    }
}

/// Digital Butterworth low-pass filter on `N` independent channels (forces:
/// `N = 3`).
///
/// Order 1..=8, designed with the bilinear transform and frequency
/// pre-warping: the magnitude response is exactly
/// `|H| = 1 / sqrt(1 + (tan(w dt / 2) / tan(w_c dt / 2))^(2 order))`, so the
/// gain is 1 at DC and `1/sqrt(2)` (-3 dB) exactly at the cutoff. It is
/// realised as `ceil(order / 2)` sections in Direct Form II transposed (the
/// last one first-order for odd orders), each with unity DC gain, stored in
/// fixed-size arrays.
#[derive(Debug, Clone, PartialEq)]
pub struct LowPass<const N: usize> {
    order: usize,
    cutoff_hz: f64,
    dt: f64,
    n_sections: usize,
    sections: [Section; MAX_SECTIONS],
    /// `state[channel][section]`: the two DF-II-T delay registers.
    state: [[[f64; 2]; MAX_SECTIONS]; N],
}

impl<const N: usize> LowPass<N> {
    /// Designs a Butterworth low-pass of `order` (1..=8) with its -3 dB point
    /// at `cutoff_hz` (Hz, strictly between 0 and the Nyquist frequency
    /// `1 / (2 dt)`) for sample period `dt` (s, finite and positive).
    ///
    /// The state starts at zero; call [`LowPass::reset`] to start on a
    /// non-zero value without a transient.
    pub fn new(order: usize, cutoff_hz: f64, dt: f64) -> Result<Self, FilterError> {
        if !(1..=MAX_ORDER).contains(&order) {
            return Err(FilterError::OrderOutOfRange {
                order,
                max: MAX_ORDER,
            });
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FilterError::InvalidSamplePeriod { dt });
        }
        let nyquist_hz = 0.5 / dt;
        let min_hz = MIN_RELATIVE_CUTOFF / dt;
        if !(cutoff_hz.is_finite() && cutoff_hz >= min_hz && cutoff_hz < nyquist_hz) {
            return Err(FilterError::CutoffOutOfRange {
                cutoff_hz,
                min_hz,
                nyquist_hz,
            });
        }
        // Pre-warped normalised cutoff: the analog prototype with cutoff
        // (2/dt) tan(pi fc dt) maps onto the digital cutoff fc exactly.
        let k = (core::f64::consts::PI * cutoff_hz * dt).tan();
        if !(k.is_finite() && k > 0.0) {
            // Only reachable for a cutoff within rounding of Nyquist.
            return Err(FilterError::CutoffOutOfRange {
                cutoff_hz,
                min_hz,
                nyquist_hz,
            });
        }
        let mut sections = [Section::IDENTITY; MAX_SECTIONS];
        let pairs = order / 2;
        // Butterworth polynomial: prod_k (s^2 + 2 sin((2k-1) pi / (2n)) s + 1)
        // times (s + 1) for odd n.
        for (i, section) in sections.iter_mut().take(pairs).enumerate() {
            let theta = core::f64::consts::PI * (2 * i + 1) as f64 / (2 * order) as f64;
            *section = Section::second_order(k, 2.0 * theta.sin());
        }
        if order % 2 == 1 {
            sections[pairs] = Section::first_order(k);
        }
        Ok(Self {
            order,
            cutoff_hz,
            dt,
            n_sections: order.div_ceil(2),
            sections,
            state: [[[0.0; 2]; MAX_SECTIONS]; N],
        })
    }

    /// Filters one sample per channel and returns the filtered values.
    ///
    /// A non-finite input channel is passed through unchanged (so that
    /// downstream monitors see it) and leaves that channel's state untouched,
    /// so one bad sample does not poison the filter. Should a finite input
    /// overflow the state (inputs near `f64::MAX`), the non-finite output is
    /// returned and the channel is reset to steady state at that input.
    pub fn filter(&mut self, x: [f64; N]) -> [f64; N] {
        let mut y = x;
        let sections = &self.sections[..self.n_sections];
        for (yc, state) in y.iter_mut().zip(self.state.iter_mut()) {
            let xc = *yc;
            if !xc.is_finite() {
                continue;
            }
            for (section, s) in sections.iter().zip(state.iter_mut()) {
                *yc = section.step(s, *yc);
            }
            if !(yc.is_finite() && state.iter().flatten().all(|v| v.is_finite())) {
                Self::reset_channel(sections, state, xc);
            }
        }
        y
    }

    /// Sets the state to the steady state for the constant input `x`, so that
    /// filtering `x` from now on outputs `x` with no start transient. A
    /// non-finite channel is reset to zero instead.
    pub fn reset(&mut self, x: [f64; N]) {
        let sections = &self.sections[..self.n_sections];
        for (&xc, state) in x.iter().zip(self.state.iter_mut()) {
            Self::reset_channel(sections, state, xc);
        }
    }

    /// Steady state at `x` (zero if `x` is not finite) for one channel.
    fn reset_channel(sections: &[Section], state: &mut [[f64; 2]; MAX_SECTIONS], x: f64) {
        let mut v = if x.is_finite() { x } else { 0.0 };
        *state = [[0.0; 2]; MAX_SECTIONS];
        for (section, s) in sections.iter().zip(state.iter_mut()) {
            v = section.set_steady(s, v);
        }
        if !state.iter().flatten().all(|v| v.is_finite()) {
            *state = [[0.0; 2]; MAX_SECTIONS];
        }
    }

    /// The Butterworth order (1..=8).
    pub fn order(&self) -> usize {
        self.order
    }

    /// The -3 dB cutoff frequency in Hz.
    pub fn cutoff_hz(&self) -> f64 {
        self.cutoff_hz
    }

    /// The sample period in s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Coefficients `(b0, b1, b2, a1, a2)` of the sections in cascade order
    /// (first-order section last, with `b2 = a2 = 0`); `a0 = 1`.
    pub fn sections(&self) -> impl Iterator<Item = [f64; 5]> + '_ {
        self.sections
            .iter()
            .take(self.n_sections)
            .map(|s| [s.b0, s.b1, s.b2, s.a1, s.a2])
    }
}

/// Optional prefilter: pass-through or a Butterworth [`LowPass`].
#[derive(Debug, Clone, PartialEq)]
pub enum Prefilter<const N: usize> {
    /// No filtering: the output is the input.
    None,
    /// A Butterworth low-pass.
    LowPass(LowPass<N>),
}

impl<const N: usize> Prefilter<N> {
    /// Order 0 gives [`Prefilter::None`] (then `cutoff_hz` and `dt` are not
    /// checked); orders 1..=8 give a [`LowPass`], see [`LowPass::new`].
    pub fn from_order(order: usize, cutoff_hz: f64, dt: f64) -> Result<Self, FilterError> {
        if order == 0 {
            Ok(Self::None)
        } else {
            LowPass::new(order, cutoff_hz, dt).map(Self::LowPass)
        }
    }

    /// Filters one sample per channel (identity for [`Prefilter::None`]).
    pub fn filter(&mut self, x: [f64; N]) -> [f64; N] {
        match self {
            Self::None => x,
            Self::LowPass(f) => f.filter(x),
        }
    }

    /// Sets the state to steady state at `x` (no-op for [`Prefilter::None`]).
    pub fn reset(&mut self, x: [f64; N]) {
        if let Self::LowPass(f) = self {
            f.reset(x);
        }
    }

    /// The order: 0 for [`Prefilter::None`].
    pub fn order(&self) -> usize {
        match self {
            Self::None => 0,
            Self::LowPass(f) => f.order(),
        }
    }

    /// The cutoff in Hz, `None` for pass-through.
    pub fn cutoff_hz(&self) -> Option<f64> {
        match self {
            Self::None => None,
            Self::LowPass(f) => Some(f.cutoff_hz()),
        }
    }
}

/// Estimates a constant sensor offset as the mean of the first `count`
/// finite samples, then removes it.
///
/// `count = 0` means no bias estimation: the estimator is complete at once
/// with a zero bias.
#[derive(Debug, Clone, PartialEq)]
pub struct BiasEstimator<const N: usize> {
    count: usize,
    taken: usize,
    sum: [f64; N],
    bias: Option<[f64; N]>,
}

impl<const N: usize> BiasEstimator<N> {
    /// An estimator that averages the first `count` accepted samples.
    pub fn new(count: usize) -> Self {
        Self {
            count,
            taken: 0,
            sum: [0.0; N],
            bias: if count == 0 { Some([0.0; N]) } else { None },
        }
    }

    /// Offers a sample. Returns `Ok(true)` once the bias is complete (this
    /// sample may have completed it; samples after completion are ignored),
    /// `Ok(false)` while more samples are needed, and an error, without using
    /// the sample, if any channel is NaN or infinite.
    pub fn push(&mut self, x: [f64; N]) -> Result<bool, FilterError> {
        if self.bias.is_some() {
            return Ok(true);
        }
        if let Some((channel, &value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(FilterError::NonFiniteSample { channel, value });
        }
        for (s, v) in self.sum.iter_mut().zip(x) {
            *s += v;
        }
        self.taken += 1;
        if self.taken >= self.count {
            let n = self.taken as f64;
            self.bias = Some(self.sum.map(|s| s / n));
        }
        Ok(self.bias.is_some())
    }

    /// The estimated bias once `count` samples were accepted.
    pub fn bias(&self) -> Option<[f64; N]> {
        self.bias
    }

    /// Whether the bias is complete.
    pub fn is_complete(&self) -> bool {
        self.bias.is_some()
    }

    /// Number of samples accepted so far (at most `count`).
    pub fn samples(&self) -> usize {
        self.taken
    }

    /// Number of samples averaged.
    pub fn count(&self) -> usize {
        self.count
    }

    /// `x` minus the bias; the bias is taken as zero until complete.
    pub fn remove(&self, x: [f64; N]) -> [f64; N] {
        match self.bias {
            Some(b) => {
                let mut y = x;
                for (yc, bc) in y.iter_mut().zip(b) {
                    *yc -= bc;
                }
                y
            }
            None => x,
        }
    }

    /// Forgets the samples and the bias and starts estimating again.
    pub fn restart(&mut self) {
        *self = Self::new(self.count);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use core::f64::consts::PI;

    /// Minimal complex arithmetic for the frequency-response tests.
    #[derive(Debug, Clone, Copy)]
    struct C(f64, f64);

    impl C {
        fn add(self, o: C) -> C {
            C(self.0 + o.0, self.1 + o.1)
        }
        fn sub(self, o: C) -> C {
            C(self.0 - o.0, self.1 - o.1)
        }
        fn mul(self, o: C) -> C {
            C(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
        }
        fn div(self, o: C) -> C {
            let d = o.0 * o.0 + o.1 * o.1;
            C(
                (self.0 * o.0 + self.1 * o.1) / d,
                (self.1 * o.0 - self.0 * o.1) / d,
            )
        }
        fn scale(self, k: f64) -> C {
            C(self.0 * k, self.1 * k)
        }
        fn abs(self) -> f64 {
            self.0.hypot(self.1)
        }
        fn expj(w: f64) -> C {
            C(w.cos(), w.sin())
        }
    }

    /// H(z) of the cascade, evaluated from the stored coefficients.
    fn response<const N: usize>(f: &LowPass<N>, z: C) -> C {
        let zi = C(1.0, 0.0).div(z);
        let zi2 = zi.mul(zi);
        let mut h = C(1.0, 0.0);
        for [b0, b1, b2, a1, a2] in f.sections() {
            let num = C(b0, 0.0).add(zi.scale(b1)).add(zi2.scale(b2));
            let den = C(1.0, 0.0).add(zi.scale(a1)).add(zi2.scale(a2));
            h = h.mul(num.div(den));
        }
        h
    }

    fn gain_at<const N: usize>(f: &LowPass<N>, hz: f64) -> f64 {
        response(f, C::expj(2.0 * PI * hz * f.dt())).abs()
    }

    /// The exact magnitude of a bilinear-transformed, pre-warped Butterworth.
    fn exact_gain(order: usize, fc: f64, dt: f64, hz: f64) -> f64 {
        let r = (PI * hz * dt).tan() / (PI * fc * dt).tan();
        1.0 / (1.0 + r.powi(2 * order as i32)).sqrt()
    }

    const CASES: [(f64, f64); 4] = [(1.0, 0.005), (10.0, 0.002), (2.0, 0.002), (40.0, 0.005)];

    #[test]
    fn dc_gain_is_one() {
        for order in 1..=MAX_ORDER {
            for (fc, dt) in CASES {
                let f = LowPass::<1>::new(order, fc, dt).unwrap();
                let h = response(&f, C(1.0, 0.0));
                assert!((h.0 - 1.0).abs() < 1e-12, "order {order} fc {fc}: {h:?}");
                assert!(h.1.abs() < 1e-12);
            }
        }
    }

    #[test]
    fn step_response_settles_at_one() {
        for order in 1..=MAX_ORDER {
            let mut f = LowPass::<3>::new(order, 5.0, 0.002).unwrap();
            let mut y = [0.0; 3];
            for _ in 0..5000 {
                y = f.filter([1.0, -2.0, 0.5]);
            }
            assert!((y[0] - 1.0).abs() < 1e-12, "order {order}: {y:?}");
            assert!((y[1] + 2.0).abs() < 1e-12);
            assert!((y[2] - 0.5).abs() < 1e-12);
        }
    }

    #[test]
    fn gain_at_cutoff_is_minus_3_db() {
        for order in 1..=MAX_ORDER {
            for (fc, dt) in CASES {
                let f = LowPass::<1>::new(order, fc, dt).unwrap();
                let g = gain_at(&f, fc);
                assert!(
                    (g - 0.5f64.sqrt()).abs() < 1e-6,
                    "order {order} fc {fc} dt {dt}: {g}"
                );
            }
        }
    }

    /// Time-domain check: a long sinusoid at the cutoff; the amplitude after
    /// the transient, from the correlation with sin and cos over an integer
    /// number of periods, is 1/sqrt(2).
    #[test]
    fn simulated_sinusoid_at_cutoff_is_attenuated_3_db() {
        let (fc, dt) = (10.0, 0.002); // 50 samples per period
        let per = 50;
        for order in 1..=MAX_ORDER {
            let mut f = LowPass::<1>::new(order, fc, dt).unwrap();
            let settle = 200 * per; // 20 s
            let measure = 100 * per;
            let (mut cs, mut sn) = (0.0, 0.0);
            for k in 0..settle + measure {
                let phase = 2.0 * PI * fc * dt * k as f64;
                let y = f.filter([phase.sin()])[0];
                if k >= settle {
                    sn += y * phase.sin();
                    cs += y * phase.cos();
                }
            }
            let amp = 2.0 * (sn * sn + cs * cs).sqrt() / measure as f64;
            assert!(
                (amp - 0.5f64.sqrt()).abs() < 1e-6,
                "order {order}: amplitude {amp}"
            );
        }
    }

    #[test]
    fn magnitude_matches_exact_bilinear_butterworth() {
        for order in 1..=MAX_ORDER {
            for (fc, dt) in CASES {
                let f = LowPass::<1>::new(order, fc, dt).unwrap();
                let nyq = 0.5 / dt;
                for i in 1..200 {
                    let hz = nyq * i as f64 / 200.0;
                    let g = gain_at(&f, hz);
                    let e = exact_gain(order, fc, dt, hz);
                    // Relative 1e-9, or absolute 1e-14 deep in the stop band.
                    assert!(
                        (g - e).abs() <= 1e-9 * e + 1e-14,
                        "order {order} fc {fc} at {hz} Hz: {g} vs {e}"
                    );
                }
            }
        }
    }

    /// Well above cutoff the attenuation approaches -20 order dB/decade: at
    /// 10x cutoff the gain is within 1 dB of the analog prototype
    /// 1/sqrt(1 + 10^(2 order)) (small warping: fc = 2 Hz at 500 Hz), and
    /// between 10x and 100x cutoff the slope is -20 order dB within 1 dB
    /// (fc = 1 Hz at 10 kHz).
    #[test]
    fn stop_band_slope_is_20_order_db_per_decade() {
        for order in 1..=MAX_ORDER {
            let n = order as f64;
            let f = LowPass::<1>::new(order, 2.0, 0.002).unwrap();
            let db = 20.0 * gain_at(&f, 20.0).log10();
            let analog = -10.0 * (1.0 + 10f64.powf(2.0 * n)).log10();
            assert!((db - analog).abs() < 1.0, "order {order}: {db} vs {analog}");

            let f = LowPass::<1>::new(order, 1.0, 1e-4).unwrap();
            let slope = 20.0 * (gain_at(&f, 100.0) / gain_at(&f, 10.0)).log10();
            assert!(
                (slope + 20.0 * n).abs() < 1.0,
                "order {order}: slope {slope} dB/decade"
            );
        }
    }

    /// Reference: the transfer function built independently from the
    /// analog Butterworth poles mapped by the bilinear transform, expanded
    /// into one polynomial and run as a single Direct Form I recursion.
    fn reference_impulse(order: usize, fc: f64, dt: f64, len: usize) -> Vec<f64> {
        let wc = 2.0 / dt * (PI * fc * dt).tan();
        // Denominator prod (1 - p z^-1) with p = (1 + s dt/2) / (1 - s dt/2).
        let mut den = vec![C(1.0, 0.0)];
        for k in 0..order {
            let ang = PI * (2 * k + order + 1) as f64 / (2 * order) as f64;
            let s = C::expj(ang).scale(wc);
            let half = s.scale(dt / 2.0);
            let p = C(1.0, 0.0).add(half).div(C(1.0, 0.0).sub(half));
            let mut next = vec![C(0.0, 0.0); den.len() + 1];
            for (i, d) in den.iter().enumerate() {
                next[i] = next[i].add(*d);
                next[i + 1] = next[i + 1].sub(d.mul(p));
            }
            den = next;
        }
        let a: Vec<f64> = den.iter().map(|c| c.0).collect();
        // Numerator g (1 + z^-1)^n with DC gain 1.
        let mut b = vec![1.0];
        for _ in 0..order {
            let mut next = vec![0.0; b.len() + 1];
            for (i, v) in b.iter().enumerate() {
                next[i] += v;
                next[i + 1] += v;
            }
            b = next;
        }
        let g = a.iter().sum::<f64>() / b.iter().sum::<f64>();
        b.iter_mut().for_each(|v| *v *= g);
        let mut y = vec![0.0; len];
        for k in 0..len {
            let mut acc = if k < b.len() { b[k] } else { 0.0 };
            for i in 1..a.len() {
                if k >= i {
                    acc -= a[i] * y[k - i];
                }
            }
            y[k] = acc;
        }
        y
    }

    /// Against the single-polynomial Direct Form I reference, within 1e-9 of
    /// the peak. The expanded order-n polynomial is ill-conditioned when the
    /// poles crowd z = 1 (against 50-digit values it is off by ~1.5e-8 of
    /// the peak at order 8, 10 Hz at 500 Hz, where the cascade is within
    /// 1e-15), so it is used only for cutoffs of 0.04 to 0.2 of the sample
    /// rate; the cascade's own accuracy is checked by the next test.
    #[test]
    fn impulse_response_matches_direct_form_reference() {
        for order in 1..=MAX_ORDER {
            for (fc, dt) in [(20.0, 0.002), (20.0, 0.005), (40.0, 0.005)] {
                let len = 400;
                let reference = reference_impulse(order, fc, dt, len);
                let peak = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let mut f = LowPass::<2>::new(order, fc, dt).unwrap();
                for (k, r) in reference.iter().enumerate() {
                    let x = if k == 0 { 1.0 } else { 0.0 };
                    let y = f.filter([x, 2.0 * x]);
                    assert!(
                        (y[0] - r).abs() < 1e-9 * peak,
                        "order {order} fc {fc} k {k}: {} vs {r}",
                        y[0]
                    );
                    assert!((y[1] - 2.0 * r).abs() < 2e-9 * peak);
                }
            }
        }
    }

    /// The paper's case, 1 Hz at 200 Hz: impulse response samples against
    /// values computed with 50-digit arithmetic (mpmath) from the same
    /// design; relative 1e-10 (measured worst 7e-12, in the tail at k = 400).
    #[test]
    fn impulse_response_matches_high_precision_values_at_1_hz_200_hz() {
        let golden: [(usize, [f64; 6]); 4] = [
            (
                1,
                [
                    0.015466291403103362,
                    0.030454170466675305,
                    0.022952642837604655,
                    0.01345397312815979,
                    0.0013573502979991557,
                    1.0936778641815251e-07,
                ],
            ),
            (
                2,
                [
                    0.00024135904904198075,
                    0.0009547146024935885,
                    0.007832082030399689,
                    0.013764519709060443,
                    0.003833957036921482,
                    3.1487598975814622e-06,
                ],
            ),
            (
                5,
                [
                    9.092866114819471e-10,
                    9.000425442529989e-09,
                    1.0786407607935289e-05,
                    0.00038242666237876685,
                    0.010662050392083918,
                    0.00017309003728790362,
                ],
            ),
            (
                8,
                [
                    3.421961416593651e-15,
                    5.420033730975457e-14,
                    1.9407031281196504e-09,
                    1.156589867597352e-06,
                    0.0019229309559037572,
                    0.0013630940409787896,
                ],
            ),
        ];
        let at = [0, 1, 10, 27, 100, 400];
        for (order, values) in golden {
            let mut f = LowPass::<1>::new(order, 1.0, 0.005).unwrap();
            let y: Vec<f64> = (0..=400)
                .map(|k| f.filter([if k == 0 { 1.0 } else { 0.0 }])[0])
                .collect();
            for (k, v) in at.iter().zip(values) {
                assert!(
                    (y[*k] - v).abs() <= 1e-10 * v.abs(),
                    "order {order} k {k}: {} vs {v}",
                    y[*k]
                );
            }
        }
    }

    #[test]
    fn reset_gives_no_transient() {
        for order in 1..=MAX_ORDER {
            let x0 = [12.5, -3.25, 1e3];
            let mut f = LowPass::<3>::new(order, 1.0, 0.005).unwrap();
            f.reset(x0);
            for _ in 0..1000 {
                let y = f.filter(x0);
                for (a, b) in y.iter().zip(x0) {
                    assert!((a - b).abs() <= 1e-12 * b.abs(), "order {order}: {y:?}");
                }
            }
        }
    }

    /// The lowest accepted cutoff (1e-6 of the sample rate) still has unity
    /// DC gain and a -3 dB point within 1e-3 (coefficients lose ~eps/k^2).
    #[test]
    fn lowest_cutoff_is_usable() {
        for order in 1..=MAX_ORDER {
            let mut f = LowPass::<1>::new(order, 2e-4, 0.005).unwrap();
            assert!((response(&f, C(1.0, 0.0)).0 - 1.0).abs() < 1e-12);
            let g = gain_at(&f, 2e-4);
            assert!((g - 0.5f64.sqrt()).abs() < 1e-3, "order {order}: {g}");
            f.reset([3.0]);
            for _ in 0..100 {
                assert!((f.filter([3.0])[0] - 3.0).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn overflow_recovers() {
        let mut f = LowPass::<1>::new(8, 50.0, 0.005).unwrap();
        // A step to f64::MAX overshoots (order 8: ~15 %) and overflows; the
        // channel is then reset (to zero: steady state at f64::MAX overflows
        // too) and works again as soon as the input is sane, without reset().
        let mut saw_non_finite = false;
        for _ in 0..200 {
            saw_non_finite |= !f.filter([f64::MAX])[0].is_finite();
        }
        assert!(saw_non_finite);
        // The state may still hold values near f64::MAX: it decays as any
        // transient does, from 1e308 down to 1e-12 within 20000 samples.
        let settled = (0..20_000).position(|_| {
            let y = f.filter([1.0])[0];
            assert!(y.is_finite());
            (y - 1.0).abs() < 1e-12
        });
        assert!(settled.is_some());
    }

    #[test]
    fn channels_are_independent() {
        let mut f3 = LowPass::<3>::new(4, 5.0, 0.002).unwrap();
        let mut f1 = LowPass::<1>::new(4, 5.0, 0.002).unwrap();
        for k in 0..500 {
            let x = (k as f64 * 0.1).sin();
            let y3 = f3.filter([0.0, x, 7.0]);
            let y1 = f1.filter([x]);
            assert_eq!(y3[1], y1[0]);
        }
    }

    #[test]
    fn non_finite_input_does_not_poison_state() {
        let mut f = LowPass::<2>::new(3, 5.0, 0.002).unwrap();
        f.reset([1.0, 1.0]);
        let y = f.filter([f64::NAN, 1.0]);
        assert!(y[0].is_nan());
        let y = f.filter([f64::INFINITY, 1.0]);
        assert!(y[0].is_infinite());
        let y = f.filter([1.0, 1.0]);
        assert!((y[0] - 1.0).abs() < 1e-12 && (y[1] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn accessors_and_section_count() {
        for order in 1..=MAX_ORDER {
            let f = LowPass::<3>::new(order, 2.5, 0.004).unwrap();
            assert_eq!(f.order(), order);
            assert_eq!(f.cutoff_hz(), 2.5);
            assert_eq!(f.dt(), 0.004);
            assert_eq!(f.sections().count(), order.div_ceil(2));
            let last = f.sections().last().unwrap();
            assert_eq!(order % 2 == 1, last[2] == 0.0 && last[4] == 0.0);
        }
    }

    #[test]
    fn invalid_parameters_are_errors() {
        assert_eq!(
            LowPass::<3>::new(0, 1.0, 0.005),
            Err(FilterError::OrderOutOfRange { order: 0, max: 8 })
        );
        assert_eq!(
            LowPass::<3>::new(9, 1.0, 0.005),
            Err(FilterError::OrderOutOfRange { order: 9, max: 8 })
        );
        for dt in [0.0, -0.005, f64::NAN, f64::INFINITY] {
            let e = LowPass::<3>::new(2, 1.0, dt).unwrap_err();
            assert!(matches!(e, FilterError::InvalidSamplePeriod { .. }), "{e}");
            assert!(e.to_string().contains("dt"));
        }
        for fc in [0.0, -1.0, 1.9e-4, 100.0, 150.0, f64::NAN, f64::INFINITY] {
            let e = LowPass::<3>::new(2, fc, 0.005).unwrap_err();
            assert!(
                matches!(e, FilterError::CutoffOutOfRange { nyquist_hz, .. } if nyquist_hz == 100.0),
                "{e}"
            );
            assert!(e.to_string().contains("cutoff"), "{e}");
        }
        let msg = LowPass::<3>::new(2, 120.0, 0.005).unwrap_err().to_string();
        assert!(msg.contains("120") && msg.contains("100"), "{msg}");
        let msg = LowPass::<3>::new(2, 1e-5, 0.005).unwrap_err().to_string();
        assert!(msg.contains("1e-6 of the sample rate"), "{msg}");
        // Just below Nyquist is accepted and stable.
        let mut f = LowPass::<1>::new(8, 99.0, 0.005).unwrap();
        for _ in 0..10_000 {
            assert!(f.filter([1.0])[0].is_finite());
        }
    }

    #[test]
    fn prefilter_none_and_lowpass() {
        let mut p = Prefilter::<3>::from_order(0, f64::NAN, 0.0).unwrap();
        assert_eq!(p, Prefilter::None);
        assert_eq!(p.order(), 0);
        assert_eq!(p.cutoff_hz(), None);
        p.reset([1.0; 3]);
        assert_eq!(p.filter([1.0, 2.0, 3.0]), [1.0, 2.0, 3.0]);

        let mut p = Prefilter::<3>::from_order(2, 1.0, 0.005).unwrap();
        assert_eq!(p.order(), 2);
        assert_eq!(p.cutoff_hz(), Some(1.0));
        let y = p.filter([1.0, 2.0, 3.0]);
        assert!(y[0] < 0.01 && y[0] > 0.0);
        p.reset([4.0; 3]);
        assert!((p.filter([4.0; 3])[2] - 4.0).abs() < 1e-12);
        assert!(Prefilter::<3>::from_order(9, 1.0, 0.005).is_err());
    }

    #[test]
    fn bias_is_mean_of_first_count_samples() {
        let mut b = BiasEstimator::<3>::new(4);
        assert_eq!(b.count(), 4);
        assert_eq!(b.bias(), None);
        let samples = [
            [1.0, 10.0, -1.0],
            [2.0, 20.0, -1.0],
            [3.0, 30.0, -1.0],
            [6.0, 40.0, -1.0],
        ];
        for (i, s) in samples.iter().enumerate() {
            // Until complete nothing is subtracted.
            assert_eq!(b.remove([5.0, 5.0, 5.0]), [5.0, 5.0, 5.0]);
            assert_eq!(b.push(*s), Ok(i == 3));
        }
        assert!(b.is_complete());
        assert_eq!(b.samples(), 4);
        assert_eq!(b.bias(), Some([3.0, 25.0, -1.0]));
        // Later samples do not change the bias.
        assert_eq!(b.push([100.0; 3]), Ok(true));
        assert_eq!(b.bias(), Some([3.0, 25.0, -1.0]));
        assert_eq!(b.remove([3.0, 20.0, 0.0]), [0.0, -5.0, 1.0]);
        b.restart();
        assert_eq!(b.bias(), None);
        assert_eq!(b.samples(), 0);
    }

    #[test]
    fn bias_refuses_non_finite_samples() {
        let mut b = BiasEstimator::<3>::new(2);
        assert_eq!(b.push([1.0, 1.0, 1.0]), Ok(false));
        let e = b.push([1.0, f64::NAN, 1.0]).unwrap_err();
        assert!(matches!(e, FilterError::NonFiniteSample { channel: 1, .. }));
        assert!(b.push([f64::NEG_INFINITY, 0.0, 0.0]).is_err());
        assert_eq!(b.samples(), 1);
        assert_eq!(b.bias(), None);
        assert_eq!(b.push([3.0, 3.0, 3.0]), Ok(true));
        assert_eq!(b.bias(), Some([2.0, 2.0, 2.0]));
    }

    #[test]
    fn bias_count_zero_is_complete_and_zero() {
        let mut b = BiasEstimator::<3>::new(0);
        assert!(b.is_complete());
        assert_eq!(b.bias(), Some([0.0; 3]));
        assert_eq!(b.push([f64::NAN; 3]), Ok(true));
        assert_eq!(b.remove([1.0, 2.0, 3.0]), [1.0, 2.0, 3.0]);
    }
}
