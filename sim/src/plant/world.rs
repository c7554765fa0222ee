//! The simulated work cell: the UR10 ([`RobotSim`]), the true tool geometry
//! (flange, force sensor, roller, with optional eccentricity), the contour
//! placed in the world, the contact, and the force sensor; optionally a
//! laser distance sensor on the tool, a second one, and the surface they
//! see ([`World::read_laser`], [`World::read_laser2`],
//! [`World::true_laser_distances`]).
//!
//! Everything here is the *truth* the controller does not see: the tool
//! lengths, the contact stiffness and the contour may differ from the
//! task's model, and the kinematics come from [`ChainModel`](super::kinematics::ChainModel) (nalgebra on
//! the URDF), independent of the code generator.
//!
//! Sign convention: [`Reading::f_sensor`] is the force the contour exerts on
//! the roller, expressed in the sensor frame (as the task's `f_s`).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::contact::{Contact, ContactModel, Placement, Rolling};
use super::contour::Contour;
use super::laser::{LaserReading, LaserSensor};
use super::robot::RobotSim;
use super::sensor::ForceSensor;
use super::surface::Surface;

/// The true tool: where the sensor and the roller are on the flange.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToolGeometry {
    /// Flange (`tool0`) to sensor frame along `z_ee`, m.
    pub sensor_offset: f64,
    /// Sensor frame to the roller axle centre along `z_sensor`, m.
    pub tool_length: f64,
    /// Static eccentricity: the true roller centre's offset from the
    /// modelled `{tcp}`, in `{tcp}` (x, y, z), m.
    pub eccentricity: [f64; 3],
    /// Rolling eccentricity: the roller's geometric centre sits this far
    /// from its axle and turns with the roller as it rolls along the
    /// contour ([`Rolling`]: relative to the contact normal at `ṡ / r`),
    /// m (0 = a true roller).
    pub rolling_eccentricity: f64,
}

impl Default for ToolGeometry {
    fn default() -> Self {
        Self {
            sensor_offset: 0.0375,
            tool_length: 0.15,
            eccentricity: [0.0; 3],
            rolling_eccentricity: 0.0,
        }
    }
}

/// One tick's physical truth and the sensor's reading of it.
#[derive(Clone, Copy, Debug)]
pub struct Reading {
    /// The contact (force in the contour plane, penetration, closest point).
    pub contact: Contact,
    /// The contact force in `{w}`, N.
    pub f_world: Vector3<f64>,
    /// The true contact force in the sensor frame, N.
    pub f_sensor_true: [f64; 3],
    /// What the sensor reports (true + bias + noise), N.
    pub f_sensor: [f64; 3],
    /// The roller centre in `{w}`, m.
    pub roller_centre: Vector3<f64>,
    /// The roller's rolling angle at which `roller_centre` was taken (rad,
    /// relative to the contour plane's `x` axis, unwrapped; see
    /// [`Rolling`]).
    pub roller_angle: f64,
    /// Height of the roller centre above the contour plane, m.
    pub height: f64,
    /// Arc length of the contact point along the contour, unwrapped (grows
    /// by the contour's length per revolution), m.
    pub s_unwrapped: f64,
}

/// The simulated cell.
#[derive(Debug)]
pub struct World {
    /// The robot.
    pub robot: RobotSim,
    /// The true tool.
    pub tool: ToolGeometry,
    /// The contour (physical boundary).
    pub contour: Contour,
    /// Where the contour plane is in `{w}`.
    pub placement: Placement,
    /// The true contact.
    pub contact: ContactModel,
    /// The force sensor.
    pub sensor: ForceSensor,
    /// The laser distance sensor on the tool, if the cell has one (only it
    /// sees [`surface`](Self::surface)).
    pub laser: Option<LaserSensor>,
    /// The second laser distance sensor on the tool, if the cell has one
    /// (for instance looking ahead of the first, see
    /// [`crate::cell::CellConfig::laser2`]); it sees the same surface.
    pub laser2: Option<LaserSensor>,
    /// The surface below the robot, if the cell has one (seen only by the
    /// lasers; the roller does not touch it).
    pub surface: Option<Surface>,
    rolling: Rolling,
    s_last: Option<f64>,
    s_unwrapped: f64,
}

impl World {
    /// Assembles a cell (without lasers or a surface: set
    /// [`laser`](Self::laser), [`laser2`](Self::laser2) and
    /// [`surface`](Self::surface) for those).
    pub fn new(
        robot: RobotSim,
        tool: ToolGeometry,
        contour: Contour,
        placement: Placement,
        contact: ContactModel,
        sensor: ForceSensor,
    ) -> Self {
        Self {
            robot,
            tool,
            contour,
            placement,
            contact,
            sensor,
            laser: None,
            laser2: None,
            surface: None,
            rolling: Rolling::default(),
            s_last: None,
            s_unwrapped: 0.0,
        }
    }

