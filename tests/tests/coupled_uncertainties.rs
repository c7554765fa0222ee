//! Issue 16 item 2: the contour's two uncertainties estimated jointly from
//! the force vector (`examples/tasks/contour_coupled.tfa`: the predicted
//! force `K_stiff delta_n (cos delta_o, sin delta_o)` in `{tf}` against
//! the measured one, a non-diagonal `J_z,xu`) against the paper's
//! decoupled rows on the complex contour (experiment 3's run with d1+d2,
//! five seeds), and the coupled task generated (by `build.rs`) against
//! the same file interpreted (`cargo test --release -p tfa-tests --test
//! coupled_uncertainties -- --nocapture`).

use tfa_examples::control::{
    ContourController, ContourModule, GeneratedContour, InterpretedContour, Scenario,
};
use tfa_examples::coupled::{coupled, exp3_run};
use tfa_examples::paper_experiments::{SEEDS, Spread, exp3_config};
use tfa_examples::sequence::Rejection;
use tfa_examples::simulated_run::{RunConfig, run};

#[allow(clippy::all, missing_docs, unused)]
mod contour_coupled {
    include!(concat!(env!("OUT_DIR"), "/contour_coupled.rs"));
}

#[allow(clippy::all, missing_docs, unused)]
mod contour_unit_normal {
    include!(concat!(env!("OUT_DIR"), "/contour_unit_normal.rs"));
}

impl ContourModule for contour_coupled::Controller {
    const SCENARIO: Scenario = Scenario::Two;
}

impl ContourModule for contour_unit_normal::Controller {
    const SCENARIO: Scenario = Scenario::Two;
}

/// Both complete the revolution at every seed; the joint estimator leaves
/// the force error of the decoupled one (each seed's RMS within 3 %, peak
/// within 10 %: with `{tf}` aligned, `delta_o` is small and the rows
/// nearly decouple, as the paper's discussion expects), while its
/// estimates are not the decoupled ones (the `xhat_u1` traces differ by
/// more than 1e-6 rad somewhere: the file is not the decoupled task).
#[test]
fn coupled_vs_decoupled_on_the_complex_contour() {
    let mut dec = InterpretedContour::scenario(Scenario::Two).unwrap_or_else(|e| panic!("{e}"));
    let mut cpl = coupled().unwrap_or_else(|e| panic!("{e}"));
    let mut rms = [Vec::new(), Vec::new()];
    let mut peak = [Vec::new(), Vec::new()];
    for &seed in &SEEDS {
        let mut runs = Vec::new();
        for (k, c) in [&mut dec, &mut cpl].into_iter().enumerate() {
            let (r, w) = exp3_run(c, seed).unwrap_or_else(|e| panic!("{e}"));
            let s = w
                .stats
                .unwrap_or_else(|| panic!("seed {seed}: {}", w.missing_text()));
            println!(
                "{} seed {seed}: {} RMS {:.4} N, peak {:.4} N",
                r.controller,
                w.window_text(),
                s.rms,
                s.max_abs
            );
            rms[k].push(s.rms);
            peak[k].push(s.max_abs);
            runs.push(r);
        }
        let differs = runs[0]
            .rows
            .iter()
            .zip(&runs[1].rows)
            .map(|(a, b)| (a.xhat_u[0] - b.xhat_u[0]).abs())
            .fold(0.0, f64::max);
        println!("  largest |xhat_u1 coupled - decoupled| {differs:.3e} rad");
        assert!(differs > 1e-6, "seed {seed}: {differs}");
        let (a, b) = (rms[0].last().copied(), rms[1].last().copied());
        let (a, b) = (a.unwrap_or(f64::NAN), b.unwrap_or(f64::NAN));
        assert!((b / a - 1.0).abs() < 0.03, "seed {seed}: RMS {b} vs {a}");
        let (pa, pb) = (peak[0].last().copied(), peak[1].last().copied());
        let (pa, pb) = (pa.unwrap_or(f64::NAN), pb.unwrap_or(f64::NAN));
        assert!(
            (pb / pa - 1.0).abs() < 0.10,
            "seed {seed}: peak {pb} vs {pa}"
        );
    }
    for (k, name) in ["decoupled", "coupled"].iter().enumerate() {
        let r = Spread::of(rms[k].iter().copied()).unwrap_or_else(|| panic!("no runs"));
        let p = Spread::of(peak[k].iter().copied()).unwrap_or_else(|| panic!("no runs"));
        println!(
            "{name}: RMS {} N, peak {} N",
            r.text(1.0, 3),
            p.text(1.0, 3)
        );
    }
}

