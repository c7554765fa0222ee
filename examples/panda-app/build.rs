//! Generates the controller of `tasks/panda_reach.tfa` into
//! `$OUT_DIR/panda_reach.rs`.

fn main() {
    if let Err(e) = tfa_codegen::Config::new()
        .task("tasks/panda_reach.tfa")
        .generate()
    {
        eprintln!("{e}");
        std::process::exit(1);
    }
}
