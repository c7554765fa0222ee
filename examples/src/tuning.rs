//! Estimator tuning from a noise log (`tfa-tune`, docs/tuning.md).
//!
//! A run log with the force sensor's raw readings at stand-still and while
//! moving gives the sensor's noise; from it and the force signal while
//! moving this module suggests the prefilter's cut-off and the estimator
//! gains `L`, and predicts the noise on the measurement, the estimates
//! `xhat_u` and their rates `xhat_u_dot` (the disturbance estimates).
//!
//! The rule (derived in docs/tuning.md):
//! - noise: the one-sided spectral density of white noise, `G = 2 var dt`,
//!   from the stand-still rows (`var` their variance about the mean) and
//!   from the moving rows through the second difference, whose variance is
//!   `6 var` for white noise while a smooth force adds almost nothing; the
//!   larger of the two over the in-plane channels (x, y) is used;
//! - cut-off: where the force magnitude while moving stops carrying more
//!   signal than noise: the lowest frequency above which its Welch spectrum
//!   stays below twice the noise density for three bins;
//! - gain: the estimator's correction, once the controller rejects the
//!   estimated disturbance, moves the robot and comes back through the
//!   prefilter: the loop `L/s * wc/(s + wc)`, a second-order loop with
//!   damping `zeta = sqrt(wc / L) / 2`; `zeta = 1/sqrt(2)` gives `L = wc /
//!   2` (`pi f_c`: 3.14 1/s at the paper's 1 Hz, where the paper tuned 3);
//! - predicted noise: the variance of each signal is `G` times the
//!   integral of its transfer function's squared magnitude, with the
//!   prefilter (Butterworth of its order), the estimator's first-order
//!   loop and the controller's feedback on the same measured output.

use std::fmt;
use std::path::{Path, PathBuf};

use nalgebra::Complex;
use thiserror::Error;

/// Fewest stand-still rows accepted (1 s at 200 Hz).
pub const MIN_STILL_ROWS: usize = 200;
/// Fewest moving rows accepted (the Welch spectrum needs two segments).
pub const MIN_MOVING_ROWS: usize = 2 * WELCH_SEGMENT;
/// Length of a Welch segment, samples.
pub const WELCH_SEGMENT: usize = 1024;

/// A tuning failure: the log cannot be read or does not hold what the rule
/// needs. Errors in the file name the file, the line and the column.
#[derive(Debug, Error)]
pub enum TuneError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The reader's error.
        source: std::io::Error,
    },
    /// A malformed line.
    #[error("{path}:{line}:{column}: {message}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// 1-based column (field) number.
        column: usize,
        /// What is wrong, naming the column.
        message: String,
    },
    /// The log lacks a column, or a segment is too short.
    #[error("{path}: {message}")]
    Content {
        /// The file.
        path: PathBuf,
        /// What is missing.
        message: String,
    },
    /// A setting of the rule is out of range.
    #[error("{0}")]
    Setting(String),
}

/// Which rows form a segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Segment {
    /// The rows whose `phase` column has this value.
    Phase(i64),
    /// The rows with `t0 <= t < t1`, s.
    Time(f64, f64),
}

impl fmt::Display for Segment {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Segment::Phase(p) => write!(f, "phase {p}"),
            Segment::Time(a, b) => write!(f, "{a} <= t < {b} s"),
        }
    }
}

/// How to read a log: the force columns and the two segments.
#[derive(Clone, Debug, PartialEq)]
pub struct LogSpec {
    /// The raw force columns x, y, z (in the sensor frame; x and y span the
    /// contact plane).
    pub force_columns: [String; 3],
    /// The stand-still rows.
    pub still: Segment,
    /// The moving rows.
    pub moving: Segment,
}

impl Default for LogSpec {
    /// The contour run log (`crate::run_log`): `fs_x, fs_y, fs_z`, phase 0
    /// (bias, and the `--rest` recording) at stand-still, phase 3
    /// (following) moving.
    fn default() -> Self {
        Self {
            force_columns: ["fs_x".into(), "fs_y".into(), "fs_z".into()],
            still: Segment::Phase(0),
            moving: Segment::Phase(3),
        }
    }
}

