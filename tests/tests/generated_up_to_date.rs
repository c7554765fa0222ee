//! The checked-in generated code under `generated/src/` is exactly what the
//! generator produces now: the controllers from their task files and the
//! UR10 kinematics function from the bundled URDF. `UPDATE_GENERATED=1`
//! rewrites them.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use tfa_codegen::emit::{EmitOptions, Precision, emit_function, emit_task, format_file};
use tfa_codegen::lang::load_task;
use tfa_tests::examples_path;

/// (task file under examples/, generated module file under generated/src/,
/// the module's floating-point type)
pub const GENERATED: &[(&str, &str, Precision)] = &[
    (
        "tasks/contour_scenario1.tfa",
        "contour_scenario1.rs",
        Precision::F64,
    ),
    (
        "tasks/contour_scenario2.tfa",
        "contour_scenario2.rs",
        Precision::F64,
    ),
    ("tasks/joint_move.tfa", "joint_move.rs", Precision::F64),
    (
        "tasks/contour_scenario1.tfa",
        "contour_scenario1_f32.rs",
        Precision::F32,
    ),
    (
        "tasks/contour_scenario2.tfa",
        "contour_scenario2_f32.rs",
        Precision::F32,
    ),
];

/// Makes the text of one generated module.
pub type Generator = fn() -> String;

/// Generated kinematics functions: (module file under generated/src/,
/// generator).
pub const FUNCTIONS: &[(&str, Generator)] = &[("ur10_kinematics.rs", ur10_kinematics)];

/// `generated/src/ur10_kinematics.rs`: `pose_jacobian(q) -> [f64; 48]` of
/// the bundled UR10's `tool0` in `base_link`: position (3), rotation
/// row-major (9), geometric Jacobian `[v; w]` from the kinematic structure,
/// row-major (6 x 6).
fn ur10_kinematics() -> String {
    let urdf = "robots/ur10.urdf";
    let (g, joints, outs) = tfa_tests::ur10_pose_jacobian();
    let names: Vec<&str> = joints
        .iter()
        .map(|&s| g.symbol_info(s).name.as_str())
        .collect();
    let tokens = emit_function(&g, "pose_jacobian", &joints, &outs);
    let text = format_file(tokens, &format!("examples/{urdf}")).unwrap();
    // The stamp, then what the numbers mean, then the code.
    let (stamp, code) = text.split_once('\n').unwrap();
    format!(
        "{stamp}\n\
         //\n\
         // Pose of `tool0` in `base_link` and its geometric Jacobian (from the kinematic\n\
         // structure), straight-line. Input: joint positions (rad)\n\
         //   [{}].\n\
         // Output: position (3, m), rotation row-major (9), Jacobian `[v; w]` row-major\n\
         // (6 x 6, linear rows in m/rad, angular rows in rad/rad, in `base_link`).\n\
         // Regenerate with `UPDATE_GENERATED=1 cargo test -p tfa-tests --test\n\
         // generated_up_to_date`.\n\
         {code}",
        names.join(", ")
    )
}

#[test]
fn generated_crate_is_up_to_date() {
    let update = std::env::var_os("UPDATE_GENERATED").is_some_and(|v| v == "1");
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../generated/src");
    let mut modules = Vec::new();
    for (task_file, module, precision) in GENERATED {
        let task = load_task(examples_path(task_file)).unwrap();
        let opts = EmitOptions {
            source: format!("examples/{task_file}"),
            regenerate: "Regenerate with `UPDATE_GENERATED=1 cargo test -p tfa-tests --test generated_up_to_date`.".into(),
            precision: *precision,
            ..EmitOptions::default()
        };
        let (text, stats) = emit_task(&task, &opts).unwrap();
        // Same input, same bytes.
        assert_eq!(
            emit_task(&task, &opts).unwrap().0,
            text,
            "{task_file}: not deterministic"
        );
        let o = stats.ops;
        println!(
            "{module}: {} lets, {} bytes, {} Jacobian nonzeros; per tick {} add, {} mul, {} div, {} sqrt, {} transcendental, {} abs/min/max",
            stats.lets,
            text.len(),
            stats.nonzeros,
            o.add,
            o.mul,
            o.div,
            o.sqrt,
            o.transcendental,
            o.abs_min_max
        );
        modules.push((*module, text));
    }
    for (module, generate) in FUNCTIONS {
        let text = generate();
        assert_eq!(generate(), text, "{module}: not deterministic");
        println!("{module}: {} bytes", text.len());
        modules.push((*module, text));
    }
    let mut stale = Vec::new();
    for (module, text) in modules {
        let path = dir.join(module);
        let current = std::fs::read_to_string(&path).unwrap_or_default();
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
