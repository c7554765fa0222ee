//! Issue 17 items 2 and 4 against the in-process simulator over loopback:
//! the factory calibration the secondary port publishes is the arm's (the
//! flange pose from the calibration read over the wire matches the
//! simulator's truth; the nominal model is off by the perturbation), the
//! connect-time calibration check refuses another calibration unless
//! allowed, and the robot set-up of the control program (payload, TCP,
//! `zero_ftsensor`) reaches the controller and acts on `actual_TCP_force`.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::time::Duration;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use tfa_codegen::urdf::{DhParams, UR10_URDF, dh_urdf};
use tfa_runtime::proto::rtde::ControllerVersion;
use tfa_runtime::ur::{
    CalibrationCheck, KinematicsInfo, Payload, RobotSetup, UrConfig, UrError, UrRobot,
    read_kinematics,
};
use tfa_sim::plant::kinematics::ChainModel;
use tfa_sim::server::{PayloadSet, SimServer, SimServerConfig};

fn start(
    calibration: KinematicsInfo,
    true_payload: Option<f64>,
    version: ControllerVersion,
) -> SimServer {
    SimServer::start(SimServerConfig {
        calibration,
        true_payload,
        controller_version: version,
        ..SimServerConfig::ephemeral()
    })
    .unwrap()
}

const E_SERIES: ControllerVersion = ControllerVersion {
    major: 5,
    minor: 11,
    bugfix: 0,
    build: 108_249,
};

fn config(sim: &SimServer) -> UrConfig {
    let mut c = UrConfig::new(sim.rtde_addr().ip());
    c.rtde_port = sim.rtde_addr().port();
    c.dashboard_port = sim.dashboard_addr().port();
    c.script_port = sim.script_addr().port();
    c.secondary_port = sim.secondary_addr().port();
    c.stall_cycles = 25;
    c
}

fn pose(p: &[f64; 6]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_scaled_axis(Vector3::new(p[3], p[4], p[5])),
    )
}

/// (translation error m, rotation error rad) of `a` against `b`.
fn error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

#[test]
fn the_published_calibration_is_the_arms_and_the_nominal_model_is_off() {
    for seed in [1u64, 2, 3] {
        let published = tfa_sim::calibration::perturbed(seed);
        let sim = start(published, None, E_SERIES);
        let read = read_kinematics(sim.secondary_addr(), Duration::from_secs(2)).unwrap();
        assert_eq!(read.kinematics, published, "seed {seed}");
        assert_eq!(
            read.version.as_ref().map(|v| (v.major, v.minor)),
            Some((5, 11))
        );
        let k = read.kinematics;
        let calibrated = ChainModel::from_urdf_str(
            &dh_urdf(
                "cal",
                &DhParams {
                    theta: k.theta,
                    a: k.a,
                    d: k.d,
                    alpha: k.alpha,
                },
                &[],
            ),
            "base_link",
            "tool0",
        )
        .unwrap();
        let nominal = ChainModel::from_urdf_str(UR10_URDF, "base_link", "tool0").unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let snap = sim.state();
        let truth = pose(&snap.tool0_pose);
        let with = error(&calibrated.fk(&snap.q).unwrap(), &truth);
        let without = error(&nominal.fk(&snap.q).unwrap(), &truth);
        println!(
            "seed {seed}: flange error with the calibration {:.2e} m / {:.2e} rad, without {:.2} mm / {:.2} mrad",
            with.0,
            with.1,
            without.0 * 1e3,
            without.1 * 1e3
        );
        assert!(with.0 < 1e-9 && with.1 < 1e-9, "seed {seed}: {with:?}");
        // The draws are 1 mm / 1 mrad per value: the nominal model is off
        // by millimetres at the start pose.
        assert!(
            (1e-3..3e-2).contains(&without.0),
            "seed {seed}: nominal off by {} m",
            without.0
        );
    }
    // Without --calibration-seed the nominal rows are published and moved by.
    let sim = start(tfa_sim::calibration::nominal(), None, E_SERIES);
    let read = read_kinematics(sim.secondary_addr(), Duration::from_secs(2)).unwrap();
    assert_eq!(read.kinematics.hash(), KinematicsInfo::UR10_NOMINAL.hash());
    let snap = sim.state();
    let nominal = ChainModel::from_urdf_str(UR10_URDF, "base_link", "tool0").unwrap();
    let e = error(&nominal.fk(&snap.q).unwrap(), &pose(&snap.tool0_pose));
    assert!(e.0 < 1e-9 && e.1 < 1e-9, "{e:?}");
}