/// The two segments of a noise log.
#[derive(Clone, Debug, PartialEq)]
pub struct NoiseLog {
    /// The file read.
    pub path: PathBuf,
    /// Sample period (median step of `t`), s.
    pub dt: f64,
    /// Raw readings at stand-still.
    pub still: Vec<[f64; 3]>,
    /// Raw readings while moving.
    pub moving: Vec<[f64; 3]>,
}

/// Reads the segments of `spec` from the CSV log at `path`: a header line
/// of column names, then one line of numbers per sample. Only `t`, `phase`
/// (when a segment is a phase) and the force columns are read; other
/// columns may hold anything without a comma. Times must increase.
///
/// # Errors
/// The file cannot be read; a line has another number of fields than the
/// header, or a field read is not a finite number, or `t` does not
/// increase (naming the file, line and column); a column is missing; a
/// segment is shorter than [`MIN_STILL_ROWS`] / [`MIN_MOVING_ROWS`] or its
/// samples are not evenly spaced.
pub fn read_noise_log(path: &Path, spec: &LogSpec) -> Result<NoiseLog, TuneError> {
    let text = std::fs::read_to_string(path).map_err(|source| TuneError::Io {
        path: path.to_owned(),
        source,
    })?;
    parse_noise_log(path, &text, spec)
}

/// [`read_noise_log`] on the text of a file (`path` names it in errors).
///
/// # Errors
/// As [`read_noise_log`].
pub fn parse_noise_log(path: &Path, text: &str, spec: &LogSpec) -> Result<NoiseLog, TuneError> {
    let content = |message: String| TuneError::Content {
        path: path.to_owned(),
        message,
    };
    let mut lines = text.lines().enumerate();
    let header: Vec<&str> = match lines.next() {
        Some((_, h)) => h.split(',').map(str::trim).collect(),
        None => return Err(content("empty file: no header line".into())),
    };
    let find = |name: &str| {
        header.iter().position(|h| *h == name).ok_or_else(|| {
            content(format!(
                "line 1: no column `{name}` (the header has {})",
                header.join(",")
            ))
        })
    };
    let t_col = find("t")?;
    let needs_phase =
        matches!(spec.still, Segment::Phase(_)) || matches!(spec.moving, Segment::Phase(_));
    let phase_col = if needs_phase {
        Some(find("phase")?)
    } else {
        None
    };
    let mut f_cols = [0; 3];
    for (c, name) in f_cols.iter_mut().zip(&spec.force_columns) {
        *c = find(name)?;
    }
    let mut still = Vec::new();
    let mut moving = Vec::new();
    let mut times_still = Vec::new();
    let mut times_moving = Vec::new();
    let mut last_t: Option<f64> = None;
    for (i, line) in lines {
        let line_no = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        let bad = |column: usize, message: String| TuneError::Malformed {
            path: path.to_owned(),
            line: line_no,
            column,
            message,
        };
        if fields.len() != header.len() {
            return Err(bad(
                fields.len().min(header.len()) + 1,
                format!(
                    "{} fields, the header has {} columns",
                    fields.len(),
                    header.len()
                ),
            ));
        }
        let number = |col: usize| -> Result<f64, TuneError> {
            let raw = fields.get(col).map_or("", |s| s.trim());
            match raw.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                Ok(v) => Err(bad(
                    col + 1,
                    format!("column `{}` is {v}, not finite", header[col]),
                )),
                Err(_) => Err(bad(
                    col + 1,
                    format!("column `{}`: `{raw}` is not a number", header[col]),
                )),
            }
        };
        let t = number(t_col)?;
        if let Some(prev) = last_t
            && t <= prev
        {
            return Err(bad(
                t_col + 1,
                format!("column `t` = {t} s does not increase (previous line {prev} s)"),
            ));
        }
        last_t = Some(t);
        let phase = match phase_col {
            Some(c) => Some(number(c)?),
            None => None,
        };
        let in_seg = |s: Segment| match s {
            Segment::Phase(p) => phase.is_some_and(|v| v == p as f64),
            Segment::Time(a, b) => t >= a && t < b,
        };
        let (is_still, is_moving) = (in_seg(spec.still), in_seg(spec.moving));
        if is_still || is_moving {
            let f = [number(f_cols[0])?, number(f_cols[1])?, number(f_cols[2])?];
            if is_still {
                still.push(f);
                times_still.push(t);
            } else {
                moving.push(f);
                times_moving.push(t);
            }
        }
    }
    if still.len() < MIN_STILL_ROWS {
        return Err(content(format!(
            "the stand-still segment ({}) has {} rows, fewer than {MIN_STILL_ROWS}: record a longer rest \
             (tfa-contour --rest 10; on the robot a longer `bias = ... s` in the task file)",
            spec.still,
            still.len()
        )));
    }
    if moving.len() < MIN_MOVING_ROWS {
        return Err(content(format!(
            "the moving segment ({}) has {} rows, fewer than {MIN_MOVING_ROWS}",
            spec.moving,
            moving.len()
        )));
    }
    let dt = median_step(&times_still);
    for (name, times) in [("stand-still", &times_still), ("moving", &times_moving)] {
        let d = median_step(times);
        if !(d > 0.0 && (d - dt).abs() <= 0.01 * dt) {
            return Err(content(format!(
                "the {name} segment is sampled every {d} s, the stand-still every {dt} s"
            )));
        }
        let gaps = times.windows(2).filter(|w| w[1] - w[0] > 1.5 * dt).count();
        // A segment may be split (phase 0 before and after a pause); a few
        // gaps are joined, many mean the log is not evenly sampled.
        if gaps > 2 {
            return Err(content(format!(
                "the {name} segment has {gaps} gaps longer than 1.5 dt: not evenly sampled"
            )));
        }
    }
    Ok(NoiseLog {
        path: path.to_owned(),
        dt,
        still,
        moving,
    })
}

