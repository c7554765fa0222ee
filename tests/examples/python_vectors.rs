//! Writes the Rust test vectors of the Python package's tests
//! (`python/tests/test_controller.py`, issue 17): for each checked-in generated
//! controller (`tfa_generated::CONTROLLERS`), seeded random states stepped
//! one tick each, and a trajectory of consecutive ticks from the initial
//! state, by two Rust controllers of the same task: the generated module
//! (`tfa-generated`, through `tfa_runtime::controller::Slotted`) and the
//! Rust interpreter (`tfa_codegen::interpreted_task::InterpretedTask`).
//! The Python side steps its own controller with the same slots and
//! compares the outputs.
//!
//! `cargo run --release -p tfa-tests --example python_vectors -- OUT.json`
//! (`python/ci.sh` runs the binary `cargo test --workspace --release`
//! built). The file holds, per task, its
//! task file, the slot names and, per Rust side, the samples (`x_v`,
//! `xhat_u`, `t` set before the tick, the value and switch slots, the
//! outputs) and the trajectory (ticks from the initial state).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tfa_codegen::interpreted_task::InterpretedTask;
use tfa_codegen::lang::load_task;
use tfa_runtime::controller::{DynController, NameList};

/// A nominal UR10 configuration with the tool pointing down (the
/// simulator's start pose, `tfa_sim::cell::Q0`, to 1e-4 rad).
#[allow(clippy::approx_constant)]
const Q0: [f64; 6] = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0];
/// Random states per task.
const SAMPLES: usize = 300;
/// Ticks of the trajectory.
const TICKS: usize = 200;
/// The control period, s.
const DT: f64 = 0.005;

/// The outputs of one tick.
#[derive(Serialize)]
struct Out {
    u_q: Vec<f64>,
    u_v: Vec<f64>,
    xhat_u_dot: Vec<f64>,
    dhat: Vec<f64>,
    xhat_u: Vec<f64>,
    x_v: Vec<f64>,
    task_errors: Vec<f64>,
    prediction_errors: Vec<f64>,
    events: Vec<bool>,
    named: Vec<f64>,
    saturated: Vec<bool>,
    time: f64,
}

/// One tick: the state set before it (samples only), its slots, its
/// outputs.
#[derive(Serialize)]
struct Tick {
    x_v: Vec<f64>,
    xhat_u: Vec<f64>,
    t: f64,
    values: Vec<f64>,
    switches: Vec<bool>,
    out: Out,
}

/// One Rust side's vectors.
#[derive(Serialize)]
struct Side {
    /// Single ticks from random states (the ones both sides could step:
    /// a state the controller refuses is skipped).
    samples: Vec<Tick>,
    /// Random states the controller refused.
    refused: usize,
    /// Consecutive ticks from the initial state.
    trajectory: Vec<Tick>,
}

/// The vectors of one task.
#[derive(Serialize)]
struct TaskVectors {
    name: String,
    task_file: String,
    input_value_names: Vec<String>,
    switch_names: Vec<String>,
    generated: Side,
    interpreted: Side,
}

fn names(c: &dyn DynController, list: NameList) -> Vec<String> {
    (0..c.count(list))
        .filter_map(|i| c.name(list, i).map(str::to_owned))
        .collect()
}

/// The random inputs of one state, for the slots `values`/`switches` and
/// the state names of `c`.
struct State {
    x_v: Vec<f64>,
    xhat_u: Vec<f64>,
    t: f64,
    values: Vec<f64>,
    switches: Vec<bool>,
}

fn sample(r: &mut ChaCha8Rng, c: &dyn DynController) -> State {
    let virtuals = names(c, NameList::Virtuals);
    // Scenario 1 has no redundancy: keep it nearer the nominal pose.
    let spread = if virtuals.iter().any(|n| n == "x_v1") {
        0.3
    } else {
        0.1
    };
    let x_v: Vec<f64> = virtuals
        .iter()
        .map(|n| match n.as_str() {
            "x_v1" => r.random_range(-0.5..0.5),
            _ => r.random_range(-0.005..0.005),
        })
        .collect();
    let v = |name: &str| {
        virtuals
            .iter()
            .position(|n| n == name)
            .map_or(0.0, |k| x_v[k])
    };
    let xhat_u: Vec<f64> = names(c, NameList::Uncertainties)
        .iter()
        .map(|n| match n.as_str() {
            "x_u1" => std::f64::consts::FRAC_PI_2 + v("x_v1") + r.random_range(-0.5..0.5),
            "x_u2" => v("x_v2") + r.random_range(0.0..0.008),
            _ => r.random_range(-0.01..0.01),
        })
        .collect();
    let mut values = vec![0.0; c.count(NameList::InputValues)];
    let mut switches = vec![false; c.count(NameList::Switches)];
    c.default_slots(&mut values, &mut switches);
    for (k, name) in names(c, NameList::InputValues).iter().enumerate() {
        values[k] = match name.as_str() {
            "dt" => DT,
            "f_d" => r.random_range(5.0..15.0),
            "v_d" => r.random_range(0.0..0.05),
            "f_s.x" => r.random_range(2.0..20.0),
            "f_s.y" | "f_s.z" => r.random_range(-3.0..3.0),
            n if n.starts_with("q.") => {
                Q0.get(k).copied().unwrap_or(0.0) + r.random_range(-spread..spread)
            }
            n if n.starts_with("goal_") => values[k] + r.random_range(-0.3..0.3),
            _ => values[k],
        };
    }
    for s in &mut switches {
        *s = r.random_bool(0.5);
    }
    State {
        x_v,
        xhat_u,
        t: r.random_range(0.0..10.0),
        values,
        switches,
    }
}

