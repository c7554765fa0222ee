//! The paper's experiments on the simulator (issue 5's acceptance checks,
//! and issue 16's: the rolling eccentricity's kinematics, windows and lost
//! contact, five seeds, top speeds by bisection, the prefilter's lag), with
//! the generated controller; one check runs the interpreted one beside it. Tolerances are stated at each assertion; every figure is printed
//! (`cargo test --release -p tfa-tests --test contour_experiments -- --nocapture`).

use std::sync::OnceLock;

use tfa_examples::control::{Backend, Scenario};
use tfa_examples::paper_experiments::{
    self as experiments, Exp1, Exp2, Exp3, Windowed, no_tweak, std_dev,
};
use tfa_examples::sequence::Rejection;
use tfa_examples::simulated_run::{CellConfig, ContourSpec, RunConfig, StopCause};

fn exp1() -> &'static Exp1 {
    static E: OnceLock<Exp1> = OnceLock::new();
    E.get_or_init(|| {
        experiments::exp1(Backend::Generated, &no_tweak).unwrap_or_else(|e| panic!("{e}"))
    })
}

/// Experiment 2 at the five seeds of [`experiments::SEEDS`].
fn exp2() -> &'static Exp2 {
    static E: OnceLock<Exp2> = OnceLock::new();
    E.get_or_init(|| {
        experiments::exp2(Backend::Generated, &no_tweak, &experiments::SEEDS)
            .unwrap_or_else(|e| panic!("{e}"))
    })
}

/// Experiment 3 at the five seeds of [`experiments::SEEDS`].
fn exp3() -> &'static Exp3 {
    static E: OnceLock<Exp3> = OnceLock::new();
    E.get_or_init(|| {
        experiments::exp3(
            Backend::Generated,
            &no_tweak,
            &experiments::SEEDS,
            &mut |_, _| {},
        )
        .unwrap_or_else(|e| panic!("{e}"))
    })
}

#[test]
fn exp1_scenario1_steady_state_matches_the_exact_relation() {
    let p = exp1().paper_point;
    println!(
        "exp 1, scenario 1, no rejection: simulated {:.4} N, exact with the robot's {:.1} ms delay {:.4} N (delta {:.4} rad), exact for an ideal robot {:.4} N, eq. 33 {:.4} N",
        p.simulated,
        1e3 * p.t_delay,
        p.exact,
        p.delta,
        p.ideal,
        p.eq33
    );
    // The figures for the paper's case.
    assert!((p.ideal - 4.42).abs() < 0.01, "exact {}", p.ideal);
    assert!((p.eq33 - 4.10).abs() < 0.01, "eq. 33 {}", p.eq33);
    assert!(
        p.relative_error().abs() <= 0.03,
        "{:+.2} %",
        100.0 * p.relative_error()
    );
}

#[test]
fn exp1_scenario1_with_an_ideal_robot_matches_the_delay_free_relation() {
    // No transport delay, no lag, 1 kHz: only the zero-order hold of half a
    // millisecond is left between command and motion.
    let mut c = RunConfig {
        scenario: Scenario::One,
        dt: 0.001,
        cell: CellConfig {
            contour: ContourSpec::Circle { r_eff: 0.065 },
            ..CellConfig::default()
        },
        ..RunConfig::default()
    };
    c.cell.robot.delay_ticks = 0;
    c.cell.robot.time_constant = 0.0;
    c.sequence.v_d = 0.04;
    let p = experiments::steady_point(&c, Backend::Generated).unwrap_or_else(|e| panic!("{e}"));
    let rel = (p.simulated - p.ideal) / p.ideal;
    println!(
        "ideal robot at 1 kHz: simulated {:.4} N, exact (no delay) {:.4} N ({:+.2} %)",
        p.simulated,
        p.ideal,
        100.0 * rel
    );
    assert!(rel.abs() <= 0.03, "{rel}");
}