fn median_step(times: &[f64]) -> f64 {
    let mut d: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    if d.is_empty() {
        return f64::NAN;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

fn variance(x: &[f64]) -> f64 {
    let m = mean(x);
    x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (x.len() as f64 - 1.0)
}

/// One-sided Welch spectrum of `x` (sample period `dt`): segments of
/// [`WELCH_SEGMENT`] samples overlapping by half, each with its linear
/// trend removed and a Hann window. Returns `(frequency Hz, density
/// unit^2/Hz)` for the bins `0 ..= N/2`.
pub fn welch(x: &[f64], dt: f64) -> Vec<(f64, f64)> {
    let n = WELCH_SEGMENT;
    let window: Vec<f64> = (0..n)
        .map(|k| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / n as f64).cos())
        .collect();
    let w2: f64 = window.iter().map(|w| w * w).sum();
    let (cos, sin): (Vec<f64>, Vec<f64>) = (0..n)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            (a.cos(), a.sin())
        })
        .unzip();
    let mut psd = vec![0.0; n / 2 + 1];
    let mut segments = 0usize;
    let mut start = 0;
    let mut seg = vec![0.0; n];
    while start + n <= x.len() {
        let s = &x[start..start + n];
        // Least-squares line through the segment.
        let tm = (n as f64 - 1.0) / 2.0;
        let ym = mean(s);
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for (k, v) in s.iter().enumerate() {
            let d = k as f64 - tm;
            sxy += d * (v - ym);
            sxx += d * d;
        }
        let slope = sxy / sxx;
        for (k, (o, v)) in seg.iter_mut().zip(s).enumerate() {
            *o = (v - ym - slope * (k as f64 - tm)) * window[k];
        }
        for (b, p) in psd.iter_mut().enumerate() {
            let (mut re, mut im) = (0.0, 0.0);
            for (k, v) in seg.iter().enumerate() {
                let idx = (b * k) % n;
                re += v * cos[idx];
                im -= v * sin[idx];
            }
            let scale = if b == 0 || b == n / 2 { 1.0 } else { 2.0 };
            *p += scale * (re * re + im * im) * dt / w2;
        }
        segments += 1;
        start += n / 2;
    }
    let df = 1.0 / (n as f64 * dt);
    psd.iter()
        .enumerate()
        .map(|(b, p)| (b as f64 * df, p / segments.max(1) as f64))
        .collect()
}

