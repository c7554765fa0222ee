//! Issue 16 item 3: estimator tuning from a noise log (`tfa-tune`,
//! docs/tuning.md), checked on the simulator. A noise log is recorded as a
//! user would (10 s standing, then one revolution of the complex contour
//! without rejection, the noise and bias of experiments 2 and 3), the rule
//! suggests the prefilter cut-off and `L` from it, and runs at the
//! suggested gains and at twice them, at the five seeds, are compared with
//! the predictions. Tolerances are stated at each assertion; the figures
//! are printed (`cargo test --release -p tfa-tests --test estimator_tuning
//! -- --nocapture`).

use std::f64::consts::FRAC_1_SQRT_2;
use std::sync::OnceLock;

use tfa_examples::paper_experiments::{NOISE_STD, SEEDS, SENSOR_BIAS};
use tfa_examples::tuning::{LogSpec, RowNoise, Tuning, read_noise_log};
use tfa_examples::tuning_check::{self as tc, ContourRows, Following, Suggestion, TuningCheck};

struct Checked {
    dir: tempfile::TempDir,
    suggestion: Suggestion,
    rows: ContourRows,
    suggested: TuningCheck,
    twice: TuningCheck,
}

/// Modelled stiffness and the force row's K2 of the contour task.
const K_STIFF: f64 = 2500.0;
const K2: f64 = 5.0;
/// The simulated robot's delay (one tick, a half tick of hold, 4 ms lag).
const DELAY: f64 = 0.0115;

fn checked() -> &'static Checked {
    static C: OnceLock<Checked> = OnceLock::new();
    C.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let log = dir.path().join("noise.csv");
        tc::record(SEEDS[0], &log).unwrap_or_else(|e| panic!("{e}"));
        let suggestion = tc::suggest(&log, FRAC_1_SQRT_2).unwrap_or_else(|e| panic!("{e}"));
        // The check's runs stand and follow at f_d = 10 N.
        let rows = ContourRows::new(&suggestion.noise, 10.0, K_STIFF, K2, 0.0);
        let dt = suggestion.noise.dt;
        let t1 = suggestion.tuning;
        let t2 = Tuning {
            l: 2.0 * t1.l,
            ..t1
        };
        let suggested = tc::check(&t1, &rows, dt, &SEEDS).unwrap_or_else(|e| panic!("{e}"));
        let twice = tc::check(&t2, &rows, dt, &SEEDS).unwrap_or_else(|e| panic!("{e}"));
        Checked {
            dir,
            suggestion,
            rows,
            suggested,
            twice,
        }
    })
}

/// The noise the log gives is the simulator's: per channel within 5 % at
/// stand-still and while moving (the second-difference estimate under the
/// turning contact force), the bias within 0.02 N; the noise is white.
#[test]
fn the_noise_log_gives_the_sensors_noise() {
    let n = &checked().suggestion.noise;
    println!(
        "standing {:?} N, moving {:?} N, bias {:?} N, colour {:.2}, G = {:.3e} N^2/Hz",
        n.std_still, n.std_moving, n.bias, n.colour, n.density
    );
    for c in 0..3 {
        assert!(
            (n.std_still[c] / NOISE_STD[c] - 1.0).abs() < 0.05,
            "{c}: {n:?}"
        );
        assert!(
            (n.std_moving[c] / NOISE_STD[c] - 1.0).abs() < 0.05,
            "{c}: {n:?}"
        );
        assert!(
            (n.bias[c] - SENSOR_BIAS[c]).abs() < 0.02,
            "{c}: {:?}",
            n.bias
        );
    }
    assert!((n.colour - 1.0).abs() < 0.15, "{}", n.colour);
    // G = 2 sigma^2 dt with the in-plane sigma, within 10 %.
    let want = 2.0 * NOISE_STD[0].powi(2) * n.dt;
    assert!(
        (n.density / want - 1.0).abs() < 0.1,
        "{} vs {want}",
        n.density
    );
}

/// The rule: the cut-off is where the moving force magnitude's spectrum
/// meets twice the noise density (the bins below it are above, the three
/// after it below), and `L = pi f_c`.
#[test]
fn the_suggestion_follows_the_rule() {
    let s = &checked().suggestion;
    let fc = s.tuning.cutoff_hz;
    println!("cut-off {fc:.3} Hz, L = {:.2} 1/s", s.tuning.l);
    assert!((s.tuning.l - std::f64::consts::PI * fc).abs() < 1e-12);
    let thr = 2.0 * s.noise.density;
    let p = &s.noise.magnitude_spectrum;
    let k = p.iter().position(|b| b.0 > fc).unwrap_or(p.len());
    assert!(k >= 2 && k + 3 <= p.len(), "{fc}");
    assert!(p[k - 1].1 >= thr, "bin {} below the threshold", p[k - 1].0);
    assert!(p[k..k + 3].iter().all(|b| b.1 < thr));
}

fn within(label: &str, got: &[f64], predicted: f64, median_tol: f64, seed_tol: f64) {
    let mut v = got.to_vec();
    v.sort_by(f64::total_cmp);
    let median = v[v.len() / 2];
    println!(
        "{label}: predicted {predicted:.4e}, measured median {median:.4e} ({:+.1} %), range {:.4e} .. {:.4e}",
        100.0 * (median / predicted - 1.0),
        v[0],
        v[v.len() - 1]
    );
    assert!(
        (median / predicted - 1.0).abs() < median_tol,
        "{label}: median {median} vs {predicted}"
    );
    for g in got {
        assert!(
            (g / predicted - 1.0).abs() < seed_tol,
            "{label}: seed value {g} vs {predicted}"
        );
    }
}