#[test]
fn exp1_scenario1_rejecting_d1_removes_the_error_then_stops_at_the_wrist_limit() {
    let s1 = &exp1().s1;
    let before = s1.before.unwrap_or_else(|| panic!("no steady window"));
    let after = s1
        .after
        .unwrap_or_else(|| panic!("no window after rejection"));
    println!(
        "exp 1, s1: before {:.3} N, with d1 mean {:.4} N max |e| {:.4} N over {} ticks; {:?}, {:.3} rev",
        before.mean, after.mean, after.max_abs, after.n, s1.result.stop, s1.result.revolutions
    );
    assert!(after.n >= 100, "window too short: {} ticks", after.n);
    // What is left comes from the robot's command delay (about 0.15 N).
    assert!(after.mean.abs() < 0.2, "{}", after.mean);
    assert!(after.max_abs < 0.3, "{}", after.max_abs);
    match &s1.result.stop {
        Some(StopCause::JointLimit { joint, .. }) => assert_eq!(joint, "wrist_3_joint"),
        other => panic!("expected the wrist limit, got {other:?}"),
    }
    // The wrist turns with {tf}: the limit comes within about one revolution.
    let rev = s1.result.revolutions;
    assert!((0.6..=1.1).contains(&rev), "{rev} revolutions");
    // The last command logged is zero (a safe stop).
    let last = s1.result.rows.last().map(|r| r.u).unwrap_or([1.0; 6]);
    assert_eq!(last, [0.0; 6]);
}

#[test]
fn exp1_scenario2_completes_three_revolutions() {
    let s2 = &exp1().s2;
    println!(
        "exp 1, s2: {:?}, {:.3} rev, after {:?}",
        s2.result.stop, s2.result.revolutions, s2.after
    );
    assert!(s2.result.stop.is_none(), "{:?}", s2.result.stop);
    assert!(s2.result.revolutions >= 3.0, "{}", s2.result.revolutions);
}

#[test]
fn exact_steady_state_holds_over_other_parameter_sets() {
    let pts =
        experiments::steady_sweep(Backend::Generated, &no_tweak).unwrap_or_else(|e| panic!("{e}"));
    assert!(pts.len() >= 5);
    let mut max_delta: f64 = 0.0;
    for p in &pts {
        println!(
            "v_d {:.3} K1 {} K2 {} R_eff {} K_stiff {}: delta {:.4}, exact {:.4} N, simulated {:.4} N ({:+.2} %), eq. 33 {:.4} N",
            p.v_d,
            p.k1,
            p.k2,
            p.r_eff,
            p.k_stiff,
            p.delta,
            p.exact,
            p.simulated,
            100.0 * p.relative_error(),
            p.eq33
        );
        assert!(p.relative_error().abs() <= 0.03, "{p:?}");
        max_delta = max_delta.max(p.delta);
    }
    assert!(
        max_delta >= 0.29,
        "misalignments up to 0.3 rad: max {max_delta}"
    );
}