/// What the log says about the sensor.
#[derive(Clone, Debug, PartialEq)]
pub struct NoiseEstimate {
    /// Sample period, s.
    pub dt: f64,
    /// Rows at stand-still and moving.
    pub rows: (usize, usize),
    /// Bias (stand-still mean) per channel, N.
    pub bias: [f64; 3],
    /// Noise standard deviation per channel at stand-still, N.
    pub std_still: [f64; 3],
    /// Noise standard deviation per channel while moving (second
    /// differences), N.
    pub std_moving: [f64; 3],
    /// Ratio of the stand-still spectrum's mean below `fs / 8` to its mean
    /// over the whole band, in-plane channels: 1 for white noise.
    pub colour: f64,
    /// The design noise density of a force component in the contact plane
    /// (the larger of stand-still and moving over x and y), N^2/Hz.
    pub density: f64,
    /// Median force magnitude while moving (bias removed), N.
    pub force: f64,
    /// Welch spectrum of the force magnitude while moving.
    pub magnitude_spectrum: Vec<(f64, f64)>,
}

/// Estimates the noise of `log` (see the module doc).
pub fn estimate_noise(log: &NoiseLog) -> NoiseEstimate {
    let chan = |rows: &[[f64; 3]], c: usize| rows.iter().map(|r| r[c]).collect::<Vec<f64>>();
    let mut bias = [0.0; 3];
    let mut std_still = [0.0; 3];
    let mut std_moving = [0.0; 3];
    let mut colour = 0.0;
    for c in 0..3 {
        let s = chan(&log.still, c);
        bias[c] = mean(&s);
        std_still[c] = variance(&s).sqrt();
        let m = chan(&log.moving, c);
        let d2: Vec<f64> = m.windows(3).map(|w| w[2] - 2.0 * w[1] + w[0]).collect();
        std_moving[c] = (variance(&d2) / 6.0).sqrt();
        if c < 2 && s.len() >= WELCH_SEGMENT {
            let p = welch(&s, log.dt);
            let all = mean(&p.iter().skip(1).map(|v| v.1).collect::<Vec<_>>());
            let low: Vec<f64> = p
                .iter()
                .skip(1)
                .take_while(|v| v.0 <= 1.0 / (8.0 * log.dt))
                .map(|v| v.1)
                .collect();
            colour = f64::max(colour, mean(&low) / all);
        }
    }
    if log.still.len() < WELCH_SEGMENT {
        colour = f64::NAN;
    }
    let var = (0..2)
        .map(|c| std_still[c].max(std_moving[c]).powi(2))
        .fold(0.0, f64::max);
    let density = 2.0 * var * log.dt;
    let mags: Vec<f64> = log
        .moving
        .iter()
        .map(|r| {
            ((r[0] - bias[0]).powi(2) + (r[1] - bias[1]).powi(2) + (r[2] - bias[2]).powi(2)).sqrt()
        })
        .collect();
    let mut sorted = mags.clone();
    sorted.sort_by(f64::total_cmp);
    let force = sorted[sorted.len() / 2];
    NoiseEstimate {
        dt: log.dt,
        rows: (log.still.len(), log.moving.len()),
        bias,
        std_still,
        std_moving,
        colour,
        density,
        force,
        magnitude_spectrum: welch(&mags, log.dt),
    }
}

/// The cut-off of the rule: the lowest frequency from which on the force
/// magnitude's spectrum while moving stays below `2 density` for three
/// bins (interpolated between the last bin above and the first below, on
/// the logarithm of the density; the first bin's frequency if the spectrum
/// is below from there on); `None` if it never does.
pub fn signal_cutoff(noise: &NoiseEstimate) -> Option<f64> {
    let thr = 2.0 * noise.density;
    let p = &noise.magnitude_spectrum;
    let k = (1..p.len().saturating_sub(3)).find(|&k| p[k..k + 3].iter().all(|v| v.1 < thr))?;
    let (f0, p0) = p[k - 1];
    let (f1, p1) = p[k];
    if k == 1 || p0 < thr {
        // Below the noise from the first bin on: no signal the spectrum
        // resolves; the lowest resolved frequency.
        return Some(f1);
    }
    let a = (p0.ln() - thr.ln()) / (p0.ln() - p1.ln());
    Some(f0 + a * (f1 - f0))
}

