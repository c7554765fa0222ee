//! `tfa-tune`: the prefilter cut-off and the estimator gains `L` from a
//! noise log, with the expected noise on the estimates (docs/tuning.md).
//!
//! ```text
//! tfa-tune out/contour/custom.csv            # a contour run log
//! tfa-tune log.csv --force-columns f_s.x,f_s.y,f_s.z --still 0:10 --moving 12:60
//! tfa-tune --check                           # record, suggest and verify on the simulator
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use tfa_examples::paper_experiments::SEEDS;
use tfa_examples::tuning::{
    LogSpec, NoiseEstimate, RowNoise, Segment, TuneError, Tuning, estimate_noise, read_noise_log,
    signal_cutoff,
};
use tfa_examples::tuning_check::{self as tc, ContourRows, STILL_WINDOW};

/// Suggests the force prefilter's cut-off and the estimator gains L from a
/// run log holding the sensor's noise at stand-still and while moving.
#[derive(Parser, Debug)]
#[command(name = "tfa-tune", version, about)]
struct Args {
    /// The run log (CSV with a header line; see docs/tuning.md).
    log: Option<PathBuf>,
    /// The raw force columns x,y,z (x and y span the contact plane).
    #[arg(long, default_value = "fs_x,fs_y,fs_z")]
    force_columns: String,
    /// Stand-still rows: a phase number (`0`) or a time range `T0:T1` s.
    #[arg(long, default_value = "0")]
    still: String,
    /// Moving rows: a phase number (`3`) or a time range `T0:T1` s.
    #[arg(long, default_value = "3")]
    moving: String,
    /// Use this prefilter cut-off, Hz, instead of the one from the signal.
    #[arg(long)]
    cutoff: Option<f64>,
    /// Damping of the estimator's loop behind the prefilter, (0, 2].
    #[arg(long, default_value_t = std::f64::consts::FRAC_1_SQRT_2)]
    damping: f64,
    /// Modelled contact stiffness, N/m (the force row's Jacobian).
    #[arg(long, default_value_t = 2500.0)]
    k_stiff: f64,
    /// The controller's gain on the measured force (K2), 1/s.
    #[arg(long, default_value_t = 5.0)]
    k_force: f64,
    /// The controller's gain on the measured angle when it turns the sensor
    /// (K1 in scenario 1; 0 in scenario 2), 1/s.
    #[arg(long, default_value_t = 0.0)]
    k_angle: f64,
    /// The contact force the estimator runs at, N (the angle's noise is
    /// the tangential force noise over it); default: the median force
    /// magnitude of the moving segment.
    #[arg(long)]
    force: Option<f64>,
    /// The robot's delay for the phase margins, s.
    #[arg(long, default_value_t = 0.0115)]
    delay: f64,
    /// Record a noise log on the simulator, suggest from it, and run the
    /// suggested gains and twice them at the five seeds (standing in
    /// contact, and following the complex contour with d1+d2).
    #[arg(long)]
    check: bool,
    /// Where `--check` writes its noise log.
    #[arg(long, default_value = "out/tune/noise.csv")]
    out: PathBuf,
}

fn segment(option: &str, s: &str) -> Result<Segment, String> {
    if let Some((a, b)) = s.split_once(':') {
        let a: f64 = a
            .trim()
            .parse()
            .map_err(|_| format!("--{option} {s}: `{a}` is not a time"))?;
        let b: f64 = b
            .trim()
            .parse()
            .map_err(|_| format!("--{option} {s}: `{b}` is not a time"))?;
        if !(a.is_finite() && b.is_finite() && a < b) {
            return Err(format!("--{option} {s}: need finite T0 < T1"));
        }
        Ok(Segment::Time(a, b))
    } else {
        s.trim()
            .parse()
            .map(Segment::Phase)
            .map_err(|_| format!("--{option} {s}: a phase number or T0:T1"))
    }
}

fn spec(args: &Args) -> Result<LogSpec, String> {
    let cols: Vec<String> = args
        .force_columns
        .split(',')
        .map(|c| c.trim().to_owned())
        .collect();
    let force_columns: [String; 3] = cols
        .try_into()
        .map_err(|_| format!("--force-columns {}: three names x,y,z", args.force_columns))?;
    Ok(LogSpec {
        force_columns,
        still: segment("still", &args.still)?,
        moving: segment("moving", &args.moving)?,
    })
}