#[test]
fn exp2_over_five_seeds_d1_d2_cuts_the_rms_and_the_ripple_left_by_d1() {
    let e = exp2();
    assert_eq!(e.seeds, experiments::SEEDS);
    assert_eq!(e.runs.len(), 3 * experiments::SEEDS.len());
    // Ticks in the window [10, 46] s at 200 Hz, both ends included.
    let ticks = 7201;
    for &seed in &e.seeds {
        let run = |rej| {
            e.of(rej)
                .find(|r| r.seed == seed)
                .unwrap_or_else(|| panic!("seed {seed}: no {rej} run"))
        };
        let (none, d1, both) = (
            run(Rejection::None),
            run(Rejection::D1),
            run(Rejection::D1D2),
        );
        for r in [d1, both] {
            // With rejection the force stays far from the 1 N contact
            // threshold: every seed keeps contact over the whole window.
            assert!(
                r.result.stop.is_none(),
                "seed {seed} {}: {:?}",
                r.rejection,
                r.result.stop
            );
            assert!(r.result.revolutions >= 3.0, "{}", r.result.revolutions);
            assert_eq!(r.error.window, (experiments::EXP2_WINDOW_START, 46.0));
            let n = r.error.stats.map_or(0, |s| s.n);
            assert_eq!(n, ticks, "seed {seed} {}: the whole window", r.rejection);
        }
        let (s1, s2) = (
            d1.error.stats.unwrap_or_else(|| panic!("d1")),
            both.error.stats.unwrap_or_else(|| panic!("d1+d2")),
        );
        println!(
            "seed {seed}: none {}, d1 RMS {:.3} N (mean {:.3}, std {:.3}), d1+d2 RMS {:.3} N (mean {:.3}, std {:.3})",
            none.error
                .stats
                .map_or(none.error.missing_text(), |s| format!("RMS {:.3} N", s.rms)),
            s1.rms,
            s1.mean,
            std_dev(&s1),
            s2.rms,
            s2.mean,
            std_dev(&s2)
        );
        // "none" runs 7 N below f_d with a 2 N sinusoid: it may lose
        // contact; then it is reported as such, never as a truncated RMS.
        match (&none.error.stats, &none.result.stop) {
            (Some(s), None) => {
                assert_eq!(s.n, ticks);
                assert!(
                    s1.rms < s.rms,
                    "d1 lowers the error: {} vs {}",
                    s1.rms,
                    s.rms
                );
            }
            (None, Some(StopCause::ContactLost { t })) => {
                assert!(*t < 46.0, "{t}");
                assert_eq!(none.error.stop, none.result.stop);
                assert!(none.error.missing_text().contains("contact lost at t = "));
            }
            other => panic!("seed {seed}, none: {other:?}"),
        }
        // d2 removes the constant offset the prefilter's lag leaves with
        // d1 (about 2.2 N) ...
        assert!(s1.mean > 1.5, "{}", s1.mean);
        assert!(s2.mean.abs() < 0.05, "{}", s2.mean);
        assert!(s2.rms <= 0.25 * s1.rms, "{} vs {}", s2.rms, s1.rms);
        // ... and also cuts the sinusoid itself (its standard deviation).
        assert!(
            std_dev(&s2) <= 0.7 * std_dev(&s1),
            "{} vs {}",
            std_dev(&s2),
            std_dev(&s1)
        );
    }
    let red = e.reduction(|s| s.rms).unwrap_or_else(|| panic!("no RMS"));
    let std_red = e.reduction(std_dev).unwrap_or_else(|| panic!("no std"));
    println!("d1 -> d1+d2 over five seeds: RMS {red:?}, std {std_red:?}");
    assert_eq!((red.n, std_red.n), (5, 5));
}

#[test]
fn a_run_that_loses_contact_reports_the_loss_not_a_truncated_rms() {
    // Experiment 2 without rejection at f_d = 6 N: the 7 N steady error of
    // the lagged force direction pulls the roller off the contour.
    let c = experiments::exp2_config(Rejection::None, &|c: &mut RunConfig| c.sequence.f_d = 6.0);
    let r = experiments::run_with(&c, Backend::Generated).unwrap_or_else(|e| panic!("{e}"));
    let t_lost = match r.stop {
        Some(StopCause::ContactLost { t }) => t,
        ref other => panic!("{other:?}"),
    };
    let w = Windowed::of(&r, 0.0, c.duration, |row| row.force_error);
    println!("{}", w.missing_text());
    assert!(t_lost < c.duration);
    assert_eq!(w.window, (0.0, c.duration));
    assert!(w.stats.is_none(), "{:?}", w.stats);
    assert_eq!(w.stop, r.stop);
    assert!(
        w.missing_text()
            .starts_with(&format!("contact lost at t = {t_lost:.3} s")),
        "{}",
        w.missing_text()
    );
    // A window that ends before the loss is whole, and reported.
    let early = Windowed::of(&r, 0.0, t_lost - 0.5, |row| row.force_error);
    assert!(early.stop.is_none() && early.stats.is_some_and(|s| s.n > 0));
}

#[test]
fn exp2_rolling_eccentricity_ripples_at_s_dot_over_r() {
    let rr = experiments::rolling_ripple(Backend::Generated, &no_tweak)
        .unwrap_or_else(|e| panic!("{e}"));
    println!(
        "ripple {:.4} rad/s, amplitude {:.3} N; s_dot / r {:.4} rad/s (s_dot {:.4} m/s); without the normal's turn {:.4} rad/s",
        rr.measured, rr.amplitude, rr.expected, rr.s_dot, rr.without_normal_turn
    );
    // The offset turns against the contact normal at s_dot / r (rolling
    // without slip, the normal's own turn included): within 1 %.
    assert!(
        (rr.measured / rr.expected - 1.0).abs() <= 0.01,
        "{} vs {}",
        rr.measured,
        rr.expected
    );
    // Leaving out the normal's turn would put it 24 % lower.
    assert!(rr.without_normal_turn < 0.8 * rr.expected);
    assert!((rr.measured - rr.without_normal_turn).abs() > 0.5);
    // The contact point runs at v_d R / (R + r - penetration).
    assert!(
        (rr.s_dot - 0.04 * 0.0525 / 0.0610).abs() < 0.0005,
        "{}",
        rr.s_dot
    );
    assert!(rr.amplitude > 0.2, "{}", rr.amplitude);
}