#[test]
fn connect_refuses_another_calibration_unless_allowed() {
    let published = tfa_sim::calibration::perturbed(5);
    let sim = start(published, None, E_SERIES);
    let nominal = KinematicsInfo::UR10_NOMINAL.hash();
    let mut c = config(&sim);
    c.calibration = CalibrationCheck::Expect {
        expected: nominal.clone(),
        allow_mismatch: false,
    };
    match UrRobot::connect(c.clone()) {
        Err(e @ UrError::CalibrationMismatch { .. }) => {
            let text = e.to_string();
            assert!(
                text.contains(&nominal) && text.contains(&published.hash()),
                "{text}"
            );
        }
        other => panic!("expected a calibration mismatch, got {other:?}"),
    }
    // Nothing was started.
    assert!(sim.state().program.is_none());
    c.calibration = CalibrationCheck::Expect {
        expected: nominal,
        allow_mismatch: true,
    };
    let mut r = UrRobot::connect(c.clone()).unwrap();
    assert!(r.calibration_mismatch());
    assert_eq!(r.calibration().unwrap().kinematics, published);
    r.stop().unwrap();
    c.calibration = CalibrationCheck::Expect {
        expected: published.hash(),
        allow_mismatch: false,
    };
    let mut r = UrRobot::connect(c).unwrap();
    assert!(!r.calibration_mismatch());
    r.stop().unwrap();
}

fn mean_fz(r: &mut UrRobot, n: usize) -> f64 {
    let mut sum = 0.0;
    for _ in 0..n {
        let s = r.read_state(Duration::from_millis(200)).unwrap();
        r.command_velocity([0.0; 6]).unwrap();
        sum += s.tcp_force[2];
    }
    sum / n as f64
}

#[test]
fn payload_tcp_and_zeroing_reach_the_controller_and_its_force() {
    const G: f64 = tfa_runtime::deploy::STANDARD_GRAVITY;
    // The tool really weighs 1.5 kg; the roller is 2 mm off the contour,
    // so the contact force is zero and actual_TCP_force is the weight the
    // payload model misses.
    let cases: [(Option<Payload>, bool, f64); 3] = [
        (None, false, -1.5 * G),
        (
            Some(Payload {
                mass: 1.0,
                cog: [0.0, 0.01, 0.05],
            }),
            false,
            -0.5 * G,
        ),
        (
            Some(Payload {
                mass: 1.5,
                cog: [0.0, 0.0, 0.06],
            }),
            false,
            0.0,
        ),
    ];
    for (payload, zero, want) in cases {
        let sim = start(tfa_sim::calibration::nominal(), Some(1.5), E_SERIES);
        let mut c = config(&sim);
        c.setup = RobotSetup {
            payload,
            tcp: Some([0.0, 0.0, 0.146, 0.0, 0.0, 0.0]),
            zero_ftsensor: zero,
            ..RobotSetup::default()
        };
        let mut r = UrRobot::connect(c).unwrap();
        let fz = mean_fz(&mut r, 20);
        assert!(
            (fz - want).abs() < 1e-6,
            "{payload:?}: fz {fz} N, want {want}"
        );
        let setup = sim.state().setup;
        assert_eq!(
            setup.payload,
            payload.map(|p| PayloadSet {
                mass: p.mass,
                cog: p.cog,
                target_payload: true
            })
        );
        assert_eq!(setup.tcp, Some([0.0, 0.0, 0.146, 0.0, 0.0, 0.0]));
        assert_eq!(setup.ft_zeroed, 0);
        r.stop().unwrap();
    }
    // zero_ftsensor takes the missing weight as offset; a CB3 gets set_payload.
    let cb3 = ControllerVersion {
        major: 3,
        minor: 15,
        bugfix: 7,
        build: 0,
    };
    let sim = start(tfa_sim::calibration::nominal(), Some(1.5), cb3);
    let mut c = config(&sim);
    c.setup = RobotSetup {
        payload: Some(Payload {
            mass: 1.0,
            cog: [0.0; 3],
        }),
        zero_ftsensor: true,
        ..RobotSetup::default()
    };
    let mut r = UrRobot::connect(c).unwrap();
    assert!(
        r.script()
            .contains("  set_payload(1.0, [0.0, 0.0, 0.0])\n  zero_ftsensor()\n")
    );
    let fz = mean_fz(&mut r, 20);
    assert!(fz.abs() < 1e-6, "after zero_ftsensor: {fz} N");
    let setup = sim.state().setup;
    assert_eq!(setup.ft_zeroed, 1);
    assert_eq!(setup.payload.map(|p| p.target_payload), Some(false));
    assert_eq!(setup.tcp, None);
    r.stop().unwrap();
}