/// The analog Butterworth low-pass of `order` (0: none) and cut-off `wc`
/// rad/s at `s`.
pub fn butterworth(s: Complex<f64>, order: usize, wc: f64) -> Complex<f64> {
    let mut h = Complex::new(1.0, 0.0);
    for k in 1..=order {
        let a = std::f64::consts::PI * (2 * k + order - 1) as f64 / (2 * order) as f64;
        let p = Complex::new(a.cos(), a.sin());
        h /= s / wc - p;
    }
    h
}

/// One measurement row's loop, for the predictions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RowModel {
    /// Noise density of the row's measured output, unit^2/Hz.
    pub density: f64,
    /// `J_z,xu`: measured-output units per unit of the uncertainty.
    pub jacobian: f64,
    /// The controller's gain on the same measured output when its feedback
    /// moves what the sensor sees (the force row's K2); 0 when it does not
    /// (the angle row in scenario 2: `{tf}` turns, the sensor does not).
    pub k: f64,
}

/// Predicted standard deviations of one row's signals at stand-still.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RowNoise {
    /// The prefiltered measurement, output units.
    pub measured: f64,
    /// The estimate `xhat_u`, uncertainty units.
    pub estimate: f64,
    /// Its rate `xhat_u_dot`, uncertainty units per s.
    pub rate: f64,
}

/// The prefilter and the estimator gain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tuning {
    /// Prefilter order (Butterworth; 0: none).
    pub order: usize,
    /// Prefilter cut-off, Hz.
    pub cutoff_hz: f64,
    /// Estimator gain, 1/s.
    pub l: f64,
}

impl Tuning {
    /// The rule's gain for a cut-off and a damping of the estimator's loop
    /// behind a first-order prefilter: `L = wc / (4 zeta^2)`.
    pub fn from_cutoff(order: usize, cutoff_hz: f64, zeta: f64) -> Self {
        Self {
            order,
            cutoff_hz,
            l: 2.0 * std::f64::consts::PI * cutoff_hz / (4.0 * zeta * zeta),
        }
    }

    /// Damping of the loop `L/s * wc/(s + wc)`: `sqrt(wc / L) / 2`.
    pub fn damping(&self) -> f64 {
        (2.0 * std::f64::consts::PI * self.cutoff_hz / self.l).sqrt() / 2.0
    }

    /// The predicted noise of `row` at stand-still (`dt` the sample
    /// period: the integrals run to the Nyquist frequency). Transfer
    /// functions from the sensor noise `n` (F the prefilter, K the row's
    /// controller gain): the measured output relative to the truth
    /// `F (s + K) / (s + K F)`, the estimate's error `L / (s + L)` times
    /// that, the rate `L s / (s + L)` times that; both divided by the
    /// Jacobian.
    pub fn predict(&self, row: &RowModel, dt: f64) -> RowNoise {
        let wc = 2.0 * std::f64::consts::PI * self.cutoff_hz;
        let l = self.l;
        let nyq = 0.5 / dt;
        // Log-spaced trapezoid from 1e-5 Hz to Nyquist.
        let n = 20_000;
        let (lo, hi) = (1e-5f64.ln(), nyq.ln());
        let mut acc = [0.0; 3];
        let mut prev: Option<(f64, [f64; 3])> = None;
        for i in 0..=n {
            let f = (lo + (hi - lo) * i as f64 / n as f64).exp();
            let s = Complex::new(0.0, 2.0 * std::f64::consts::PI * f);
            let fl = butterworth(s, self.order, wc);
            let hz = fl * (s + row.k) / (s + fl * row.k);
            let he = hz * l / (s + l);
            let hr = hz * s * l / (s + l);
            let v = [hz.norm_sqr(), he.norm_sqr(), hr.norm_sqr()];
            if let Some((f0, v0)) = prev {
                for j in 0..3 {
                    acc[j] += 0.5 * (v[j] + v0[j]) * (f - f0);
                }
            }
            prev = Some((f, v));
        }
        let g = row.density;
        RowNoise {
            measured: (g * acc[0]).sqrt(),
            estimate: (g * acc[1]).sqrt() / row.jacobian.abs(),
            rate: (g * acc[2]).sqrt() / row.jacobian.abs(),
        }
    }

