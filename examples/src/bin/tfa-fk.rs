//! `tfa-fk`: the pose and geometric Jacobian of a link of a URDF robot at
//! given joint values, through tfa's symbolic kinematics and reference
//! interpreter.
//!
//! ```text
//! cargo run -p tfa-examples --bin tfa-fk -- 0 -1.5708 1.5708 0 1.5708 0
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use tfa_codegen::expr::Graph;
use tfa_codegen::kinematics::Kinematics;
use tfa_codegen::tape::Tape;
use tfa_codegen::urdf::Robot;

/// Prints the pose of `--tip` in `--base` and its geometric Jacobian.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// URDF file (plain URDF, no xacro). Default: the bundled UR10.
    #[arg(long)]
    urdf: Option<PathBuf>,
    /// Link whose pose is printed. Default: `tool0` for the bundled UR10,
    /// the URDF's one end link otherwise (several ends: name one).
    #[arg(long)]
    tip: Option<String>,
    /// Link the pose is expressed in. Default: the URDF's root link.
    #[arg(long)]
    base: Option<String>,
    /// Print JSON with every number at full precision (round-trip
    /// shortest form) instead of the table.
    #[arg(long)]
    json: bool,
    /// Joint values in URDF order of the independent joints (rad or m).
    #[arg(allow_negative_numbers = true)]
    q: Vec<f64>,
}

/// `s` as a JSON string.
fn json_str(s: &str) -> String {
    let mut o = String::from('"');
    for c in s.chars() {
        match c {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            c if (c as u32) < 0x20 => o.push_str(&format!("\\u{:04x}", c as u32)),
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

/// `v` as a JSON array of round-trip numbers.
fn json_nums(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
    format!("[{}]", items.join(", "))
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tfa-fk: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<(), String> {
    let (robot, source) = match &args.urdf {
        Some(path) => (
            Robot::from_file(path).map_err(|e| e.to_string())?,
            path.display().to_string(),
        ),
        None => (
            Robot::from_urdf_str(tfa_codegen::urdf::UR10_URDF, "ur10.urdf (bundled)")
                .map_err(|e| e.to_string())?,
            "the bundled UR10".to_owned(),
        ),
    };
    let names = robot.actuated_joint_names();
    if args.q.len() != names.len() {
        return Err(format!(
            "{} has {} independent joints ({}), got {} values",
            source,
            names.len(),
            names.join(", "),
            args.q.len()
        ));
    }
    if let Some(i) = args.q.iter().position(|v| !v.is_finite()) {
        return Err(format!("value of joint `{}` is not finite", names[i]));
    }
    let all_links = || {
        robot
            .links()
            .iter()
            .map(|l| l.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let link = |name: &str| {
        robot.link(name).ok_or_else(|| {
            format!(
                "{source}: no link named `{name}` (its links: {})",
                all_links()
            )
        })
    };
    let tip_name = match (&args.tip, &args.urdf) {
        (Some(t), _) => t.clone(),
        (None, None) => "tool0".to_owned(),
        (None, Some(_)) => {
            // The URDF's end: the one link without children.
            let ends: Vec<&str> = robot
                .links()
                .iter()
                .enumerate()
                .filter(|(i, _)| {
                    robot
                        .children(tfa_codegen::urdf::LinkIdx(*i))
                        .next()
                        .is_none()
                })
                .map(|(_, l)| l.name.as_str())
                .collect();
            match ends.as_slice() {
                [one] => (*one).to_owned(),
                _ => {
                    return Err(format!(
                        "{source} has {} end links ({}): choose one with --tip",
                        ends.len(),
                        ends.join(", ")
                    ));
                }
            }
        }
    };
    let tip = link(&tip_name)?;
    let base = match &args.base {
        Some(b) => link(b)?,
        None => robot.root(),
    };

    let mut g = Graph::new();
    let kin = Kinematics::new(&mut g, &robot).map_err(|e| e.to_string())?;
    let f = kin.frame(&mut g, tip, base);
    let joints = kin.joint_symbols();
    let rpy = f.rot.rpy(&mut g);
    let rv = f.rot.rotation_vector(&mut g);
    let mut outs = f.pos.0.to_vec();
    for row in &f.rot.0 {
        outs.extend_from_slice(row);
    }
    outs.extend_from_slice(&rpy);
    outs.extend_from_slice(&rv.0);
    for row in kin.geometric_jacobian(&mut g, tip, base) {
        outs.extend_from_slice(&row);
    }
    let mut tape = Tape::compile(&g, &outs);
    let mut symbols = vec![0.0; g.symbols().len()];
    for (s, &v) in joints.iter().zip(&args.q) {
        symbols[s.index()] = v;
    }
    let mut o = vec![0.0; outs.len()];
    tape.eval(&symbols, &mut o).map_err(|e| e.to_string())?;

    let base_name = &robot.links()[base.index()].name;
    let n = names.len();
    if args.json {
        let jac: Vec<String> = (0..6)
            .map(|r| json_nums(&o[18 + r * n..18 + (r + 1) * n]))
            .collect();
        let rot: Vec<String> = (0..3)
            .map(|r| json_nums(&o[3 + 3 * r..6 + 3 * r]))
            .collect();
        let joint_names: Vec<String> = names.iter().map(|s| json_str(s)).collect();
        println!(
            "{{\"tip\": {}, \"base\": {}, \"joints\": [{}], \"q\": {}, \"position\": {}, \"rotation\": [{}], \"rpy\": {}, \"rotation_vector\": {}, \"jacobian\": [{}]}}",
            json_str(&tip_name),
            json_str(base_name),
            joint_names.join(", "),
            json_nums(&args.q),
            json_nums(&o[0..3]),
            rot.join(", "),
            json_nums(&o[12..15]),
            json_nums(&o[15..18]),
            jac.join(", ")
        );
        return Ok(());
    }
    println!("pose of `{tip_name}` in `{base_name}` (m, rad):");
    for r in 0..3 {
        println!(
            "  [{:>10.6} {:>10.6} {:>10.6} | {:>10.6}]",
            o[3 + 3 * r],
            o[4 + 3 * r],
            o[5 + 3 * r],
            o[r]
        );
    }
    println!(
        "  rpy             = [{:.6} {:.6} {:.6}]",
        o[12], o[13], o[14]
    );
    println!(
        "  rotation vector = [{:.6} {:.6} {:.6}]",
        o[15], o[16], o[17]
    );
    println!(
        "geometric Jacobian [v; w] in `{base_name}`, columns {}:",
        names.join(", ")
    );
    for r in 0..6 {
        let row: Vec<String> = (0..n)
            .map(|c| format!("{:>10.6}", o[18 + r * n + c]))
            .collect();
        println!(
            "  {} [{}]",
            ["vx", "vy", "vz", "wx", "wy", "wz"][r],
            row.join(" ")
        );
    }
    println!("({} tape instructions)", tape.len());
    Ok(())
}