fn print_noise(n: &NoiseEstimate) {
    println!(
        "sample period {:.4} s; {} rows standing, {} moving",
        n.dt, n.rows.0, n.rows.1
    );
    println!("channel   bias [N]   noise standing [N]   noise moving [N]");
    for (c, name) in ["x", "y", "z"].iter().enumerate() {
        println!(
            "{name:>7} {:>10.4} {:>20.4} {:>18.4}",
            n.bias[c], n.std_still[c], n.std_moving[c]
        );
    }
    println!(
        "spectrum below fs/8 over the whole band (standing, x/y): {:.2} (1 = white)",
        n.colour
    );
    if n.colour > 1.5 {
        println!("warning: the noise is not white; the prediction uses the band average");
    }
    println!(
        "design noise density (contact plane) G = {:.3e} N^2/Hz; force magnitude moving {:.2} N",
        n.density, n.force
    );
}

fn row_line(name: &str, unit: &str, p: &RowNoise) -> String {
    format!(
        "  {name:<6} measured {:.3e}, estimate {:.3e} {unit}, rate {:.3e} {unit}/s",
        p.measured, p.estimate, p.rate
    )
}

fn print_tuning(label: &str, t: &Tuning, rows: &ContourRows, dt: f64, args: &Args) {
    let (a, f) = rows.predict(t, dt);
    let pm = |k: f64| {
        t.phase_margin(k, args.delay)
            .map_or_else(|| "-".to_owned(), |v| format!("{v:.0}°"))
    };
    println!(
        "{label}: prefilter order {}, cut-off {:.3} Hz, L1 = L2 = {:.2} 1/s (damping {:.2}; phase margin with rejection {} alone, {} with K = {})",
        t.order,
        t.cutoff_hz,
        t.l,
        t.damping(),
        pm(0.0),
        pm(args.k_force),
        args.k_force
    );
    println!("{}", row_line("angle", "rad", &a));
    println!("{}", row_line("force", "m", &f));
}

fn print_limit(t: &Tuning, args: &Args) {
    match t.stability_limit(args.k_force, args.delay) {
        Some(l) => println!(
            "stability limit of the force row's rejection loop (K = {}, delay {} s): L = {l:.1} 1/s ({:.1} x the suggestion)",
            args.k_force,
            args.delay,
            l / t.l
        ),
        None => println!("the force row's rejection loop has no stability limit below L = 1e4"),
    }
}

fn tune(args: &Args) -> Result<(), Box<dyn std::error::Error>> {
    if !(args.damping > 0.0 && args.damping <= 2.0) {
        return Err(
            TuneError::Setting(format!("--damping {} must be in (0, 2]", args.damping)).into(),
        );
    }
    for (name, v) in [
        ("k-stiff", args.k_stiff),
        ("k-force", args.k_force),
        ("k-angle", args.k_angle),
        ("delay", args.delay),
        ("force", args.force.unwrap_or(1.0)),
    ] {
        if !(v.is_finite() && v >= 0.0) || (matches!(name, "k-stiff" | "force") && v <= 0.0) {
            return Err(TuneError::Setting(format!(
                "--{name} {v} must be finite and non-negative (k-stiff, force: positive)"
            ))
            .into());
        }
    }
    if args.check {
        return check(args);
    }
    let Some(path) = &args.log else {
        return Err("give a run log (or --check)".into());
    };
    let log = read_noise_log(path, &spec(args)?)?;
    let noise = estimate_noise(&log);
    print_noise(&noise);
    let fc = match args.cutoff {
        Some(f) if f.is_finite() && f > 0.0 && f < 0.5 / log.dt => f,
        Some(f) => return Err(format!("--cutoff {f} must be in (0, {}) Hz", 0.5 / log.dt).into()),
        None => {
            let f = signal_cutoff(&noise).ok_or(
                "the force magnitude's spectrum while moving never falls to the noise: give --cutoff",
            )?;
            println!("signal meets the noise at {f:.3} Hz (moving segment, force magnitude)");
            f
        }
    };
    let rows = ContourRows::new(
        &noise,
        args.force.unwrap_or(noise.force),
        args.k_stiff,
        args.k_force,
        args.k_angle,
    );
    let t = Tuning::from_cutoff(1, fc, args.damping);
    print_tuning("suggested", &t, &rows, log.dt, args);
    print_tuning(
        "twice L",
        &Tuning { l: 2.0 * t.l, ..t },
        &rows,
        log.dt,
        args,
    );
    print_limit(&t, args);
    Ok(())
}

