//! The simulated cell: a UR10 at its start configuration, a planar
//! contour placed so that the roller starts a given gap from it, the
//! contact and the force sensor; optionally one or two laser distance
//! sensors on the tool and a surface below the robot
//! ([`CellConfig::laser`], [`CellConfig::laser2`], [`CellConfig::surface`]).
//! [`build_world`] makes the plant ([`World`]) that both the in-process
//! runs and the protocol simulator step.
//!
//! # Laser cell
//!
//! The surface and the laser are added to the contour cell, not swapped
//! for it: the contour, the roller and the force sensor stay as configured
//! (the contour in the roller's plane, `gap` from it at the start; the
//! default surface 0.25 m below the start flange, about 6 cm below the
//! roller). The two are independent: only the laser sees the surface,
//! only the roller touches the contour, and neither changes how the robot
//! moves (the arm follows its commands; contact does not push it). A
//! surface-tracking task simply ignores the force; to have no contact
//! force at all, put the contour out of reach with a large `gap` (e.g.
//! 1 m). A cell without a laser is exactly the contour cell (same
//! readings, same noise sequence).
//!
//! # Two lasers
//!
//! A second laser ([`CellConfig::laser2`], wired to analog input 1) looks
//! ahead of the first along the path, so that a task can measure the
//! surface's slope as well as its height. [`CellConfig::with_lasers`] puts
//! it [`LASER2_AHEAD`] = 0.03 m ahead for a task that moves the tool along
//! the base frame's `+x` axis: its mount is the first's shifted by the
//! offset that is 0.03 m along base `+x` at the start orientation of the
//! flange ([`laser_ahead`], [`start_tool0_rotation`]). At [`Q0`] the
//! flange's axes are `x_tool0` = base `+y`, `y_tool0` = base `+x`,
//! `z_tool0` = base `-z` (to 4e-6 rad), so "ahead" is the flange's **`+y`**
//! axis: the offset is (0, 0.03, -1.1e-7) m in `tool0`. The beams are
//! parallel (both along the flange's `z`), so at the start the second
//! meets the surface 0.03 m further along base `+x` than the first.
//!
//! **Sign convention.** On a surface rising along `+x` (`slope_x > 0`) the
//! laser ahead sees it nearer: `d1 - d2 = ahead * slope` for a plane and
//! vertical beams, so the slope along the path is `(d1 - d2) / ahead` (in
//! volts, `(V1 - V2) (d_max - d_min) / (10 V * ahead)`).

use std::path::PathBuf;

use nalgebra::{Translation3, Unit, UnitQuaternion, Vector3};

use crate::plant::contact::{ContactModel, Placement, StiffnessVariation};
use crate::plant::contour::Contour;
use crate::plant::kinematics::ChainModel;
use crate::plant::laser::{LaserSensor, LaserSpec};
use crate::plant::robot::{RobotSim, RobotSimConfig};
use crate::plant::sensor::{ForceSensor, ForceSensorConfig};
use crate::plant::surface::{Surface, SurfaceSpec};
use crate::plant::world::{ToolGeometry, World};

/// The UR10 description the cell uses unless told otherwise: the one
/// `tfa-codegen` bundles.
pub const UR10_URDF: &str = tfa_codegen::urdf::UR10_URDF;

/// The nominal start configuration: tool pointing down, `x_tcp` along
/// world `+y`, `tool0` at about (-0.688, -0.164, 0.647) m.
// The joint values as an integrator types them into the teach pendant, not
// pi/2.
#[allow(clippy::approx_constant)]
pub const Q0: [f64; 6] = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0];

/// How far ahead of the first laser the second laser of
/// [`CellConfig::with_lasers`] looks, m: at the start its beam meets the
/// surface this much further along base `+x`.
pub const LASER2_AHEAD: f64 = 0.03;

/// The flange (`tool0`) pose of the bundled UR10 ([`UR10_URDF`]) at [`Q0`],
/// in the base frame.
///
/// # Errors
/// The robot description could not be read (never for the bundled one).
pub fn start_tool0() -> Result<nalgebra::Isometry3<f64>, crate::plant::kinematics::KinematicsError>
{
    ChainModel::from_urdf_str(UR10_URDF, "base_link", "tool0")?.fk(&Q0)
}

