//! `cargo run -p tfa-panda-example`: the Panda reaches a target 5 cm from
//! where it was taught, from its ready pose, at 1 kHz.

fn main() -> std::process::ExitCode {
    let p_nom = [0.45, 0.1, 0.4];
    let offset = [0.03, -0.04, 0.02];
    match tfa_panda_example::reach(tfa_panda_example::READY, p_nom, offset, 8.0, 1000.0) {
        Ok(r) => {
            println!("| quantity | value |");
            println!("|---|---|");
            match r.settled_after {
                Some(t) => println!("| within 1e-4 m of the seen target after | {t:.3} s |"),
                None => println!("| within 1e-4 m of the seen target after | never |"),
            }
            println!("| flange to target at 8 s | {:.2e} m |", r.distance);
            println!(
                "| estimated offset error at 8 s | {:.2e} m |",
                r.offset_error
            );
            println!(
                "| peak joint speed | {:.0} % of its limit |",
                100.0 * r.peak_speed
            );
            println!(
                "| relaxed ticks (hard rows infeasible) | {} |",
                r.relaxed_ticks
            );
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!(
                "{}",
                <tfa_panda_example::panda_reach::Controller as tfa_runtime::Controller>::describe(
                    e
                )
            );
            std::process::ExitCode::FAILURE
        }
    }
}