fn outputs(c: &dyn DynController) -> Option<Out> {
    let o = c.outputs()?;
    Some(Out {
        u_q: o.u_q.to_vec(),
        u_v: o.u_v.to_vec(),
        xhat_u_dot: o.xhat_u_dot.to_vec(),
        dhat: o.dhat.to_vec(),
        xhat_u: o.xhat_u.to_vec(),
        x_v: o.x_v.to_vec(),
        task_errors: o.task_errors.to_vec(),
        prediction_errors: o.prediction_errors.to_vec(),
        events: o.events.to_vec(),
        named: o.named.to_vec(),
        saturated: o.saturated.to_vec(),
        time: o.time,
    })
}

/// The vectors of one Rust side: `states` stepped from each state, then
/// a trajectory from the initial state.
fn side(c: &mut dyn DynController, states: &[State]) -> Side {
    let mut samples = Vec::new();
    let mut refused = 0;
    for s in states {
        c.reset();
        let stepped = c
            .set_state(&s.x_v, &s.xhat_u, s.t)
            .and_then(|()| c.step_slots(&s.values, &s.switches));
        match (stepped, outputs(c)) {
            (Ok(()), Some(out)) => samples.push(Tick {
                x_v: s.x_v.clone(),
                xhat_u: s.xhat_u.clone(),
                t: s.t,
                values: s.values.clone(),
                switches: s.switches.clone(),
                out,
            }),
            _ => refused += 1,
        }
    }
    // A trajectory from the initial state: the joints integrate the
    // commanded velocities, the force oscillates about 10 N, rejection
    // switches on half-way.
    c.reset();
    let mut values = vec![0.0; c.count(NameList::InputValues)];
    let mut switches = vec![false; c.count(NameList::Switches)];
    c.default_slots(&mut values, &mut switches);
    let value_names = names(c, NameList::InputValues);
    let switch_names = names(c, NameList::Switches);
    let n_q = c.count(NameList::Joints);
    values[..n_q].copy_from_slice(&Q0[..n_q.min(6)]);
    let mut trajectory = Vec::new();
    for k in 0..TICKS {
        let t = k as f64 * DT;
        for (i, name) in value_names.iter().enumerate() {
            match name.as_str() {
                "dt" => values[i] = DT,
                "f_s.x" => values[i] = 10.0 + 2.0 * (3.0 * t).sin(),
                "f_s.y" => values[i] = 0.5 * (2.0 * t).cos(),
                "v_d" => values[i] = 0.04,
                _ => {}
            }
        }
        for (i, name) in switch_names.iter().enumerate() {
            if name.starts_with("reject") {
                switches[i] = k >= TICKS / 2;
            }
            if name == "moving" {
                switches[i] = true;
            }
        }
        if c.step_slots(&values, &switches).is_err() {
            break;
        }
        let Some(out) = outputs(c) else { break };
        trajectory.push(Tick {
            x_v: Vec::new(),
            xhat_u: Vec::new(),
            t,
            values: values.clone(),
            switches: switches.clone(),
            out,
        });
        for (v, u) in values.iter_mut().zip(&trajectory[k].out.u_q) {
            *v += u * DT;
        }
    }
    Side {
        samples,
        refused,
        trajectory,
    }
}

fn task_vectors(module: &str, repo: &Path) -> Result<TaskVectors, String> {
    let task_file = repo.join("examples/tasks").join(format!("{module}.tfa"));
    let task = load_task(&task_file).map_err(|d| d.to_string())?;
    let mut interpreted = InterpretedTask::new(&task).map_err(|e| e.to_string())?;
    let mut r = ChaCha8Rng::seed_from_u64(17);
    let states: Vec<State> = (0..SAMPLES).map(|_| sample(&mut r, &interpreted)).collect();
    let generated = tfa_generated::with_controller(module, |c, _| {
        (
            names(c, NameList::InputValues),
            names(c, NameList::Switches),
            side(c, &states),
        )
    })
    .ok_or_else(|| format!("no generated controller `{module}`"))?;
    let (input_value_names, switch_names, generated) = generated;
    if input_value_names != names(&interpreted, NameList::InputValues)
        || switch_names != names(&interpreted, NameList::Switches)
    {
        return Err(format!(
            "{module}: the generated and the interpreted controller's slots differ"
        ));
    }
    let interpreted = side(&mut interpreted, &states);
    Ok(TaskVectors {
        name: module.to_owned(),
        task_file: task_file.display().to_string(),
        input_value_names,
        switch_names,
        generated,
        interpreted,
    })
}

fn main() -> ExitCode {
    let Some(out) = std::env::args_os().nth(1).map(PathBuf::from) else {
        eprintln!("usage: python_vectors OUT.json");
        return ExitCode::from(2);
    };
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let repo = std::fs::canonicalize(&repo).unwrap_or(repo);
    let mut all = Vec::new();
    for module in tfa_generated::CONTROLLERS {
        match task_vectors(module, &repo) {
            Ok(v) => {
                println!(
                    "{module}: {} samples ({} / {} refused, generated / interpreted), {} / {} trajectory ticks",
                    v.generated.samples.len(),
                    v.generated.refused,
                    v.interpreted.refused,
                    v.generated.trajectory.len(),
                    v.interpreted.trajectory.len()
                );
                all.push(v);
            }
            Err(e) => {
                eprintln!("python_vectors: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    let text = match serde_json::to_string(&all) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("python_vectors: {e}");
            return ExitCode::FAILURE;
        }
    };
    if let Err(e) = std::fs::write(&out, text) {
        eprintln!("python_vectors: cannot write {}: {e}", out.display());
        return ExitCode::FAILURE;
    }
    ExitCode::SUCCESS
}
