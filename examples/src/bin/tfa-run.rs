//! `tfa-run`: a task on a UR robot with a force/torque sensor (or on
//! `tfa-sim`, which speaks the same protocols). Any task runs under the
//! generic deployed run (`tfa_runtime::deploy::cell`): a task file
//! interpreted (`--task FILE`) or a generated controller
//! (`--controller NAME`), with its bindings, phases and monitor actions;
//! without either, the contour-following application (its generated
//! controller, or `--contour-task FILE` interpreted) with its own options.
//!
//! ```text
//! tfa-sim &                                    # or a real robot and sensor
//! tfa-run --controller joint_move --set goal_wrist_3=0.3 --log move.csv
//! tfa-run --task examples/tasks/joint_move.tfa --dry-run --duration 2
//! tfa-run --robot 127.0.0.1 --force netft:127.0.0.1:49152:8080 --duration 30 --log run.csv
//! tfa-run --contour-task examples/tasks/contour_scenario2.tfa --set K2=4 --reject d1+d2 ...
//! ```
//!
//! Exit status: 0 after an orderly end (duration reached, or the task's
//! `stop`); 1 after a
//! SAFE-STOP (the cause is printed); 2 when an option or the set-up was
//! wrong, before the robot moved; 3 when the stop sequence did not complete
//! within 5 s of a termination signal (a fresh dashboard connection then
//! sent `stop`; the control program's own stall stop holds too); 128 + the
//! signal after a termination signal ended the run in order (130 SIGINT,
//! 143 SIGTERM, 129 SIGHUP, 131 SIGQUIT). A second signal never skips the
//! stop sequence.

use std::process::ExitCode;

use clap::Parser;
use tfa_examples::deploy;
use tfa_examples::run_options::{Mode, RunArgs, prepare, prepare_task};
use tfa_runtime::deploy::cli::{install_termination, print_report, run_config};

fn main() -> ExitCode {
    let args = RunArgs::parse();
    match args.mode() {
        Mode::Contour => contour(&args),
        Mode::Task(path) => generic(&args, |cfg, sets| {
            let task = match tfa_codegen::lang::load_task(&path) {
                Ok(t) => t,
                Err(d) => return fail(&d.to_string()),
            };
            if let Err(d) = task.deployment.check() {
                return fail(&d.to_string());
            }
            let mut ctl = match tfa_codegen::interpreted_task::InterpretedTask::new(&task) {
                Ok(c) => c,
                Err(e) => return fail(&format!("{}: {e}", path.display())),
            };
            let resolved = ctl.deployment().clone();
            let parts = resolved.parts();
            let dep = parts.deployment();
            let name = format!("tfa-run {} (interpreted)", path.display());
            run_config(&name, cfg, sets, &mut ctl, &dep)
        }),
        Mode::Controller(name) => generic(&args, |cfg, sets| {
            let label = format!("tfa-run {name} (generated)");
            tfa_generated::with_controller(&name, |ctl, dep| {
                run_config(&label, cfg, sets, ctl, dep)
            })
            .unwrap_or_else(|| {
                fail(&format!(
                    "--controller {name}: no such generated controller (known: {})",
                    tfa_generated::CONTROLLERS.join(", ")
                ))
            })
        }),
    }
}

fn fail(message: &str) -> ExitCode {
    eprintln!("error: {message}");
    ExitCode::from(2)
}

/// A generic run: the options validated, then `run`.
fn generic(
    args: &RunArgs,
    run: impl FnOnce(&tfa_runtime::deploy::cell::CellConfig, &[(String, f64)]) -> ExitCode,
) -> ExitCode {
    match prepare_task(args) {
        Ok(p) => {
            println!("{}", p.calibration_note);
            run(&p.config, &p.sets)
        }
        Err(e) => fail(&e.to_string()),
    }
}

/// The contour application.
fn contour(args: &RunArgs) -> ExitCode {
    let mut run = match prepare(args) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let term = match install_termination("tfa-run", &run.config.cell.robot) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: cannot install the signal handlers: {e}");
            return ExitCode::from(2);
        }
    };
    println!(
        "tfa-run: {} on {} (force: {:?}, rate: {:?}{})",
        run.controller.label(),
        args.cell.robot,
        // `prepare` refuses a contour run without a sensor.
        run.config
            .cell
            .force
            .map_or_else(|| "none".to_owned(), |f| format!("{f:?}")),
        run.config.cell.pacing,
        if run.config.cell.dry_run {
            ", DRY RUN: zero velocity"
        } else {
            ""
        }
    );
    let p = &run.params;
    println!(
        "parameters: K1..K5 = {:?} 1/s, L1, L2 = {:?} 1/s, K_stiff = {} N/m, force_gate = {} N, f_max = {} N, sensor_offset = {} m, tool_length = {} m (p_z_c from the start pose)",
        p.k, p.l, p.k_stiff, p.force_gate, p.f_max, p.sensor_offset, p.tool_length
    );
    println!("{}", run.calibration_note);
    for o in &run.overrides {
        println!(
            "override: {} = {} (the task has {}; {})",
            o.name, o.value, o.task_value, o.option
        );
    }
    let result = deploy::run(&run.config, run.controller.as_mut(), term.flag());
    term.finished();
    match result {
        Ok(report) => {
            println!(
                "force error while following: mean {:.3} N, RMS {:.3} N over {} ticks",
                report.force_error.0, report.force_error.1, report.force_error.2
            );
            print_report(&report.cell, args.cell.log.as_ref());
            ExitCode::from(report.exit_code())
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
