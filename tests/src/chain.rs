//! Synthetic serial chains and a pose task on their tip, shared by the
//! library (`tfa_tests::chain_urdf`, ...) and the tests crate's build
//! script, which generates the chain controllers that
//! `benches/generated.rs` compiles in (this file is included there by
//! `#[path]`, so it names no item of the library).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tfa_codegen::geom::Rotation;
use tfa_codegen::tape::Tape;
use tfa_codegen::task::{Constraint, Target, Task, TaskBuilder};
use tfa_codegen::urdf::Robot;

/// Chain lengths of the scaling benchmark (`benches/generated.rs`).
pub const CHAIN_SIZES: [usize; 4] = [6, 12, 24, 48];

/// The chain lengths whose generated controllers the build script emits
/// and the scaling benchmark compiles in (the others are generated and
/// measured at run time only).
pub const COMPILED_CHAIN_SIZES: [usize; 4] = [6, 12, 24, 48];

/// The URDF seed of the `n`-joint chain of the benchmarks.
pub fn chain_seed(n: usize) -> u64 {
    100 + n as u64
}

/// URDF text of a synthetic serial chain of `n` revolute joints with
/// generic (seeded random) origins and axes, links `l0` (root) to `l{n}`
/// (tip).
pub fn chain_urdf(n: usize, seed: u64) -> String {
    use std::fmt::Write;
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let mut uniform = |lo: f64, hi: f64| -> f64 { r.random_range(lo..hi) };
    let mut s = String::from("<robot name=\"chain\">\n");
    for i in 0..=n {
        let _ = writeln!(s, "  <link name=\"l{i}\"/>");
    }
    for i in 0..n {
        let xyz: Vec<f64> = (0..3).map(|_| uniform(-0.3, 0.3)).collect();
        let rpy: Vec<f64> = (0..3).map(|_| uniform(-3.0, 3.0)).collect();
        let axis: Vec<f64> = (0..3).map(|_| uniform(-1.0, 1.0)).collect();
        let _ = writeln!(
            s,
            "  <joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{i}\"/><child link=\"l{}\"/>\
             <origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/><axis xyz=\"{} {} {}\"/>\
             <limit lower=\"-3\" upper=\"3\" velocity=\"1\" effort=\"1\"/></joint>",
            i + 1,
            xyz[0],
            xyz[1],
            xyz[2],
            rpy[0],
            rpy[1],
            rpy[2],
            axis[0],
            axis[1],
            axis[2]
        );
    }
    s.push_str("</robot>\n");
    s
}

/// The configuration the chain benchmarks tick at (well inside the
/// joint limits of `[-3, 3]`).
pub fn chain_configuration(n: usize) -> Vec<f64> {
    (0..n).map(|i| 0.5 * (0.7 * i as f64 + 0.3).sin()).collect()
}

/// A pose task on the tip `l{n}` of the `n`-joint chain (seed
/// [`chain_seed`]): three position rows `origin(tip) -> p_d` and three
/// orientation rows `rotation_vector(inverse(R_d) * R_tip) -> 0`, hard,
/// gain 1/s, with URDF joint limits. `p_d`, `R_d` are the tip pose at
/// [`chain_configuration`] plus 0.05 rad on every joint, so a tick there
/// sees small nonzero errors.
///
/// # Errors
/// The message of a URDF, task or evaluation error (none is expected).
pub fn chain_pose_task(n: usize) -> Result<Task, String> {
    let text = chain_urdf(n, chain_seed(n));
    let robot =
        Robot::from_urdf_str(&text, &format!("chain{n}.urdf")).map_err(|e| e.to_string())?;
    let mut b = TaskBuilder::new(&format!("chain{n}_pose"));
    b.robot("chain", robot, "l0", None)
        .map_err(|e| e.to_string())?;
    let tip = b.link(&format!("l{n}")).map_err(|e| e.to_string())?;

    // The desired pose: the tip at a nearby configuration, by interpreter.
    let mut outs = tip.pos.0.to_vec();
    for row in &tip.rot.0 {
        outs.extend_from_slice(row);
    }
    let g = b.graph();
    let mut tape = Tape::compile(g, &outs);
    let mut values = vec![0.0; g.symbols().len()];
    let joints: Vec<_> = b.task().joints.iter().map(|j| j.sym).collect();
    for (s, q) in joints.iter().zip(chain_configuration(n)) {
        values[s.index()] = q + 0.05;
    }
    let mut at = vec![0.0; outs.len()];
    tape.eval(&values, &mut at).map_err(|e| e.to_string())?;
    let r_d: [[f64; 3]; 3] = std::array::from_fn(|r| std::array::from_fn(|c| at[3 + 3 * r + c]));

    let g = b.graph();
    let gain = g.constant(1.0);
    let zero = g.constant(0.0);
    let p_d: Vec<_> = at[..3].iter().map(|&v| g.constant(v)).collect();
    let e_rot = Rotation::constant(g, r_d).inverse().compose(g, &tip.rot);
    let rv = e_rot.rotation_vector(g);
    for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
        let c = Constraint::task(&format!("p_{axis}"), tip.pos.0[k], Target::Value(p_d[k]));
        b.constraint(c.with_gain(gain)).map_err(|e| e.to_string())?;
    }
    for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
        let c = Constraint::task(&format!("r_{axis}"), rv.0[k], Target::Value(zero));
        b.constraint(c.with_gain(gain)).map_err(|e| e.to_string())?;
    }
    b.build().map_err(|e| e.to_string())
}