#[test]
fn the_prefilter_lag_of_the_force_direction_predicts_the_offset_left_by_d1() {
    let (one, per_seed) =
        experiments::filter_lags(Some(exp1()), exp2(), &no_tweak).unwrap_or_else(|e| panic!("{e}"));
    let one = one.unwrap_or_else(|| panic!("no exp. 1 lag"));
    assert_eq!(per_seed.len(), experiments::SEEDS.len());
    for (name, l) in std::iter::once(("exp 1 s2".to_string(), &one)).chain(
        per_seed
            .iter()
            .enumerate()
            .map(|(k, l)| (format!("exp 2 d1 #{k}"), l)),
    ) {
        println!(
            "{name}: rate {:.4} rad/s (normal {:.4}), lag {:.4} rad (linear {:.4}), delay {:.4} rad: predicted {:.3} N, simulated {:.3} N ({:+.2} %)",
            l.rate,
            l.normal_rate,
            l.lag,
            l.lag_linear,
            l.delay_angle,
            l.predicted,
            l.simulated,
            100.0 * l.relative_error()
        );
        // A first-order 1 Hz filter delays by 1 / (2 pi) s at low rates.
        assert!((l.group_delay * std::f64::consts::TAU - 1.0).abs() < 0.005);
        // The force direction turns in {sensor} at nearly the normal's rate
        // (the wrist turns a little), about 0.64 rad/s at 4 cm/s.
        assert!((l.rate / l.normal_rate - 1.0).abs() < 0.03, "{l:?}");
        assert!((l.lag / l.lag_linear - 1.0).abs() < 0.01, "{l:?}");
        assert!((0.09..0.12).contains(&l.lag), "{l:?}");
        // The lag (and the robot's delay) account for the offset: within
        // 1 % noise-free, 3 % with experiment 2's effects and noise.
        let tol = if name == "exp 1 s2" { 0.01 } else { 0.03 };
        assert!(l.relative_error().abs() <= tol, "{name}: {l:?}");
    }
}

#[test]
fn exp3_rejection_cuts_the_rms_error_and_dhat1_tracks_each_arc() {
    let e = exp3();
    assert_eq!(e.rms.len(), experiments::SEEDS.len());
    for r in &e.rms {
        println!(
            "exp 3 seed {}: RMS none {:?} over {}, d1+d2 {:?} ({:+.1} %); dhat1 worst {:.1} % over {} arcs",
            r.seed,
            r.none.stats.map(|s| s.rms),
            r.none.window_text(),
            r.both.stats.map(|s| s.rms),
            -100.0 * r.reduction(),
            100.0 * r.arcs_worst.0,
            r.arcs_seen
        );
        assert!(r.none.stop.is_none() && r.both.stop.is_none(), "{r:?}");
        assert!(r.reduction() >= 0.70, "{}", r.reduction());
        // Every arc of the contour (4 corners, 3 dent arcs) is seen once.
        assert_eq!(r.arcs_seen, 7);
        assert!(r.arcs_worst.0 <= 0.10, "{:?}", r.arcs_worst);
    }
    assert!(
        e.none.stop.is_none() && e.both.stop.is_none(),
        "{:?} {:?}",
        e.none.stop,
        e.both.stop
    );
    assert_eq!(e.arcs.len(), 7, "{:?}", e.arcs);
    for a in &e.arcs {
        println!(
            "  arc R_eff {:+.4} m: truth {:+.4} rad/s, estimate {:+.4} ({:+.1} %, {} ticks)",
            a.r_eff,
            a.truth,
            a.estimate,
            100.0 * a.relative_error(),
            a.n
        );
        assert!(a.relative_error().abs() <= 0.10, "{a:?}");
    }
}

