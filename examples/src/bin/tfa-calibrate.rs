//! `tfa-calibrate`: reads a UR robot's factory calibration (the
//! kinematics-info sub-package of the robot state on the secondary
//! client interface, TCP 30002) and writes a calibrated URDF for code
//! generation, recording the calibration's kinematics hash in it.
//!
//! ```text
//! tfa-calibrate --robot 192.168.1.10 --out ur10_calibrated.urdf
//! ```
//!
//! The URDF (`tfa_codegen::urdf::dh_urdf`) has the bundled UR10's links,
//! joints and limits, with the robot's DH rows (theta offsets included);
//! its first comment is `<!-- tfa-kinematics-hash: calib_... -->`. A
//! controller generated from it (a task's `robot .. = urdf("..")`), run
//! by `tfa-run --urdf ur10_calibrated.urdf`, is checked against the robot
//! at start-up: another calibration is refused unless
//! `--allow-calibration-mismatch`. It prints the hash and how far the
//! calibrated flange is from the nominal model's at a few configurations.
//!
//! Exit status: 0 written; 1 the robot could not be read (the error names
//! the cause: connection, timeout, a malformed package); 2 a bad option or
//! the file could not be written.

use std::f64::consts::FRAC_PI_2;
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use tfa_codegen::urdf::{DhParams, dh_urdf};
use tfa_examples::robot_model::RobotModel;
use tfa_runtime::ur::primary::HASH_COMMENT;
use tfa_runtime::ur::{KinematicsInfo, read_kinematics};

/// Reads a UR robot's factory calibration and writes a calibrated URDF.
#[derive(Parser, Debug)]
#[command(name = "tfa-calibrate", version, about)]
struct Args {
    /// The robot's address.
    #[arg(long, default_value = "127.0.0.1")]
    robot: IpAddr,
    /// The secondary (30002) or primary (30001) client interface port.
    #[arg(long, default_value_t = 30002, value_parser = clap::value_parser!(u16).range(1..))]
    port: u16,
    /// Longest wait for the kinematics info, s (0.1 to 60).
    #[arg(long, default_value_t = 5.0)]
    timeout: f64,
    /// The URDF to write.
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing --out file.
    #[arg(long)]
    overwrite: bool,
    /// The robot's name in the URDF.
    #[arg(long, default_value = "ur10_calibrated")]
    name: String,
}

/// Configurations at which the calibrated flange is compared with the
/// nominal one (the simulator's start pose among them).
const PROBES: [[f64; 6]; 4] = [
    [0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0],
    [0.0; 6],
    [0.5, -1.0, 1.2, -1.8, -1.5, 0.3],
    [-1.0, -2.0, -1.0, -0.5, 1.0, 2.0],
];

fn main() -> ExitCode {
    let args = Args::parse();
    if !(args.timeout.is_finite() && (0.1..=60.0).contains(&args.timeout)) {
        eprintln!(
            "error: --timeout: {} s must be finite and in [0.1, 60]",
            args.timeout
        );
        return ExitCode::from(2);
    }
    let addr = SocketAddr::new(args.robot, args.port);
    let cal = match read_kinematics(addr, Duration::from_secs_f64(args.timeout)) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let k = cal.kinematics;
    let hash = k.hash();
    let text = urdf_of(&args.name, &k, addr, cal.version.as_ref());
    if let Some(v) = &cal.version {
        println!(
            "controller: {} {}.{}.{} build {}",
            v.project, v.major, v.minor, v.bugfix, v.build
        );
    }
    println!("kinematics hash: {hash} (checksums {:?})", k.checksums);
    match deviation(&text) {
        Ok(d) => println!(
            "calibrated flange vs the nominal UR10 at {} configurations: up to {:.2} mm",
            PROBES.len(),
            d * 1e3
        ),
        Err(e) => {
            eprintln!("error: the calibrated URDF does not load: {e}");
            return ExitCode::from(2);
        }
    }
    let written = tfa_runtime::atomic_file::write_file_atomically(&args.out, args.overwrite, |w| {
        w.write_all(text.as_bytes())
    });
    match written {
        Ok(()) => {
            println!("wrote {}", args.out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

fn urdf_of(
    name: &str,
    k: &KinematicsInfo,
    addr: SocketAddr,
    version: Option<&tfa_runtime::ur::primary::VersionMessage>,
) -> String {
    let dh = DhParams {
        theta: k.theta,
        a: k.a,
        d: k.d,
        alpha: k.alpha,
    };
    let list = |v: &[f64; 6]| {
        v.iter()
            .map(|x| format!("{x}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let mut comments = vec![
        format!("{HASH_COMMENT} {}", k.hash()),
        format!(
            "Written by tfa-calibrate from the kinematics info of the robot at {addr}{}.",
            version.map_or_else(String::new, |v| format!(
                " ({} {}.{}.{})",
                v.project, v.major, v.minor, v.bugfix
            ))
        ),
        format!(
            "checksums {:?}, calibration_status {}",
            k.checksums, k.calibration_status
        ),
        format!("DH theta {}", list(&k.theta)),
        format!("DH a {}", list(&k.a)),
        format!("DH d {}", list(&k.d)),
        format!("DH alpha {}", list(&k.alpha)),
    ];
    comments.push(
        "The pose of tool0 in base_link is the DH product of these rows (theta offsets included)."
            .to_owned(),
    );
    dh_urdf(name, &dh, &comments)
}

/// Largest distance between the calibrated and the nominal flange over
/// [`PROBES`], m.
fn deviation(text: &str) -> Result<f64, String> {
    let cal = RobotModel::from_urdf_str(text, "calibrated", "base_link", "tool0")
        .map_err(|e| e.to_string())?;
    let nominal = RobotModel::tool0_of(None).map_err(|e| e.to_string())?;
    let mut worst = 0.0_f64;
    for q in &PROBES {
        let a = cal.fk(q).map_err(|e| e.to_string())?;
        let b = nominal.fk(q).map_err(|e| e.to_string())?;
        worst = worst.max((a.translation.vector - b.translation.vector).norm());
    }
    Ok(worst)
}