    /// Phase margin, degrees, of the loop the rejection closes through the
    /// prefilter: `F(s) ((K + L) s + K L) / s^2` (K the row's controller
    /// gain; `K = 0` leaves the estimator's own loop `F L / s`), with a
    /// transport delay `delay` s; `None` if the loop gain never crosses 1
    /// below 1000 rad/s.
    pub fn phase_margin(&self, k: f64, delay: f64) -> Option<f64> {
        let wc = 2.0 * std::f64::consts::PI * self.cutoff_hz;
        let gain = |w: f64| {
            let s = Complex::new(0.0, w);
            butterworth(s, self.order, wc) * (s * (k + self.l) + k * self.l) / (s * s)
                * Complex::from_polar(1.0, -w * delay)
        };
        // The loop gain falls with frequency: bisect |G| = 1 on log w.
        let (mut a, mut b) = (1e-3f64, 1e3f64);
        if gain(a).norm() < 1.0 || gain(b).norm() > 1.0 {
            return None;
        }
        for _ in 0..100 {
            let m = (a * b).sqrt();
            if gain(m).norm() > 1.0 {
                a = m;
            } else {
                b = m;
            }
        }
        // The phase unwrapped: each factor's argument is continuous along
        // the imaginary axis (the poles lie left of it).
        let w = a;
        let s = Complex::new(0.0, w);
        let mut phase = (s * (k + self.l) + k * self.l).arg() - std::f64::consts::PI - w * delay;
        for j in 1..=self.order {
            let ang =
                std::f64::consts::PI * (2 * j + self.order - 1) as f64 / (2 * self.order) as f64;
            phase -= (s / wc - Complex::new(ang.cos(), ang.sin())).arg();
        }
        Some(180.0 + phase.to_degrees())
    }