#[test]
fn exp3_rejection_raises_the_top_contact_keeping_speed_at_every_seed() {
    let e = exp3();
    assert_eq!(e.top.len(), 2 * experiments::SEEDS.len());
    for t in &e.top {
        println!(
            "exp 3 {} seed {}: kept {:.2} cm/s, lost {:.2} cm/s after {} runs",
            t.rejection,
            t.seed,
            100.0 * t.kept,
            100.0 * t.lost,
            t.tried.len()
        );
        // A bracket no wider than 1 mm/s, inside the starting bracket.
        assert!(t.lost.is_finite() && t.kept >= experiments::TOP_SPEED_BRACKET.0);
        assert!(t.lost > t.kept && t.lost - t.kept <= 0.001 + 1e-12, "{t:?}");
        assert!(t.tried.iter().any(|&(v, k)| v == t.kept && k));
        assert!(t.tried.iter().any(|&(v, k)| v == t.lost && !k));
        // The transition is a threshold, not a lucky run: 2 and 5 mm/s
        // slower keeps contact too.
        for dv in [0.002, 0.005] {
            let kept = experiments::keeps_contact(
                t.rejection,
                t.kept - dv,
                t.seed,
                Backend::Generated,
                &no_tweak,
            )
            .unwrap_or_else(|e| panic!("{e}"));
            assert!(kept, "{t:?} at -{dv} m/s");
        }
    }
    let none = e
        .top_spread(Rejection::None)
        .unwrap_or_else(|| panic!("none"));
    let both = e
        .top_spread(Rejection::D1D2)
        .unwrap_or_else(|| panic!("d1+d2"));
    let gain = e.gain_spread().unwrap_or_else(|| panic!("gain"));
    println!("top speed: none {none:?}, d1+d2 {both:?}, gain {gain:?}");
    assert_eq!((none.n, both.n, gain.n), (5, 5, 5));
    assert!(none.min >= 0.01, "{none:?}");
    // The paper: +75 %. Here at least +50 % at every seed.
    assert!(gain.min >= 0.5, "{gain:?}");
    assert!(both.median >= 1.5 * none.median, "{both:?} vs {none:?}");
}

#[test]
fn generated_and_interpreted_give_the_same_run() {
    // Scenario 2, noise and bias, d1 and d2 from t = 5 s: every branch of
    // the sequence, both solves and both rejections.
    let mut c = experiments::exp2_config(Rejection::D1D2, &no_tweak);
    c.duration = 12.0;
    let g = experiments::run_with(&c, Backend::Generated).unwrap_or_else(|e| panic!("{e}"));
    let i = experiments::run_with(&c, Backend::Interpreted).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(g.rows.len(), i.rows.len());
    assert_eq!(g.stop, i.stop);
    let mut worst: f64 = 0.0;
    for (a, b) in g.rows.iter().zip(&i.rows) {
        worst = worst
            .max((a.f_tf[0] - b.f_tf[0]).abs())
            .max((a.true_force - b.true_force).abs());
    }
    println!(
        "generated vs interpreted over {} ticks: max force difference {worst:.3e} N",
        g.rows.len()
    );
    assert!(worst <= 1e-3, "{worst}");
}

#[test]
fn runs_are_reproducible_from_the_seed_and_differ_across_seeds() {
    let mut c = RunConfig {
        scenario: Scenario::Two,
        duration: 3.0,
        cell: CellConfig {
            contour: ContourSpec::Circle { r_eff: 0.065 },
            noise_std: experiments::NOISE_STD,
            ..CellConfig::default()
        },
        ..RunConfig::default()
    };
    let a = experiments::run_with(&c, Backend::Generated).unwrap_or_else(|e| panic!("{e}"));
    let b = experiments::run_with(&c, Backend::Generated).unwrap_or_else(|e| panic!("{e}"));
    c.cell.seed += 1;
    let d = experiments::run_with(&c, Backend::Generated).unwrap_or_else(|e| panic!("{e}"));
    let same = a.rows.iter().zip(&b.rows).all(|(x, y)| x == y);
    let differ = a
        .rows
        .iter()
        .zip(&d.rows)
        .any(|(x, y)| x.f_sensor != y.f_sensor);
    assert!(same && differ);
}

