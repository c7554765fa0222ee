//! The checked-in generated controllers under `generated/src/` are exactly
//! what the generator produces from the task files now. `UPDATE_GENERATED=1`
//! rewrites them.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use tfa_codegen::emit::{EmitOptions, emit_task};
use tfa_codegen::lang::load_task;
use tfa_tests::examples_path;

/// (task file under examples/, generated module file under generated/src/)
pub const GENERATED: &[(&str, &str)] = &[
    ("tasks/contour_scenario1.tfa", "contour_scenario1.rs"),
    ("tasks/contour_scenario2.tfa", "contour_scenario2.rs"),
];

#[test]
fn generated_crate_is_up_to_date() {
    let update = std::env::var_os("UPDATE_GENERATED").is_some_and(|v| v == "1");
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../generated/src");
    let mut stale = Vec::new();
    for (task_file, module) in GENERATED {
        let task = load_task(examples_path(task_file)).unwrap();
        let opts = EmitOptions {
            source: format!("examples/{task_file}"),
            ..EmitOptions::default()
        };
        let (text, stats) = emit_task(&task, &opts).unwrap();
        // Same input, same bytes.
        assert_eq!(
            emit_task(&task, &opts).unwrap().0,
            text,
            "{task_file}: not deterministic"
        );
        let path = dir.join(module);
        let current = std::fs::read_to_string(&path).unwrap_or_default();
        println!(
            "{module}: {} lets, {} bytes, {} Jacobian nonzeros",
            stats.lets,
            text.len(),
            stats.nonzeros
        );
        if current != text {
            if update {
                std::fs::write(&path, &text).unwrap();
            } else {
                stale.push(path.display().to_string());
            }
        }
    }
    assert!(
        stale.is_empty(),
        "stale generated code: {stale:?}; rerun with UPDATE_GENERATED=1"
    );
}