    /// Pose of the sensor frame in `{w}` at joint positions `q`.
    pub fn sensor_pose_at(&self, tool0: &Isometry3<f64>) -> Isometry3<f64> {
        tool0 * Translation3::new(0.0, 0.0, self.tool.sensor_offset)
    }

    /// Pose of the modelled `{tcp}` (roller axle, z up) given the flange
    /// pose, with the true tool lengths.
    pub fn tcp_pose_at(tool: &ToolGeometry, tool0: &Isometry3<f64>) -> Isometry3<f64> {
        let flip = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        tool0
            * Translation3::new(0.0, 0.0, tool.sensor_offset)
            * Isometry3::from_parts(Translation3::new(0.0, 0.0, tool.tool_length), flip)
    }

    /// The true roller centre in `{w}` (axle + static eccentricity +
    /// rolling eccentricity at the current roller angle).
    pub fn roller_centre(&self) -> Vector3<f64> {
        let tcp = Self::tcp_pose_at(&self.tool, &self.robot.tool_pose());
        let e = self.tool.eccentricity;
        let axle = tcp * nalgebra::Point3::new(e[0], e[1], e[2]);
        let r = self.tool.rolling_eccentricity;
        let roll = if r == 0.0 {
            Vector3::zeros()
        } else {
            // In the plane, turning with the roller about its (vertical) axle.
            let a = self.rolling.angle();
            self.placement.vector_to_world([r * a.cos(), r * a.sin()])
        };
        axle.coords + roll
    }

    /// Reads the contact and the sensor at the current robot state; call
    /// once per tick (the roller's rolling angle and the unwrapped arc
    /// length advance here).
    pub fn read(&mut self) -> Reading {
        let tool0 = self.robot.tool_pose();
        let roller_centre = self.roller_centre();
        let roller_angle = self.rolling.angle();
        let (p2, height) = self.placement.to_plane(&roller_centre);
        let contact = self.contact.contact(&self.contour, p2);
        let f_world = self.placement.vector_to_world(contact.force);
        let r_sensor = self.sensor_pose_at(&tool0).rotation;
        let fs = r_sensor.inverse() * f_world;
        let f_sensor_true = [fs.x, fs.y, fs.z];
        let f_sensor = self.sensor.read(f_sensor_true);
        // The roller turns by the distance it rolls over the contour divided
        // by its radius plus the turn of the contact normal (`Rolling`), or
        // with the tool out of contact.
        let x_tcp = Self::tcp_pose_at(&self.tool, &tool0) * Vector3::x();
        let x_plane = self.placement.vector_to_plane(&x_tcp);
        let tool_yaw = x_plane[1].atan2(x_plane[0]);
        self.rolling.advance(
            &contact,
            self.contour.length(),
            self.contact.roller_radius,
            tool_yaw,
        );
        // Arc length of the closest point, unwrapped.
        let s = contact.closest.s;
        let len = self.contour.length();
        if let Some(last) = self.s_last {
            let mut ds = s - last;
            if ds > 0.5 * len {
                ds -= len;
            } else if ds < -0.5 * len {
                ds += len;
            }
            self.s_unwrapped += ds;
        } else {
            self.s_unwrapped = s;
        }
        self.s_last = Some(s);
        Reading {
            contact,
            f_world,
            f_sensor_true,
            f_sensor,
            roller_centre,
            roller_angle,
            height,
            s_unwrapped: self.s_unwrapped,
        }
    }

    /// Samples the laser at the current robot state, `dt` (s) after the
    /// previous sample (for its response lag); `None` without a laser.
    /// Independent of [`read`](Self::read): the laser's noise has its own
    /// generator, and a cell without a laser reads exactly as before.
    pub fn read_laser(&mut self, dt: f64) -> Option<LaserReading> {
        let tool0 = self.robot.tool_pose();
        let surface = self.surface.as_ref();
        self.laser
            .as_mut()
            .map(|laser| laser.read(&tool0, surface, dt))
    }

    /// Samples the second laser as [`read_laser`](Self::read_laser) does
    /// the first; `None` without a second laser. The two lasers' noise
    /// generators are independent: sampling one does not change the
    /// other's readings.
    pub fn read_laser2(&mut self, dt: f64) -> Option<LaserReading> {
        let laser = self.laser2.as_mut()?;
        let tool0 = self.robot.tool_pose();
        Some(laser.read(&tool0, self.surface.as_ref(), dt))
    }

    /// The true distances (no lag, no noise) of the first and the second
    /// laser to the surface at the current robot state, m
    /// ([`LaserSensor::true_distance`], as [`LaserReading::distance`]:
    /// also outside the measuring range); `None` for a laser the cell does
    /// not have, or with nothing on its beam. Changes no state.
    pub fn true_laser_distances(&self) -> (Option<f64>, Option<f64>) {
        let tool0 = self.robot.tool_pose();
        let surface = self.surface.as_ref();
        let distance =
            |l: &Option<LaserSensor>| l.as_ref().and_then(|l| l.true_distance(&tool0, surface));
        (distance(&self.laser), distance(&self.laser2))
    }
}