type Pick = fn(&(RowNoise, RowNoise)) -> f64;
const QUANTITIES: [(&str, Pick); 4] = [
    ("xhat_u1", |r| r.0.estimate),
    ("xhat_u1_dot", |r| r.0.rate),
    ("xhat_u2", |r| r.1.estimate),
    ("xhat_u2_dot", |r| r.1.rate),
];

/// Standing in contact (the window of `tc::STILL_WINDOW`), the noise on
/// both estimates and both rates is as predicted: the median over the five
/// seeds within 8 %, every seed within 12 %, at the suggested gains and at
/// twice them.
#[test]
fn the_estimate_noise_is_as_predicted() {
    let c = checked();
    for (label, check) in [("suggested", &c.suggested), ("twice", &c.twice)] {
        for (name, pick) in QUANTITIES {
            let got: Vec<f64> = check.still.iter().map(|s| pick(&s.rows)).collect();
            within(
                &format!("{label} {name}"),
                &got,
                pick(&check.predicted),
                0.08,
                0.12,
            );
        }
    }
}

/// Twice the gain is worse in the way the rule states: the noise on the
/// disturbance estimates (the rates) rises by at least 1.5 times, by the
/// predicted factor within 8 % (medians), and the rejection loop's phase
/// margin falls by at least 8 degrees (alone and with K2). Both keep
/// contact at every seed on the complex contour.
#[test]
fn twice_the_gain_is_noisier_and_less_damped() {
    let c = checked();
    let med =
        |t: &TuningCheck, pick: Pick| t.spread(|s| pick(&s.rows)).map_or(f64::NAN, |s| s.median);
    for (name, pick) in [QUANTITIES[1], QUANTITIES[3]] {
        let measured = med(&c.twice, pick) / med(&c.suggested, pick);
        let predicted = pick(&c.twice.predicted) / pick(&c.suggested.predicted);
        println!("{name}: twice / suggested measured {measured:.3}, predicted {predicted:.3}");
        assert!(measured > 1.5, "{name}: {measured}");
        assert!(
            (measured / predicted - 1.0).abs() < 0.08,
            "{name}: {measured} vs {predicted}"
        );
    }
    for k in [0.0, K2] {
        let pm1 = c
            .suggested
            .tuning
            .phase_margin(k, DELAY)
            .unwrap_or(f64::NAN);
        let pm2 = c.twice.tuning.phase_margin(k, DELAY).unwrap_or(f64::NAN);
        println!("phase margin (K = {k}): suggested {pm1:.1}°, twice {pm2:.1}°");
        assert!(pm2 < pm1 - 8.0, "{pm1} vs {pm2}");
        assert!(pm2 > 0.0);
    }
    for (label, t) in [("suggested", &c.suggested), ("twice", &c.twice)] {
        println!(
            "{label}: following force error RMS {}, peak {}",
            tc::following_text(&t.following, Following::rms),
            tc::following_text(&t.following, Following::peak)
        );
        assert!(
            t.following.iter().all(|f| f.rms().is_some()),
            "{label}: {:?}",
            t.following
        );
    }
    // The angle row's prediction does not depend on the rows' K here
    // (scenario 2), the force row's does.
    assert_eq!(c.rows.angle.k, 0.0);
    assert_eq!(c.rows.force.k, K2);
}

/// The predicted stability limit of the rejection loop (phase margin zero
/// with K2 and the robot's delay) is where the simulated loop breaks: at
/// 0.8 times it every seed completes with an RMS force error below 0.2 N,
/// at 1.2 times it the loop oscillates: the median RMS above 1 N (or
/// contact lost).
#[test]
fn the_stability_limit_is_where_the_loop_breaks() {
    let c = checked();
    let t = c.suggested.tuning;
    let l_max = t.stability_limit(K2, DELAY).unwrap_or(f64::NAN);
    println!("predicted stability limit L = {l_max:.2} 1/s");
    assert!(l_max > 2.0 * t.l, "{l_max}");
    let below = tc::following(
        &Tuning {
            l: 0.8 * l_max,
            ..t
        },
        &SEEDS,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let above = tc::following(
        &Tuning {
            l: 1.2 * l_max,
            ..t
        },
        &SEEDS,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    println!(
        "0.8 x: {}; 1.2 x: {}",
        tc::following_text(&below, Following::rms),
        tc::following_text(&above, Following::rms)
    );
    assert!(
        below.iter().all(|f| f.rms().is_some_and(|r| r < 0.2)),
        "{below:?}"
    );
    let mut rms: Vec<f64> = above
        .iter()
        .map(|f| f.rms().unwrap_or(f64::INFINITY))
        .collect();
    rms.sort_by(f64::total_cmp);
    assert!(rms[rms.len() / 2] > 1.0, "{above:?}");
}

/// The recorded log read back with a corrupted field: the error names the
/// file, the line and the column.
#[test]
fn a_corrupted_log_names_file_line_and_column() {
    let c = checked();
    let path = c.dir.path().join("noise.csv");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut fields: Vec<String> = lines[100].split(',').map(str::to_owned).collect();
    // fs_y is the 16th column of the contour log.
    fields[15] = "0.1x".into();
    lines[100] = fields.join(",");
    let bad = c.dir.path().join("bad.csv");
    std::fs::write(&bad, lines.join("\n")).unwrap_or_else(|e| panic!("{e}"));
    let e = match read_noise_log(&bad, &LogSpec::default()) {
        Ok(_) => panic!("a corrupted log was read"),
        Err(e) => e.to_string(),
    };
    println!("{e}");
    assert!(
        e.contains("bad.csv:101:16: column `fs_y`: `0.1x` is not a number"),
        "{e}"
    );
}
