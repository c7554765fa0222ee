//! The deployment statements of the task language: sensors, input
//! bindings and set-points, phases and monitor actions. What a valid file
//! elaborates to, and each load error with its exact line and column.

#![allow(clippy::unwrap_used, clippy::expect_used)]

/// Named `lang` so that `cargo test lang` selects these tests.
mod lang {
    use std::path::PathBuf;

    use tfa_codegen::lang::{Diagnostics, parse_task};
    use tfa_codegen::task::Task;
    use tfa_codegen::task::deploy::{
        LowPassDecl, SensorKind, SettingValue, SignalBinding, Source, Then, When,
    };

    fn lang_dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/lang")
    }

    /// A task around `deploy` (from line 8 on): one virtual state `x`, a
    /// row using every input, monitors `contact`, `lost`, `far`.
    fn task(deploy: &str) -> Result<Task, Diagnostics> {
        let text = format!(
            "virtual x = 0;
param f_max = 50;
switch reject = off;
monitor contact: x > 5;
monitor lost: x < 1;
monitor far: x > 100;
let used = 0;
{deploy}
task g: x -> 0, K = 1;
"
        );
        parse_task(&text, "deploy.tfa", &lang_dir())
    }

    fn fails(deploy: &str) -> Diagnostics {
        match task(deploy) {
            Ok(_) => panic!("accepted:\n{deploy}"),
            Err(d) => d,
        }
    }

    /// Asserts that `d` holds exactly `expected` (line, column, message
    /// fragment), in order.
    fn assert_diags(d: &Diagnostics, expected: &[(usize, usize, &str)]) {
        let got: Vec<(usize, usize, &str)> =
            d.0.iter()
                .map(|x| (x.line, x.column, x.message.as_str()))
                .collect();
        assert_eq!(got.len(), expected.len(), "diagnostics:\n{d}");
        for (g, e) in got.iter().zip(expected) {
            assert_eq!((g.0, g.1), (e.0, e.1), "position of `{}`; all:\n{d}", e.2);
            assert!(g.2.contains(e.2), "`{}` does not contain `{}`", g.2, e.2);
        }
    }

    fn check(deploy: &str, expected: &[(usize, usize, &str)]) {
        assert_diags(&fails(deploy), expected);
    }

    const CONTOUR_LIKE: &str = r#"sensor ft: force_torque;