#[test]
fn a_nan_measurement_stops_the_robot_safely() {
    let mut c = RunConfig {
        duration: 6.0,
        sensor_nan_at: Some(4.0),
        ..RunConfig::default()
    };
    c.sequence.rejection = Rejection::D1D2;
    let r = experiments::run_with(&c, Backend::Generated).unwrap_or_else(|e| panic!("{e}"));
    match r.stop {
        Some(StopCause::BadMeasurement { t, signal }) => {
            assert!((t - 4.0).abs() < 0.006, "{t}");
            assert!(signal.starts_with("ft.force (input f_s)["), "{signal}");
        }
        other => panic!("{other:?}"),
    }
    let last = r.rows.last().unwrap_or_else(|| panic!("no rows"));
    assert_eq!(last.u, [0.0; 6]);
    // The run stopped on the first bad tick: no NaN reached a command.
    assert!(r.rows.iter().all(|row| row.u.iter().all(|u| u.is_finite())));
}

#[test]
fn invalid_settings_are_errors_not_panics() {
    let bad = [
        RunConfig {
            cell: CellConfig {
                contour: ContourSpec::Circle { r_eff: 0.01 },
                ..CellConfig::default()
            },
            ..RunConfig::default()
        },
        RunConfig {
            dt: -0.005,
            ..RunConfig::default()
        },
        RunConfig {
            cell: CellConfig {
                k_true: f64::NAN,
                ..CellConfig::default()
            },
            ..RunConfig::default()
        },
        RunConfig {
            cell: CellConfig {
                noise_std: [-1.0; 3],
                ..CellConfig::default()
            },
            ..RunConfig::default()
        },
        RunConfig {
            prefilter_order: 9,
            ..RunConfig::default()
        },
        RunConfig {
            prefilter_cutoff: 1000.0,
            ..RunConfig::default()
        },
        RunConfig {
            cell: CellConfig {
                q0: [0.0, 0.0, 0.0, 0.0, 0.0, 7.0],
                ..CellConfig::default()
            },
            ..RunConfig::default()
        },
        RunConfig {
            cell: CellConfig {
                urdf: Some("no/such/robot.urdf".into()),
                ..CellConfig::default()
            },
            ..RunConfig::default()
        },
    ];
    for c in &bad {
        match experiments::run_with(c, Backend::Generated) {
            Err(e) => println!("refused: {e}"),
            Ok(r) => panic!("accepted {c:?}: {:?}", r.stop),
        }
    }
    let mut c = RunConfig::default();
    c.params.k[0] = f64::INFINITY;
    assert!(experiments::run_with(&c, Backend::Generated).is_err());
}

/// The task file's phase machine, generated (`DEPLOYMENT` const) and
/// interpreted (resolved from the file): over a whole run with the task's
/// own rejection timing (`reject_d1 = on after 5 s` into following), the
/// same phase and switches on every tick, the same transition times.
#[test]
fn the_phase_machine_runs_the_same_generated_and_interpreted() {
    let mut c = experiments::exp2_config(Rejection::Task, &no_tweak);
    c.duration = 12.0;
    let g = experiments::run_with(&c, Backend::Generated).unwrap_or_else(|e| panic!("{e}"));
    let i = experiments::run_with(&c, Backend::Interpreted).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(g.rows.len(), i.rows.len());
    assert_eq!(g.stop, i.stop);
    assert_eq!(
        (g.contact_time, g.follow_time),
        (i.contact_time, i.follow_time)
    );
    let follow = g.follow_time.unwrap_or_else(|| panic!("never followed"));
    assert!(
        g.contact_time
            .is_some_and(|t| (follow - t - 1.0).abs() < 0.006)
    );
    for (a, b) in g.rows.iter().zip(&i.rows) {
        assert_eq!((a.phase, a.reject), (b.phase, b.reject), "t = {}", a.t);
    }
    // Every phase visited, d1 on from 5 s into following (one tick
    // after), d2 never.
    for p in 0..4 {
        assert!(g.rows.iter().any(|r| r.phase == p), "phase {p}");
    }
    let on = g.rows.iter().find(|r| r.reject[0]).map(|r| r.t);
    let on = on.unwrap_or_else(|| panic!("d1 never on"));
    assert!(
        on - follow >= 5.0 - 1e-9 && on - follow <= 5.0 + 0.0051,
        "{on} {follow}"
    );
    assert!(g.rows.iter().all(|r| !r.reject[1]));
}