fn check(args: &Args) -> Result<(), Box<dyn std::error::Error>> {
    if let Some(dir) = args.out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    tc::record(SEEDS[0], &args.out)?;
    println!("noise log (seed {}): {}", SEEDS[0], args.out.display());
    let s = tc::suggest(&args.out, args.damping)?;
    print_noise(&s.noise);
    println!(
        "signal meets the noise at {:.3} Hz",
        s.cutoff.unwrap_or(f64::NAN)
    );
    // The check's runs stand and follow at f_d = 10 N.
    let rows = ContourRows::new(
        &s.noise,
        args.force.unwrap_or(10.0),
        args.k_stiff,
        args.k_force,
        args.k_angle,
    );
    let dt = s.noise.dt;
    let t1 = s.tuning;
    let t2 = Tuning {
        l: 2.0 * t1.l,
        ..t1
    };
    print_tuning("suggested", &t1, &rows, dt, args);
    print_tuning("twice L", &t2, &rows, dt, args);
    print_limit(&t1, args);
    let c1 = tc::check(&t1, &rows, dt, &SEEDS)?;
    let c2 = tc::check(&t2, &rows, dt, &SEEDS)?;
    println!(
        "\nstanding in contact (circle, v_d = 0, no rejection, window [{}, {}) s) and following the complex contour (d1+d2, 2 cm/s, one revolution); {} seeds, median (smallest .. largest):",
        STILL_WINDOW.0,
        STILL_WINDOW.1,
        SEEDS.len()
    );
    println!("| quantity | suggested: predicted | measured | twice L: predicted | measured |");
    println!("| --- | --- | --- | --- | --- |");
    type Pick = fn(&(RowNoise, RowNoise)) -> f64;
    let lines: [(&str, f64, Pick); 4] = [
        ("xhat_u1 [mrad]", 1e3, |r| r.0.estimate),
        ("xhat_u1_dot [mrad/s]", 1e3, |r| r.0.rate),
        ("xhat_u2 [µm]", 1e6, |r| r.1.estimate),
        ("xhat_u2_dot [µm/s]", 1e6, |r| r.1.rate),
    ];
    for (name, scale, pick) in lines {
        let m = |c: &tc::TuningCheck| {
            c.spread(|s| pick(&s.rows))
                .map_or_else(|| "-".into(), |v| v.text(scale, 2))
        };
        println!(
            "| {name} | {:.2} | {} | {:.2} | {} |",
            pick(&c1.predicted) * scale,
            m(&c1),
            pick(&c2.predicted) * scale,
            m(&c2)
        );
    }
    let fe = |c: &tc::TuningCheck, k: usize| {
        tc::following_text(&c.following, |f| if k == 0 { f.rms() } else { f.peak() })
    };
    println!(
        "| force error RMS, following [N] | - | {} | - | {} |",
        fe(&c1, 0),
        fe(&c2, 0)
    );
    println!(
        "| force error peak, following [N] | - | {} | - | {} |",
        fe(&c1, 1),
        fe(&c2, 1)
    );
    if let Some(l_max) = t1.stability_limit(args.k_force, args.delay) {
        println!(
            "\nfollowing around the predicted stability limit L = {l_max:.1} 1/s (d1+d2, 2 cm/s), force error RMS [N]:"
        );
        for f in [0.8, 1.2] {
            let t = Tuning { l: f * l_max, ..t1 };
            let runs = tc::following(&t, &SEEDS)?;
            println!(
                "  L = {:.1} 1/s ({f} x the limit): {}",
                t.l,
                tc::following_text(&runs, tc::Following::rms)
            );
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let args = Args::parse();
    match tune(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tfa-tune: {e}");
            ExitCode::FAILURE
        }
    }
}