input f_s: vector from ft.force, bias = 0.2 s, lowpass = 1 Hz, order = 2, unit = "N";
input d_m from robot.analog_in(0), scale = 0.02, offset = 0.05, valid = 0 .. 10, unit = "m";
input f_d = 10, range = 0 .. 40, unit = "N";
input v_d = 0.04;
phase approach { v_d = 0; when contact -> settle; }
phase settle {
    after 1 s -> follow;
}
phase follow {
    v_d = 0.04;
    reject = on after 5 s;
    when lost for 50ms -> safe_stop("contact lost");
    after 30 s -> stop;
}
monitor too_far: d_m > 0.2 => safe_stop("stand-off above 0.2 m");
monitor hard: norm(f_s) > f_max for 20 ms => safe_stop("contact lost");"#;

    /// Gravity compensation of a sensor's tool: a constant or parameter
    /// mass, a centre of mass for the torque, the sensor's frame.
    #[test]
    fn gravity_compensation_elaborates_and_its_errors_are_placed() {
        use tfa_codegen::task::deploy::{GravityDecl, MassDecl};
        let ok = "param m_tool = 1.2;
sensor ft: force_torque, frame = frame(rot_x(f_max / 100), vector(0, 0, 0.1));
input f_s: vector from ft.force, gravity = m_tool, bias = 0.2 s;
input t_s: vector from ft.torque, gravity = 0.8, com = vector(0, 0, 0.05);";
        let t = task(ok).map_err(|d| d.to_string()).unwrap();
        let d = &t.deployment;
        assert!(d.sensors[0].frame.is_some());
        let grav = |n: &str| match &d.binding(n).unwrap().source {
            Source::Signal(b) => b.gravity.clone(),
            other => panic!("{other:?}"),
        };
        assert_eq!(
            grav("f_s"),
            Some(GravityDecl {
                mass: MassDecl::Param("m_tool".into()),
                com: [0.0; 3]
            })
        );
        assert_eq!(
            grav("t_s"),
            Some(GravityDecl {
                mass: MassDecl::Value(0.8),
                com: [0.0, 0.0, 0.05]
            })
        );
        // No frame for the sensor.
        check(
            "sensor ft: force_torque;\ninput f_s: vector from ft.force, gravity = 1;",
            &[(
                9,
                34,
                "gravity compensation needs the orientation of sensor `ft`",
            )],
        );
        // Not a sensor's signal.
        check(
            "input d from robot.analog_in(0), gravity = 1;",
            &[(8, 34, "gravity compensation is for a force/torque sensor's")],
        );
        // A negative mass; `com` on the force; `com` without a mass.
        check(
            "sensor ft: force_torque, frame = translation(vector(0, 0, 1));\ninput f_s: vector from ft.force, gravity = -1;",
            &[(9, 44, "must be finite and >= 0 kg, found -1")],
        );
        check(
            "sensor ft: force_torque, frame = translation(vector(0, 0, 1));\ninput f_s: vector from ft.force, gravity = 1, com = vector(0, 0, 1);",
            &[(9, 47, "`com` matters for the torque only")],
        );
        check(
            "sensor ft: force_torque, frame = translation(vector(0, 0, 1));\ninput tq: vector from ft.torque, com = vector(0, 0, 1);",
            &[(9, 34, "give its mass too")],
        );
        // A frame that is not one, or that depends on a state.
        check(
            "sensor ft: force_torque, frame = vector(0, 0, 1);",
            &[(
                8,
                34,
                "the frame of sensor `ft` must be a frame, found vector",
            )],
        );
        check(
            "sensor ft: force_torque, frame = frame(rot_z(x), vector(0, 0, 0));",
            &[(
                8,
                34,
                "from the joint positions and parameters only; it depends on `x`",
            )],
        );
        check(
            "sensor ft: force_torque, mount = translation(vector(0, 0, 1));",
            &[(
                8,
                26,
                "unknown option `mount` for a sensor (expected `frame`)",
            )],
        );
    }

    #[test]
    fn a_complete_deployment_elaborates_to_names_values_and_si_units() {
        let t = task(CONTOUR_LIKE).map_err(|d| d.to_string()).unwrap();
        let d = &t.deployment;
        assert_eq!(d.sensors.len(), 1);
        assert_eq!(d.sensors[0].name, "ft");
        assert_eq!(d.sensors[0].kind, SensorKind::ForceTorque);
        assert_eq!(
            d.binding("f_s").unwrap().source,
            Source::Signal(SignalBinding {
                signal: "ft.force".into(),
                scale: 1.0,
                offset: 0.0,
                valid: None,
                bias: Some(0.2),
                lowpass: Some(LowPassDecl {
                    cutoff_hz: 1.0,
                    order: 2
                }),
                gravity: None,
            })
        );
        let dm = d.binding("d_m").unwrap();
        assert_eq!(dm.unit.as_deref(), Some("m"));
        assert_eq!(dm.origin.to_string(), "deploy.tfa:10:7");
        let Source::Signal(b) = &dm.source else {
            panic!("{dm:?}")
        };
        assert_eq!(b.signal, "robot.analog_in(0)");
        assert_eq!(
            (b.scale, b.offset, b.valid),
            (0.02, 0.05, Some((0.0, 10.0)))
        );
        assert_eq!(
            d.binding("f_d").unwrap().source,
            Source::SetPoint {
                default: vec![10.0],
                range: Some((0.0, 40.0))
            }
        );
        // A default without options is a set-point too.
        assert_eq!(
            d.binding("v_d").unwrap().source,
            Source::SetPoint {
                default: vec![0.04],
                range: None
            }
        );
        assert!(d.check().is_ok());

        let names: Vec<&str> = d.phases.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["approach", "settle", "follow"]);
        let approach = &d.phases[0];
        assert_eq!(approach.settings[0].name, "v_d");
        assert_eq!(approach.settings[0].value, SettingValue::Value(0.0));
        assert_eq!(approach.settings[0].after, None);
        assert_eq!(
            approach.transitions[0].when,
            When::Monitor {
                name: "contact".into(),
                hold: None
            }
        );
        assert_eq!(approach.transitions[0].then, Then::Phase("settle".into()));
        assert_eq!(d.phases[1].transitions[0].when, When::After(1.0));
        let follow = &d.phases[2];
        assert_eq!(follow.settings[1].name, "reject");
        assert_eq!(follow.settings[1].value, SettingValue::Switch(true));
        assert_eq!(follow.settings[1].after, Some(5.0));
        assert_eq!(
            follow.transitions[0].when,
            When::Monitor {
                name: "lost".into(),
                hold: Some(0.05)
            }
        );
        assert_eq!(
            follow.transitions[0].then,
            Then::SafeStop("contact lost".into())
        );
        assert_eq!(follow.transitions[1].then, Then::Stop);
        assert_eq!(follow.transitions[1].origin.to_string(), "deploy.tfa:21:5");

        assert_eq!(d.actions.len(), 2);
        assert_eq!(
            d.actions[0].when,
            When::Monitor {
                name: "too_far".into(),
                hold: None
            }
        );
        assert_eq!(
            d.actions[1].when,
            When::Monitor {
                name: "hard".into(),
                hold: Some(0.02)
            }
        );
        // Each cause once, monitor actions first.
        assert_eq!(d.causes(), ["stand-off above 0.2 m", "contact lost"]);
        // The deployment statements do not change the controller.
        assert_eq!(t.monitors.len(), 5);
        assert_eq!(t.inputs.len(), 5);
    }

    #[test]
    fn the_fuzz_seed_with_every_deployment_statement_loads_and_deploys() {
        let t = tfa_codegen::lang::load_task(lang_dir().join("ok_deploy.tfa"))
            .map_err(|d| d.to_string())
            .unwrap();
        let d = &t.deployment;
        d.check().map_err(|d| d.to_string()).unwrap();
        assert_eq!(d.bindings.len(), 6);
        assert_eq!(d.phases.len(), 3);
        assert_eq!(d.actions.len(), 2);
        assert_eq!(d.actions[1].then, Then::Stop);
    }

    #[test]
    fn an_unbound_input_is_an_error_when_deployed_only() {
        let t = task("input f_s: vector;\ninput a;")
            .map_err(|d| d.to_string())
            .unwrap();
        let d = t.deployment.check().unwrap_err();
        assert_diags(
            &d,
            &[
                (
                    8,
                    7,
                    "input `f_s` is not bound: write where it comes from (`from ft.force`) or give it a set-point (`= value`)",
                ),
                (9, 7, "input `a` is not bound"),
            ],
        );
        assert!(
            d.to_string()
                .starts_with("deploy.tfa:8:7: error: input `f_s` is not bound")
        );
    }

    #[test]
    fn a_binding_to_an_unknown_signal() {
        check(
            "sensor ft: force_torque;\ninput a from robot.analog_in(2);",
            &[(9, 14, "`robot.analog_in(2)` is not a signal")],
        );
        check(
            "input f: vector from jr3.force;",
            &[(8, 22, "`jr3.force` is not a signal: unknown device `jr3`")],
        );
        check(
            "sensor ft: force_torque;\ninput f: vector from ft.torq;",
            &[(9, 22, "`ft.torq` is not a signal")],
        );
        check(
            "input q from robot.q;",
            &[(
                8,
                14,
                "the joint positions are inputs of every task already",
            )],
        );
        check(
            "sensor ft: force_torque;\ninput f from ft.force;",
            &[(9, 14, "`ft.force` is a vector, input `f` is a scalar")],
        );
        check(
            "sensor ft: strain_gauge;",
            &[(8, 12, "unknown kind of sensor `strain_gauge`")],
        );
        check(
            "input f from;",
            &[(8, 13, "expected a signal after `from`")],
        );
    }

    #[test]
    fn conditioning_options_are_checked() {
        check(
            "input a from robot.analog_in(0), bias = 0.2;",
            &[(
                8,
                41,
                "expected the time the bias is averaged over with its unit (`1 s` or `1 ms`)",
            )],
        );
        check(
            "input a from robot.analog_in(0), lowpass = 1 s;",
            &[(
                8,
                46,
                "unknown unit `s` for the low-pass cutoff (expected `1 Hz`)",
            )],
        );
        check(
            "input a from robot.analog_in(0), order = 2;",
            &[(
                8,
                34,
                "`order` is the low-pass filter's: give its cutoff too",
            )],
        );
        check(
            "input a from robot.analog_in(0), lowpass = 1 Hz, order = 9;",
            &[(8, 50, "`order` must be a whole number from 1 to 8, found 9")],
        );
        check(
            "input a from robot.analog_in(0), valid = 10 .. 0;",
            &[(8, 42, "`valid` of input `a` is empty (10 > 0)")],
        );
        check(
            "input a = 50, range = 0 .. 40;",
            &[(
                8,
                15,
                "the default of input `a` (50) is outside its range 0 .. 40",
            )],
        );
        check(
            "input a = 1, bias = 1 s;",
            &[(8, 14, "`bias` conditions a signal: bind the input first")],
        );
        check(
            "input a from time, range = 0 .. 1;",
            &[(
                8,
                20,
                "unknown option `range` for an input bound to a signal",
            )],
        );
    }

    #[test]
    fn a_phase_cycle_with_no_exit() {
        check(
            "phase a { after 1 s -> b; }\nphase b { when contact -> c; }\nphase c { after 2 s -> b; }",
            &[(9, 7, "phase `b` is on a cycle of phases with no way out")],
        );
        // A stop on the cycle, or a way out of it, makes it fine.
        for ok in [
            "phase a { after 1 s -> b; }\nphase b { when contact -> c; }\nphase c { after 2 s -> b; when far -> stop; }",
            "phase a { after 1 s -> b; }\nphase b { when contact -> c; }\nphase c { after 2 s -> b; when far -> d; }\nphase d {}",
        ] {
            task(ok).map_err(|d| d.to_string()).unwrap();
        }
        // A global action does not count as a way out.
        check(
            "phase a { after 1 s -> b; }\nphase b { after 1 s -> a; }\nmonitor stuck: x > 1000 => stop;",
            &[(8, 7, "phase `a` is on a cycle of phases with no way out")],
        );
    }

    #[test]
    fn an_unreachable_phase() {
        check(
            "phase a { after 1 s -> stop; }\nphase b { after 1 s -> stop; }",
            &[(
                9,
                7,
                "phase `b` cannot be reached: no transition leads to it from `a`, the first phase",
            )],
        );
    }

    #[test]
    fn an_action_on_an_unknown_monitor_or_phase() {
        check(
            "phase a { when contakt -> stop; }",
            &[(8, 16, "unknown monitor `contakt` (did you mean `contact`?)")],
        );
        check(
            "phase a { when used -> stop; }",
            &[(8, 16, "`used` is not a monitor")],
        );
        check(
            "phase a { when contact -> folow; }\nphase follow {}",
            &[(8, 27, "unknown phase `folow` (did you mean `follow`?)")],
        );
        check(
            "monitor m: x > 1000 => approach;",
            &[(
                8,
                24,
                "unknown phase `approach`: the task declares no phase",
            )],
        );
        check(
            "phase a { when contact -> safe_stop(lost); }",
            &[(8, 27, "`safe_stop` takes its cause as a text in quotes")],
        );
        check(
            "phase a { when contact for 50 -> stop; }",
            &[(
                8,
                28,
                "expected how long the monitor must hold with its unit",
            )],
        );
        check(
            "phase a { when contact stop; }",
            &[(8, 28, "expected `->` and where the transition leads")],
        );
    }

    #[test]
    fn a_switch_or_input_set_twice_at_once() {
        check(
            "phase a { reject = on; reject = off; after 1 s -> stop; }",
            &[(
                8,
                24,
                "`reject` is set twice on entering phase `a` (first at deploy.tfa:8:11)",
            )],
        );
        check(
            "input v = 0;\nphase a { v = 1 after 2 s; v = 2 after 2 s; }",
            &[(9, 28, "`v` is set twice 2 s into phase `a`")],
        );
        // At different times, it is a schedule.
        task("input v = 0;\nphase a { v = 1; v = 2 after 2 s; v = 3 after 3 s; }")
            .map_err(|d| d.to_string())
            .unwrap();
    }

    #[test]
    fn what_a_phase_may_set() {
        check(
            "sensor ft: force_torque;\ninput f: vector from ft.force;\nphase a { f = 0; }",
            &[(
                10,
                11,
                "`f` comes from `ft.force`: a phase sets set-points and switches",
            )],
        );
        check(
            "phase a { f_max = 20; }",
            &[(8, 11, "`f_max` is a parameter")],
        );
        check(
            "phase a { rejekt = on; }",
            &[(
                8,
                11,
                "unknown input or switch `rejekt` (did you mean `reject`?)",
            )],
        );
        check(
            "input v = 1, range = 0 .. 2;\nphase a { v = 3; }",
            &[(
                9,
                15,
                "the value of `v` in phase `a` (3) is outside its range 0 .. 2",
            )],
        );
        check(
            "phase a { reject = 2; }",
            &[(8, 20, "expected `on` or `off`")],
        );
        check(
            "phase a { reject = on after -1 s; }",
            &[(
                8,
                29,
                "a time in the phase must be a time of 0 s or more, found -1 s",
            )],
        );
    }

    #[test]
    fn phase_syntax_errors_name_their_place() {
        check(
            "phase a { after 1 s -> stop }",
            &[(8, 28, "expected `;` after the phase's last item")],
        );
        check(
            "phase a after 1 s;",
            &[(8, 9, "expected `{` and the phase's settings")],
        );
        check(
            "phase a { 5 = 1; }",
            &[(8, 11, "expected a setting (`name = value`)")],
        );
        // A `;` after the block is optional; the next statement follows.
        task("phase a { after 1 s -> stop; };\nlet z = 1;")
            .map_err(|d| d.to_string())
            .unwrap();
        task("phase a { after 1 s -> stop; }\nlet z = 1;")
            .map_err(|d| d.to_string())
            .unwrap();
    }

    #[test]
    fn sensors_and_phases_are_not_values() {
        check(
            "sensor ft: force_torque;\nlet y = ft + 1;",
            &[(9, 9, "`ft` names a sensor, not a value")],
        );
        check(
            "phase a { after 1 s -> stop; }\nlet y = a + 1;",
            &[(9, 9, "`a` names a phase, not a value")],
        );
    }
}