    /// The gain at which [`phase_margin`](Self::phase_margin) with `k` and
    /// `delay` reaches zero: the rejection loop's stability limit for this
    /// prefilter, 1/s (bisection on the logarithm of L over [0.01, 1e4];
    /// `None` if the margin stays positive).
    pub fn stability_limit(&self, k: f64, delay: f64) -> Option<f64> {
        let pm = |l: f64| Tuning { l, ..*self }.phase_margin(k, delay).unwrap_or(-1.0);
        let (mut a, mut b) = (0.01f64, 1e4f64);
        if pm(b) > 0.0 || pm(a) <= 0.0 {
            return None;
        }
        for _ in 0..60 {
            let m = (a * b).sqrt();
            if pm(m) > 0.0 {
                a = m;
            } else {
                b = m;
            }
        }
        Some(a)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A first-order prefilter alone has noise bandwidth `pi/2 f_c`; the
    /// cascade with the estimator's first-order loop passes
    /// `G wc L / (4 (wc + L))`, the rate `G wc^2 L^2 / (4 (wc + L))`: the
    /// numerical integral matches the closed forms to 0.5 %.
    #[test]
    fn predictions_match_the_closed_forms_without_feedback() {
        let t = Tuning {
            order: 1,
            cutoff_hz: 1.0,
            l: 3.0,
        };
        let g = 2.25e-4;
        let p = t.predict(
            &RowModel {
                density: g,
                jacobian: 1.0,
                k: 0.0,
            },
            0.005,
        );
        let wc = 2.0 * std::f64::consts::PI;
        let want_m = (g * std::f64::consts::FRAC_PI_2 * 1.0).sqrt();
        let want_e = (g * wc * 3.0 / (4.0 * (wc + 3.0))).sqrt();
        let want_r = (g * wc * wc * 9.0 / (4.0 * (wc + 3.0))).sqrt();
        for (got, want) in [(p.measured, want_m), (p.estimate, want_e), (p.rate, want_r)] {
            assert!((got / want - 1.0).abs() < 5e-3, "{got} vs {want}");
        }
    }

    /// `zeta = 1/sqrt(2)` gives `L = pi f_c` and the loop `F L / s` its
    /// classic 65.5 degree margin; twice the gain halves `zeta^2`.
    #[test]
    fn the_damping_rule_and_its_margin() {
        let t = Tuning::from_cutoff(1, 1.0, std::f64::consts::FRAC_1_SQRT_2);
        assert!((t.l - std::f64::consts::PI).abs() < 1e-12);
        assert!((t.damping() - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
        let pm = t.phase_margin(0.0, 0.0).unwrap();
        assert!((pm - 65.53).abs() < 0.05, "{pm}");
        let t2 = Tuning { l: 2.0 * t.l, ..t };
        assert!((t2.damping() - 0.5).abs() < 1e-12);
        assert!(t2.phase_margin(0.0, 0.0).unwrap() < pm - 10.0);
    }

    fn log_text(rows: usize, extra: &str) -> String {
        let mut s = String::from("t,phase,fs_x,fs_y,fs_z\n");
        for k in 0..rows {
            let phase = if k < rows / 2 { 0 } else { 3 };
            s.push_str(&format!("{},{phase},0.1,0.2,0.3\n", k as f64 * 0.005));
        }
        s.push_str(extra);
        s
    }

    #[test]
    fn malformed_logs_name_file_line_and_column() {
        let p = Path::new("noise.csv");
        let spec = LogSpec::default();
        let e = parse_noise_log(p, "t,phase,fs_x,fs_y\n", &spec).unwrap_err();
        assert!(
            e.to_string()
                .contains("noise.csv: line 1: no column `fs_z`"),
            "{e}"
        );
        let text = log_text(10, "1.0,3,0.1,abc,0.3\n");
        let e = parse_noise_log(p, &text, &spec).unwrap_err();
        assert_eq!(
            e.to_string(),
            "noise.csv:12:4: column `fs_y`: `abc` is not a number"
        );
        let e = parse_noise_log(p, &log_text(10, "1.0,3,0.1\n"), &spec).unwrap_err();
        assert!(e.to_string().starts_with("noise.csv:12:4: 3 fields"), "{e}");
        let e = parse_noise_log(p, &log_text(10, "1.0,3,NaN,0,0\n"), &spec).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("noise.csv:12:3: column `fs_x` is NaN"),
            "{e}"
        );
        let e = parse_noise_log(p, &log_text(10, "0.01,3,0,0,0\n"), &spec).unwrap_err();
        assert!(
            e.to_string().starts_with("noise.csv:12:1: column `t`"),
            "{e}"
        );
        let e = parse_noise_log(p, &log_text(100, ""), &spec).unwrap_err();
        assert!(e.to_string().contains("50 rows, fewer than 200"), "{e}");
        assert!(parse_noise_log(p, &log_text(2 * MIN_MOVING_ROWS, ""), &spec).is_ok());
    }

    /// White noise of known variance: the stand-still and the
    /// second-difference estimates find it (to 5 %) under a slow large
    /// signal; the Welch spectrum's level is `2 var dt` and flat.
    #[test]
    fn noise_estimates_recover_white_noise_under_a_signal() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let nd = Normal::new(0.0, 0.2).unwrap();
        let dt = 0.005;
        let still: Vec<[f64; 3]> = (0..4000)
            .map(|_| {
                [
                    1.0 + nd.sample(&mut rng),
                    nd.sample(&mut rng),
                    nd.sample(&mut rng),
                ]
            })
            .collect();
        let moving: Vec<[f64; 3]> = (0..8000)
            .map(|k| {
                let a = 0.6 * k as f64 * dt;
                [
                    1.0 + 10.0 * a.cos() + nd.sample(&mut rng),
                    10.0 * a.sin() + nd.sample(&mut rng),
                    nd.sample(&mut rng),
                ]
            })
            .collect();
        let log = NoiseLog {
            path: "x".into(),
            dt,
            still,
            moving,
        };
        let n = estimate_noise(&log);
        for c in 0..3 {
            assert!(
                (n.std_still[c] / 0.2 - 1.0).abs() < 0.05,
                "{:?}",
                n.std_still
            );
            assert!(
                (n.std_moving[c] / 0.2 - 1.0).abs() < 0.05,
                "{:?}",
                n.std_moving
            );
        }
        assert!((n.bias[0] - 1.0).abs() < 0.02);
        assert!((n.force - 10.0).abs() < 0.1, "{}", n.force);
        assert!((n.colour - 1.0).abs() < 0.25, "{}", n.colour);
        let want = 2.0 * 0.04 * dt;
        assert!(
            (n.density / want - 1.0).abs() < 0.1,
            "{} vs {want}",
            n.density
        );
        // A constant-magnitude force: no signal above the first bins.
        let fc = signal_cutoff(&n).unwrap();
        assert!(fc < 0.6, "{fc}");
    }
}