fn agree(gen_ctl: &mut dyn ContourController, name: &str) {
    let c: RunConfig = exp3_config(Rejection::D1D2, 0.02, &|c: &mut RunConfig| c.cell.seed = 1);
    let mut int_ctl = tfa_examples::coupled::bundled(name).unwrap_or_else(|e| panic!("{e}"));
    let g = run(&c, gen_ctl).unwrap_or_else(|e| panic!("{e}"));
    let i = run(&c, &mut int_ctl).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        g.stop.is_none() && i.stop.is_none(),
        "{:?} {:?}",
        g.stop,
        i.stop
    );
    assert_eq!(g.rows.len(), i.rows.len());
    let (mut df, mut dx) = (0.0f64, 0.0f64);
    for (a, b) in g.rows.iter().zip(&i.rows) {
        df = df.max((a.force_error - b.force_error).abs());
        for k in 0..2 {
            dx = dx.max((a.xhat_u[k] - b.xhat_u[k]).abs());
            dx = dx.max((a.xhat_u_dot[k] - b.xhat_u_dot[k]).abs());
        }
    }
    println!("{name} generated vs interpreted: force error {df:.3e} N, estimates {dx:.3e}");
    assert!(df < 1e-9 && dx < 1e-9, "{name}: {df} {dx}");
}

/// Both tasks generated and interpreted agree over a whole revolution of
/// the complex contour (seed 1): force errors within 1e-9 N, the first two
/// estimates and their rates within 1e-9.
#[test]
fn generated_and_interpreted_agree() {
    agree(
        &mut GeneratedContour::<contour_coupled::Controller>::new(),
        tfa_examples::coupled::COUPLED_TASK,
    );
    agree(
        &mut GeneratedContour::<contour_unit_normal::Controller>::new(),
        tfa_examples::coupled::UNIT_NORMAL_TASK,
    );
}

/// The unit-normal task (a hard constraint between the uncertainties
/// `x_u1`, `x_u3`) follows the complex contour at every seed: the
/// constraint holds at the end of the revolution (`|x_u1^2 + x_u3^2 - 1|`
/// below 1e-6; on the circle, within the forward-Euler residual, 5e-4)
/// and the force error is that of the decoupled task (each
/// seed's RMS and peak within 2 %: the unit vector and the angle are the
/// same estimate to first order).
#[test]
fn unit_normal_with_a_hard_constraint() {
    let mut dec = InterpretedContour::scenario(Scenario::Two).unwrap_or_else(|e| panic!("{e}"));
    let mut unit = tfa_examples::coupled::bundled(tfa_examples::coupled::UNIT_NORMAL_TASK)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut rms = [Vec::new(), Vec::new()];
    let mut peak = [Vec::new(), Vec::new()];
    for &seed in &SEEDS {
        for (k, c) in [&mut dec, &mut unit].into_iter().enumerate() {
            let (r, w) = exp3_run(c, seed).unwrap_or_else(|e| panic!("{e}"));
            let s = w
                .stats
                .unwrap_or_else(|| panic!("{} seed {seed}: {}", r.controller, w.missing_text()));
            println!(
                "{} seed {seed}: {} RMS {:.4} N, peak {:.4} N",
                r.controller,
                w.window_text(),
                s.rms,
                s.max_abs
            );
            rms[k].push(s.rms);
            peak[k].push(s.max_abs);
            if k == 1 {
                let (ctl, _) = c.task();
                let o = ctl.outputs().unwrap_or_else(|| panic!("no outputs"));
                let n2 = o.xhat_u[0].powi(2) + o.xhat_u[2].powi(2);
                println!("  |n|^2 - 1 at the end: {:.3e}", n2 - 1.0);
                assert!((n2 - 1.0).abs() < 1e-6, "seed {seed}: {n2}");
            }
        }
        let k = rms[0].len() - 1;
        assert!((rms[1][k] / rms[0][k] - 1.0).abs() < 0.02, "seed {seed}");
        assert!((peak[1][k] / peak[0][k] - 1.0).abs() < 0.02, "seed {seed}");
    }
    // Without the constraint |n|^2 - 1 is -2.8e-6 at the end of the
    // complex contour (the check above fails). On the circle the normal
    // turns all the time and forward Euler (eq. 16) lengthens a turning
    // unit vector by (omega dt)^2 a tick, which the constraint's decay at
    // 10/s balances at dt omega^2 / 10 = 1.8e-4 (omega = 0.6 rad/s): held
    // within 5e-4.
    let mut c = RunConfig {
        duration: 20.0,
        ..RunConfig::default()
    };
    c.sequence.rejection = Rejection::D1D2;
    let r = run(&c, &mut unit).unwrap_or_else(|e| panic!("{e}"));
    assert!(r.stop.is_none(), "{:?}", r.stop);
    let (ctl, _) = unit.task();
    let o = ctl.outputs().unwrap_or_else(|| panic!("no outputs"));
    let n2 = o.xhat_u[0].powi(2) + o.xhat_u[2].powi(2);
    println!("circle, 20 s: |n|^2 - 1 at the end {:.3e}", n2 - 1.0);
    assert!((n2 - 1.0).abs() < 5e-4, "circle: {n2}");
    for (k, name) in ["decoupled", "unit normal"].iter().enumerate() {
        let r = Spread::of(rms[k].iter().copied()).unwrap_or_else(|| panic!("no runs"));
        let p = Spread::of(peak[k].iter().copied()).unwrap_or_else(|| panic!("no runs"));
        println!(
            "{name}: RMS {} N, peak {} N",
            r.text(1.0, 3),
            p.text(1.0, 3)
        );
    }
}