mod start_values {
    #![allow(clippy::unwrap_used, missing_docs)]

    use std::path::PathBuf;

    use tfa_codegen::lang::{Diagnostics, load_task, parse_task};
    use tfa_codegen::task::Task;
    use tfa_codegen::task::deploy::StartTarget;

    fn task(line: &str) -> Result<Task, Diagnostics> {
        let text = format!(
            "virtual x = 0;
param f_max = 50;
input a = 1;
{line}
task g: x -> 0, K = 1;
"
        );
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/lang");
        parse_task(&text, "start.tfa", &dir)
    }

    fn error(line: &str) -> (usize, usize, String) {
        let d = task(line)
            .err()
            .unwrap_or_else(|| panic!("accepted: {line}"));
        assert_eq!(d.0.len(), 1, "{d}");
        let x = &d.0[0];
        (x.line, x.column, x.message.clone())
    }

    /// `at_start` values: of joints, parameters and constants only, each at
    /// most once, with file:line:col errors otherwise.
    #[test]
    fn start_values_depend_on_joints_and_parameters_only() {
        let t = task("param k0 = 1, at_start = 2 * f_max;").unwrap();
        assert_eq!(t.deployment.start.len(), 1);
        assert_eq!(
            t.deployment.start[0].target,
            StartTarget::Param("k0".into())
        );
        let (l, c, m) = error("param k1 = 1, at_start = x + 1;");
        assert_eq!((l, c), (4, 26), "{m}");
        assert!(m.contains("the start value of `k1` is taken at the first robot state, from the joint positions and parameters only; it depends on `x`"), "{m}");
        let (l, c, m) = error("param k1 = 1, at_start = a;");
        assert_eq!((l, c), (4, 26), "{m}");
        assert!(m.contains("depends on `a`"), "{m}");
        let (l, c, m) = error("param k1 = 1, at_start = 1, at_start = 2;");
        assert_eq!((l, c), (4, 29), "{m}");
        assert!(m.contains("`at_start` given twice"), "{m}");
        let (l, c, m) = error("param k1 = 1, start = 2;");
        assert_eq!((l, c), (4, 15), "{m}");
        assert!(
            m.contains("unknown option `start` for `param` (expected `at_start`)"),
            "{m}"
        );
    }

    /// The contour task takes its contour height and its first normal
    /// estimate from the start pose.
    #[test]
    fn the_contour_task_declares_its_start_values() {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/tasks");
        let t = load_task(dir.join("contour_scenario2.tfa")).unwrap();
        let targets: Vec<&StartTarget> = t.deployment.start.iter().map(|s| &s.target).collect();
        assert_eq!(
            targets,
            [
                &StartTarget::Param("p_z_c".into()),
                &StartTarget::Estimate("x_u1".into())
            ]
        );
    }
}