/// The flange's orientation at [`Q0`] ([`start_tool0`]): `x_tool0` along
/// base `+y`, `y_tool0` along base `+x`, `z_tool0` along base `-z` (to
/// 4e-6 rad, `Q0` having 1.5708 for pi/2). Should the forward kinematics
/// fail (they do not for the bundled description; a test checks it), that
/// nominal orientation exactly.
pub fn start_tool0_rotation() -> UnitQuaternion<f64> {
    start_tool0().map_or_else(
        |_| {
            UnitQuaternion::from_axis_angle(
                &Unit::new_normalize(Vector3::new(1.0, 1.0, 0.0)),
                std::f64::consts::PI,
            )
        },
        |p| p.rotation,
    )
}

/// A second laser `ahead` m ahead of `first` for a task that moves the
/// tool along base `+x`: the same sensor (orientation, range, noise, lag,
/// out-of-range level) with its mount shifted by the offset that is `ahead`
/// along base `+x` for the flange orientation `tool0_rotation`
/// (`tool0_rotation⁻¹ (ahead, 0, 0)` in `tool0` coordinates; at the start
/// orientation, [`start_tool0_rotation`], that is `ahead` along the
/// flange's `+y`), and noise seed `first.seed + 1` (wrapping), so that
/// its noise is independent of the first's.
pub fn laser_ahead(
    first: &LaserSpec,
    ahead: f64,
    tool0_rotation: &UnitQuaternion<f64>,
) -> LaserSpec {
    let offset = tool0_rotation.inverse() * Vector3::new(ahead, 0.0, 0.0);
    LaserSpec {
        mount: Translation3::from(offset) * first.mount,
        seed: first.seed.wrapping_add(1),
        ..*first
    }
}

/// Which contour.
#[derive(Clone, Debug, PartialEq)]
pub enum ContourSpec {
    /// A circle of effective radius `r_eff` = circle radius + roller radius, m.
    Circle {
        /// `R_eff`, m.
        r_eff: f64,
    },
    /// The complex contour of lines and arcs ([`Contour::complex`]).
    Complex,
    /// Any contour (for instance from [`Contour::from_steps`]).
    Custom(Contour),
}

/// The true physics of the cell: contour, contact, tool, sensor, robot
/// dynamics and where the robot starts.
#[derive(Clone, Debug, PartialEq)]
pub struct CellConfig {
    /// The contour.
    pub contour: ContourSpec,
    /// True contact stiffness, N/m.
    pub k_true: f64,
    /// Directional variation of the true stiffness.
    pub stiffness_variation: Option<StiffnessVariation>,
    /// Roller radius r, m.
    pub roller_radius: f64,
    /// True tool geometry (lengths, eccentricity).
    pub tool: ToolGeometry,
    /// Sensor noise standard deviation per axis, N.
    pub noise_std: [f64; 3],
    /// Sensor bias, N.
    pub sensor_bias: [f64; 3],
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Robot dynamics.
    pub robot: RobotSimConfig,
    /// Start configuration.
    pub q0: [f64; 6],
    /// Initial gap between roller and contour along the normal, m.
    pub gap: f64,
    /// Angle between the tool's x axis and the true contour normal at the
    /// start, rad.
    pub start_misalignment: f64,
    /// Where the contour starts: arc length of the start point, m.
    pub start_s: f64,
    /// The robot description (`None`: the bundled UR10, [`UR10_URDF`]).
    pub urdf: Option<PathBuf>,
    /// The arm's true DH rows (a factory-calibrated UR10, see
    /// [`crate::calibration`]): its kinematics are
    /// [`tfa_codegen::urdf::dh_urdf`] of these. `None`: the nominal
    /// model. Exclusive with [`urdf`](Self::urdf).
    pub kinematics: Option<tfa_codegen::urdf::DhParams>,
    /// A laser distance sensor on the tool (default none). Without a
    /// [`surface`](Self::surface) it has nothing in front of it and reads
    /// out of range.
    pub laser: Option<LaserSpec>,
    /// The surface below the robot the laser sees (default none; see the
    /// module documentation: it is independent of the contour).
    pub surface: Option<SurfaceSpec>,
    /// A second laser distance sensor on the tool, wired to analog input 1
    /// (default none; see "Two lasers" in the module documentation). It
    /// sees the same [`surface`](Self::surface) and does not need
    /// [`laser`](Self::laser); its noise has its own generator, so the
    /// first laser reads the same with or without it.
    pub laser2: Option<LaserSpec>,
}

