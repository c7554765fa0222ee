//! Generates the controllers of `tasks/fig1/force_1dof.tfa` and
//! `tasks/contour_scenario2.tfa` into `$OUT_DIR` (see
//! `src/bin/force-1dof-generated.rs`).

fn main() {
    if let Err(e) = tfa_codegen::Config::new()
        .task("tasks/fig1/force_1dof.tfa")
        .task("tasks/contour_scenario2.tfa")
        .generate()
    {
        // Display, not Debug: `file:line:col: error: ...` with the source line.
        eprintln!("{e}");
        std::process::exit(1);
    }
}
