//! Issue 16 item 2: the contour's two uncertainties estimated jointly from
//! the force vector (`examples/tasks/contour_coupled.tfa`: the predicted
//! force `K_stiff delta_n (cos delta_o, sin delta_o)` in `{tf}` against
//! the measured one, a non-diagonal `J_z,xu`) against the paper's
//! decoupled rows on the complex contour (experiment 3's run with d1+d2,
//! five seeds), and the coupled task generated (by `build.rs`) against
//! the same file interpreted (`cargo test --release -p tfa-tests --test
//! coupled_uncertainties -- --nocapture`).

use tfa_examples::control::{ContourModule, GeneratedContour, InterpretedContour, Scenario};
use tfa_examples::coupled::{coupled, exp3_run};
use tfa_examples::paper_experiments::{SEEDS, Spread, exp3_config};
use tfa_examples::sequence::Rejection;
use tfa_examples::simulated_run::{RunConfig, run};

#[allow(clippy::all, missing_docs, unused)]
mod contour_coupled {
    include!(concat!(env!("OUT_DIR"), "/contour_coupled.rs"));
}

impl ContourModule for contour_coupled::Controller {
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

/// The coupled task generated and interpreted agree over the whole run
/// (seed 1): force traces within 1e-9 N, estimates within 1e-9.
#[test]
fn coupled_generated_and_interpreted_agree() {
    let c: RunConfig = exp3_config(Rejection::D1D2, 0.02, &|c: &mut RunConfig| c.cell.seed = 1);
    let mut gen_ctl = GeneratedContour::<contour_coupled::Controller>::new();
    let mut int_ctl = coupled().unwrap_or_else(|e| panic!("{e}"));
    let g = run(&c, &mut gen_ctl).unwrap_or_else(|e| panic!("{e}"));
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
    println!("generated vs interpreted: force error {df:.3e} N, estimates {dx:.3e}");
    assert!(df < 1e-9 && dx < 1e-9, "{df} {dx}");
}