impl CellConfig {
    /// The default cell with the default laser and surface
    /// ([`LaserSpec::default`], [`SurfaceSpec::default`]): at the start the
    /// beam meets the surface 0.15 m from the sensor (5 V).
    pub fn with_laser() -> Self {
        Self {
            laser: Some(LaserSpec::default()),
            surface: Some(SurfaceSpec::default()),
            ..Self::default()
        }
    }

    /// [`with_laser`](Self::with_laser) and a second laser
    /// [`LASER2_AHEAD`] = 0.03 m ahead of the first for a task moving the
    /// tool along base `+x` ([`laser_ahead`] at [`start_tool0_rotation`]:
    /// mounted 0.03 m along the flange's `+y` axis from the first, noise
    /// seed 2). At the start on the default surface the beams meet it
    /// 0.03 m apart along base `+x` and the second reads about 4.0 mm
    /// less than the first's 0.15 m: 1.6 mm of the 3° slope
    /// (`0.03 tan 3°`) and 2.4 mm of the waviness.
    pub fn with_lasers() -> Self {
        let first = LaserSpec::default();
        Self {
            laser2: Some(laser_ahead(&first, LASER2_AHEAD, &start_tool0_rotation())),
            ..Self::with_laser()
        }
    }
}

impl Default for CellConfig {
    fn default() -> Self {
        Self {
            contour: ContourSpec::Circle { r_eff: 0.065 },
            k_true: 2500.0,
            stiffness_variation: None,
            roller_radius: 0.0125,
            tool: ToolGeometry::default(),
            noise_std: [0.0; 3],
            sensor_bias: [0.0; 3],
            seed: 1,
            robot: RobotSimConfig::default(),
            q0: Q0,
            gap: 0.002,
            start_misalignment: 0.0,
            start_s: 0.0,
            urdf: None,
            kinematics: None,
            laser: None,
            surface: None,
            laser2: None,
        }
    }
}

