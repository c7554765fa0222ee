//! The validated kinematic tree: links, joints and their parameters.

/// Index of a link in [`Robot::links`](super::Robot::links).
///
/// Only meaningful for the robot that produced it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct LinkIdx(pub usize);

impl LinkIdx {
    /// The position in [`Robot::links`](super::Robot::links).
    pub fn index(self) -> usize {
        self.0
    }
}

/// Index of a joint in [`Robot::joints`](super::Robot::joints).
///
/// Only meaningful for the robot that produced it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct JointIdx(pub usize);

impl JointIdx {
    /// The position in [`Robot::joints`](super::Robot::joints).
    pub fn index(self) -> usize {
        self.0
    }
}

/// The joint types tfa supports.
///
/// URDF's `floating`, `planar` (and urdf-rs' `spherical`) are rejected with
/// [`UrdfError::UnsupportedJointType`](super::UrdfError::UnsupportedJointType).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JointKind {
    /// Rotation about [`Joint::axis`] within position limits.
    Revolute,
    /// Rotation about [`Joint::axis`] without position limits.
    Continuous,
    /// Translation along [`Joint::axis`] within position limits.
    Prismatic,
    /// No motion: the child frame is [`Joint::origin`] in the parent frame.
    Fixed,
}

impl JointKind {
    /// The URDF `type` attribute value (`"revolute"`, ...).
    pub fn as_str(self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
            JointKind::Fixed => "fixed",
        }
    }

    /// True for revolute and continuous joints (the position is an angle
    /// in radians).
    pub fn is_rotational(self) -> bool {
        matches!(self, JointKind::Revolute | JointKind::Continuous)
    }

    /// True for every kind but [`JointKind::Fixed`].
    pub fn is_movable(self) -> bool {
        self != JointKind::Fixed
    }
}

impl std::fmt::Display for JointKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A joint's `<origin>`: the pose of the joint frame (at zero position) in
/// the parent link frame.
///
/// The transform is `T = Trans(xyz) * R` with
/// `R = Rz(rpy[2]) * Ry(rpy[1]) * Rx(rpy[0])` (URDF: roll about x, then
/// pitch about the fixed y, then yaw about the fixed z). All values are
/// finite; an absent `<origin>` or attribute is zero.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Origin {
    /// Translation in metres.
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw in radians.
    pub rpy: [f64; 3],
}

/// A joint's `<limit>`.
///
/// - Revolute and prismatic joints: `lower <= upper`, both finite
///   (radians or metres), from the document.
/// - Continuous joints: `lower = -inf`, `upper = +inf` (whatever the
///   document says); `velocity` and `effort` from the document, or `+inf`
///   when it has no `<limit>`.
/// - `velocity` (rad/s or m/s) and `effort` (N·m or N) are `>= 0`; `+inf`
///   means unlimited (URDF 1.2's meaning of an omitted attribute).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Lower position limit.
    pub lower: f64,
    /// Upper position limit.
    pub upper: f64,
    /// Maximum speed (absolute value).
    pub velocity: f64,
    /// Maximum effort (absolute value).
    pub effort: f64,
}

impl Limits {
    /// True when both position limits are finite (revolute, prismatic).
    pub fn has_position_limits(&self) -> bool {
        self.lower.is_finite() && self.upper.is_finite()
    }
}

/// A resolved `<mimic>`: this joint's position is
/// `multiplier * q[joint] + offset`.
///
/// `joint` is always an *independent* joint (movable, not itself a
/// mimic): chains are resolved at import, so if `b` mimics `a` with
/// `(m_b, o_b)` and `a` mimics `i` with `(m_a, o_a)`, `b` is stored as
/// mimicking `i` with `(m_b * m_a, m_b * o_a + o_b)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mimic {
    /// The independent joint followed.
    pub joint: JointIdx,
    /// Factor (URDF default 1).
    pub multiplier: f64,
    /// Offset (URDF default 0).
    pub offset: f64,
}

/// A link: a frame of the kinematic tree.
///
/// Visual, collision and inertial data are not imported.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// The URDF name (unique, non-empty).
    pub name: String,
    /// The joint whose child this link is; `None` only for the root.
    pub parent_joint: Option<JointIdx>,
    /// The joints whose parent this link is, in document order.
    pub child_joints: Vec<JointIdx>,
}

/// A joint between two links.
///
/// The child link frame is `origin * motion(q)` in the parent link frame,
/// where `motion` is a rotation by `q` about `axis` (revolute,
/// continuous), a translation by `q * axis` (prismatic) or the identity
/// (fixed).
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The URDF name (unique, non-empty).
    pub name: String,
    /// The joint type.
    pub kind: JointKind,
    /// The parent link.
    pub parent: LinkIdx,
    /// The child link.
    pub child: LinkIdx,
    /// Pose of the joint frame in the parent link frame.
    pub origin: Origin,
    /// Unit axis in the joint frame (URDF default `(1, 0, 0)`; normalized
    /// from the document). Fixed joints do not use it and always have
    /// `(1, 0, 0)`.
    pub axis: [f64; 3],
    /// Limits; `None` exactly for fixed joints. See [`Limits`].
    pub limits: Option<Limits>,
    /// Set when the joint follows another one (never on fixed joints).
    pub mimic: Option<Mimic>,
}

impl Joint {
    /// True for a movable joint that is not a mimic: one of the robot's
    /// degrees of freedom.
    pub fn is_actuated(&self) -> bool {
        self.kind.is_movable() && self.mimic.is_none()
    }
}
