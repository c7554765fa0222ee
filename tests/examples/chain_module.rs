//! Writes the generated pose controller of the `n`-joint synthetic chain
//! (`tfa_tests::chain_pose_task`, as the benchmark's `build.rs` emits it)
//! to `<dir>/chain<n>.rs`, for `tests/benches/compile_chains.sh`.
//!
//! `cargo run --release -p tfa-tests --example chain_module -- <n> <dir>`

use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(n), Some(dir)) = (
        args.first().and_then(|n| n.parse::<usize>().ok()),
        args.get(1),
    ) else {
        eprintln!("usage: chain_module <joints> <dir>");
        return ExitCode::from(2);
    };
    let result = tfa_tests::chain_pose_task(n).and_then(|task| {
        tfa_codegen::emit::emit_task(&task, &tfa_codegen::emit::EmitOptions::default())
            .map_err(|e| e.to_string())
    });
    match result {
        Ok((text, stats)) => {
            let path = std::path::Path::new(dir).join(format!("chain{n}.rs"));
            if let Err(e) = std::fs::write(&path, text) {
                eprintln!("{}: {e}", path.display());
                return ExitCode::FAILURE;
            }
            println!(
                "{}: {} lets in {} evaluate functions",
                path.display(),
                stats.lets,
                stats.evaluate_parts.max(1)
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("chain {n}: {e}");
            ExitCode::FAILURE
        }
    }
}