/// The cell could not be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CellError {
    /// Both a robot description and DH rows were given.
    #[error("the cell has both a robot description (urdf) and DH rows (kinematics); give one")]
    UrdfAndKinematics,
    /// The robot description.
    #[error(transparent)]
    Kinematics(#[from] crate::plant::kinematics::KinematicsError),
    /// The robot simulator's settings.
    #[error(transparent)]
    Robot(#[from] crate::plant::robot::RobotSimError),
    /// The contour.
    #[error(transparent)]
    Contour(#[from] crate::plant::contour::ContourError),
    /// The contact model.
    #[error(transparent)]
    Contact(#[from] crate::plant::contact::ContactError),
    /// The sensor model.
    #[error(transparent)]
    Sensor(#[from] crate::plant::sensor::SensorError),
    /// The laser distance sensor.
    #[error(transparent)]
    Laser(#[from] crate::plant::laser::LaserError),
    /// The surface.
    #[error(transparent)]
    Surface(#[from] crate::plant::surface::SurfaceError),
    /// The contour's effective radius does not exceed the roller radius.
    #[error("R_eff = {r_eff} m must exceed the roller radius {roller_radius} m")]
    RollerTooLarge {
        /// `R_eff`, m.
        r_eff: f64,
        /// The roller radius, m.
        roller_radius: f64,
    },
}

/// `R_eff` of the contour segment at `closest`: +(R + r) convex, -(R - r)
/// concave, infinite on lines.
pub fn signed_effective_radius(contour: &Contour, segment: usize, r: f64) -> f64 {
    match contour.effective_radius(segment, r) {
        Some(reff) => {
            let k = contour.segments().get(segment).map_or(0.0, |s| s.curvature);
            if k < 0.0 { -reff } else { reff }
        }
        None => f64::INFINITY,
    }
}

/// The simulated cell of `cfg`: the robot at `q0`, the contour placed so
/// that the roller starts `gap` from it along its normal, the contact and
/// the sensor, and the laser and the surface if configured; with the robot
/// description it was built from.
///
/// # Errors
/// An invalid setting.
pub fn build_world(cfg: &CellConfig) -> Result<(World, ChainModel), CellError> {
    let model = match (&cfg.urdf, &cfg.kinematics) {
        (Some(_), Some(_)) => return Err(CellError::UrdfAndKinematics),
        (Some(path), None) => ChainModel::from_urdf_file(path, "base_link", "tool0")?,
        (None, Some(dh)) => ChainModel::from_urdf_str(
            &tfa_codegen::urdf::dh_urdf("ur10_calibrated", dh, &[]),
            "base_link",
            "tool0",
        )?,
        (None, None) => ChainModel::from_urdf_str(UR10_URDF, "base_link", "tool0")?,
    };
    let robot = RobotSim::new(model.clone(), cfg.robot.clone(), &cfg.q0)?;
    let contour = match cfg.contour {
        ContourSpec::Circle { r_eff } => {
            let r = r_eff - cfg.roller_radius;
            if r.is_nan() || r <= 0.0 {
                return Err(CellError::RollerTooLarge {
                    r_eff,
                    roller_radius: cfg.roller_radius,
                });
            }
            Contour::circle(r)?
        }
        ContourSpec::Complex => Contour::complex(),
        ContourSpec::Custom(ref c) => c.clone(),
    };
    let contact = ContactModel {
        stiffness: cfg.k_true,
        roller_radius: cfg.roller_radius,
        variation: cfg.stiffness_variation,
    };
    contact.validate()?;
    let sensor = ForceSensor::new(ForceSensorConfig {
        noise_std: cfg.noise_std,
        bias: cfg.sensor_bias,
        seed: cfg.seed,
    })?;
    let laser = cfg.laser.map(LaserSensor::new).transpose()?;
    let laser2 = cfg.laser2.map(LaserSensor::new).transpose()?;
    let surface = cfg.surface.map(Surface::new).transpose()?;
    // Place the contour so that at q0 the roller centre is `gap` away from
    // the start point along its outward normal, and the normal is the
    // tool's x axis turned by the start misalignment.
    let tool0 = robot.tool_pose();
    let tcp = World::tcp_pose_at(&cfg.tool, &tool0);
    let x_tcp = tcp.rotation * Vector3::x();
    let normal_yaw = x_tcp.y.atan2(x_tcp.x) + cfg.start_misalignment;
    let start = contour.point_at(cfg.start_s);
    let n0 = start.outward_normal;
    let yaw = normal_yaw - n0[1].atan2(n0[0]);
    let centre_plane = [
        start.point[0] + (cfg.roller_radius + cfg.gap) * n0[0],
        start.point[1] + (cfg.roller_radius + cfg.gap) * n0[1],
    ];
    let (c, s) = (yaw.cos(), yaw.sin());
    let rotated = Vector3::new(
        c * centre_plane[0] - s * centre_plane[1],
        s * centre_plane[0] + c * centre_plane[1],
        0.0,
    );
    let mut world = World::new(
        robot,
        cfg.tool,
        contour,
        Placement {
            origin: Vector3::zeros(),
            yaw,
        },
        contact,
        sensor,
    );
    let roller = world.roller_centre();
    world.placement = Placement {
        origin: roller - rotated,
        yaw,
    };
    world.laser = laser;
    world.laser2 = laser2;
    world.surface = surface;
    Ok((world, model))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn start_flange_axes_and_the_ahead_offset() {
        let p = start_tool0().unwrap();
        let r = p.rotation;
        // x_tool0 = base +y, y_tool0 = base +x, z_tool0 = base -z.
        for (axis, base) in [
            (Vector3::x(), Vector3::y()),
            (Vector3::y(), Vector3::x()),
            (Vector3::z(), -Vector3::z()),
        ] {
            assert!((r * axis - base).norm() < 1e-5, "{:?}", r * axis);
        }
        // The fallback is the nominal orientation, within 1e-5 rad of it.
        let nominal = UnitQuaternion::from_axis_angle(
            &Unit::new_normalize(Vector3::new(1.0, 1.0, 0.0)),
            std::f64::consts::PI,
        );
        assert!(r.angle_to(&nominal) < 1e-5);
        assert_eq!(start_tool0_rotation(), r);
        // The offset of the second laser: 0.03 m along base +x at the
        // start orientation, that is along the flange's +y.
        let first = LaserSpec::default();
        let second = laser_ahead(&first, LASER2_AHEAD, &r);
        let offset = second.mount.translation.vector - first.mount.translation.vector;
        println!("ahead offset in tool0: {offset:?}");
        assert!((r * offset - Vector3::new(0.03, 0.0, 0.0)).norm() < 1e-15);
        assert!((offset - Vector3::new(0.0, 0.03, 0.0)).norm() < 2e-7);
        assert_eq!(second.mount.rotation, first.mount.rotation);
        assert_eq!(
            LaserSpec {
                mount: first.mount,
                seed: first.seed,
                ..second
            },
            first,
            "the same sensor apart from the mount and the seed"
        );
        assert_ne!(second.seed, first.seed);
    }

    #[test]
    fn with_lasers_second_beam_meets_the_surface_3_cm_ahead_along_x() {
        assert_eq!(CellConfig::with_laser().laser2, None);
        assert_eq!(CellConfig::default().laser2, None);
        let cfg = CellConfig::with_lasers();
        let (l1, l2) = (cfg.laser.unwrap(), cfg.laser2.unwrap());
        assert_eq!(l1, LaserSpec::default());
        assert_eq!((l1.seed, l2.seed), (1, 2));
        let (world, _) = build_world(&cfg).unwrap();
        let tool0 = world.robot.tool_pose();
        let (o1, u1) = world.laser.as_ref().unwrap().beam(&tool0);
        let (o2, u2) = world.laser2.as_ref().unwrap().beam(&tool0);
        assert!((o2 - o1 - Vector3::new(0.03, 0.0, 0.0)).norm() < 1e-15);
        assert!((u2 - u1).norm() < 1e-15, "parallel beams");
        let (d1, d2) = world.true_laser_distances();
        let (d1, d2) = (d1.unwrap(), d2.unwrap());
        let hit = (o2 + d2 * u2) - (o1 + d1 * u1);
        println!("default surface: d1 {d1:.6} m, d2 {d2:.6} m, hits {hit:?} apart");
        assert!(
            (hit - Vector3::new(0.03, 0.0, hit.z)).norm() < 1e-6,
            "{hit:?}"
        );
        // 1.6 mm of slope and 2.4 mm of waviness nearer.
        let s = SurfaceSpec::default();
        let rise = 0.03 * s.slope_x
            + s.amplitude * (2.0 * std::f64::consts::PI * 0.03 / s.wavelength).sin();
        assert!((d1 - 0.15).abs() < 5e-4, "{d1}");
        assert!((d1 - d2 - rise).abs() < 1e-5, "{} vs {rise}", d1 - d2);
    }

    #[test]
    fn two_lasers_on_a_tilted_plane_differ_by_ahead_times_the_slope() {
        // Sign convention: on a plane rising along +x the laser ahead reads
        // nearer, d1 - d2 = 0.03 m * slope_x.
        for deg in [5.0f64, -5.0] {
            for slope_y in [0.0, 1f64.to_radians().tan()] {
                let slope_x = deg.to_radians().tan();
                let cfg = CellConfig {
                    surface: Some(SurfaceSpec {
                        slope_x,
                        slope_y,
                        amplitude: 0.0,
                        ..SurfaceSpec::default()
                    }),
                    ..CellConfig::with_lasers()
                };
                let (world, _) = build_world(&cfg).unwrap();
                let (d1, d2) = world.true_laser_distances();
                let (d1, d2) = (d1.unwrap(), d2.unwrap());
                let want = LASER2_AHEAD * slope_x;
                println!(
                    "{deg} deg, slope_y {slope_y:.4}: d1 {d1:.7} m, d2 {d2:.7} m, d1 - d2 {:.7} m (0.03 tan {deg} = {want:.7})",
                    d1 - d2
                );
                assert!((d1 - d2 - want).abs() < 1e-4, "{} vs {want}", d1 - d2);
                // The beams are vertical to 4e-6 rad: far closer than that.
                assert!((d1 - d2 - want).abs() < 1e-7, "{} vs {want}", d1 - d2);
            }
        }
    }

    #[test]
    fn the_second_laser_changes_nothing_of_the_first() {
        let one = CellConfig::with_laser();
        let two = CellConfig::with_lasers();
        let (mut w1, _) = build_world(&one).unwrap();
        let (mut w2, _) = build_world(&two).unwrap();
        assert_eq!(w1.true_laser_distances().1, None);
        assert_eq!(w1.read_laser2(0.002), None);
        assert_eq!(w1.true_laser_distances().0, w2.true_laser_distances().0);
        for _ in 0..100 {
            let r2 = w2.read_laser2(0.002).unwrap();
            let r1 = w1.read_laser(0.002);
            assert_eq!(r1, w2.read_laser(0.002), "same noise sequence");
            assert!(r2.in_range && r2.measured != r1.unwrap().measured);
            assert_eq!(r2.distance, w2.true_laser_distances().1);
        }
        // Without lasers: nothing.
        let (w0, _) = build_world(&CellConfig::default()).unwrap();
        assert_eq!(w0.true_laser_distances(), (None, None));
    }
}
