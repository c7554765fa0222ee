//! [`Robot`]: the validated tree and its queries.

use std::collections::HashMap;
use std::ops::Index;

use super::model::{Joint, JointIdx, Link, LinkIdx};

/// A validated URDF kinematic tree.
///
/// Invariants (established by the conversion, kept because the fields are
/// private): at least one link; unique non-empty names; exactly one root
/// link (no parent joint), [`Robot::root`]; every other link has exactly
/// one parent joint and is reachable from the root; every joint's
/// numbers are finite (except the documented infinities of
/// [`Limits`](super::Limits)); mimics point at independent joints.
/// Links and joints keep document order.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    pub(super) name: String,
    pub(super) source: String,
    pub(super) links: Vec<Link>,
    pub(super) joints: Vec<Joint>,
    pub(super) root: LinkIdx,
    pub(super) link_names: HashMap<String, LinkIdx>,
    pub(super) joint_names: HashMap<String, JointIdx>,
    pub(super) actuated: Vec<JointIdx>,
    /// For each joint, its position in `actuated`, if it is there.
    pub(super) actuated_pos: Vec<Option<usize>>,
}

impl Robot {
    /// The `<robot name>` attribute (may be empty).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The source name used in error messages (file name or path).
    pub fn source(&self) -> &str {
        &self.source
    }

    /// All links, in document order.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// All joints, in document order.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The root link (the only link without a parent joint).
    pub fn root(&self) -> LinkIdx {
        self.root
    }

    /// The link with this name.
    pub fn link(&self, name: &str) -> Option<LinkIdx> {
        self.link_names.get(name).copied()
    }

    /// The joint with this name.
    pub fn joint(&self, name: &str) -> Option<JointIdx> {
        self.joint_names.get(name).copied()
    }

    /// The link at `idx`, or `None` if `idx` is not one of this robot's.
    pub fn get_link(&self, idx: LinkIdx) -> Option<&Link> {
        self.links.get(idx.0)
    }

    /// The joint at `idx`, or `None` if `idx` is not one of this robot's.
    pub fn get_joint(&self, idx: JointIdx) -> Option<&Joint> {
        self.joints.get(idx.0)
    }

    /// The joint whose child `link` is (`None` for the root or a foreign
    /// index).
    pub fn parent_joint(&self, link: LinkIdx) -> Option<JointIdx> {
        self.get_link(link).and_then(|l| l.parent_joint)
    }

    /// The joints whose parent `link` is, in document order (empty for a
    /// foreign index).
    pub fn child_joints(&self, link: LinkIdx) -> &[JointIdx] {
        self.get_link(link)
            .map_or(&[], |l| l.child_joints.as_slice())
    }

    /// The child links of `link`, in document order of their joints.
    pub fn children(&self, link: LinkIdx) -> impl Iterator<Item = LinkIdx> + '_ {
        self.child_joints(link)
            .iter()
            .filter_map(|&j| self.get_joint(j).map(|j| j.child))
    }

    /// The joints from `link` up to the root: `link`'s parent joint first,
    /// the joint whose parent is the root last. Empty for the root (or a
    /// foreign index).
    ///
    /// The pose of `link` in the root frame is the product of the joint
    /// transforms in the *reverse* of this order.
    pub fn path_to_root(&self, link: LinkIdx) -> Vec<JointIdx> {
        let mut path = Vec::new();
        let mut current = link;
        // The tree has no cycle; the bound only guards foreign indices.
        while path.len() < self.joints.len() {
            let Some(j) = self.parent_joint(current) else {
                break;
            };
            path.push(j);
            match self.get_joint(j) {
                Some(joint) => current = joint.parent,
                None => break,
            }
        }
        path
    }

    /// The independent actuated joints (movable, not mimic), in document
    /// order: the robot's joint vector `q` is indexed like this slice.
    pub fn actuated_joints(&self) -> &[JointIdx] {
        &self.actuated
    }

    /// The names of [`Robot::actuated_joints`], in the same order.
    pub fn actuated_joint_names(&self) -> Vec<&str> {
        self.actuated
            .iter()
            .filter_map(|&j| self.get_joint(j).map(|joint| joint.name.as_str()))
            .collect()
    }

    /// The position of `joint` in [`Robot::actuated_joints`], if it is an
    /// independent actuated joint.
    pub fn actuated_index(&self, joint: JointIdx) -> Option<usize> {
        self.actuated_pos.get(joint.0).copied().flatten()
    }

    /// The position of `joint` given the actuated joint vector `q`
    /// (indexed like [`Robot::actuated_joints`]): `q[k]` for an actuated
    /// joint, `multiplier * q[k] + offset` for a mimic joint. `None` for a
    /// fixed joint, a foreign index, or a `q` that is too short.
    pub fn joint_position(&self, joint: JointIdx, q: &[f64]) -> Option<f64> {
        let j = self.get_joint(joint)?;
        match j.mimic {
            Some(m) => {
                let k = self.actuated_index(m.joint)?;
                Some(m.multiplier * q.get(k)? + m.offset)
            }
            None => q.get(self.actuated_index(joint)?).copied(),
        }
    }
}

impl Index<LinkIdx> for Robot {
    type Output = Link;

    /// # Panics
    ///
    /// If `idx` does not come from this robot; see [`Robot::get_link`].
    fn index(&self, idx: LinkIdx) -> &Link {
        &self.links[idx.0]
    }
}

impl Index<JointIdx> for Robot {
    type Output = Joint;

    /// # Panics
    ///
    /// If `idx` does not come from this robot; see [`Robot::get_joint`].
    fn index(&self, idx: JointIdx) -> &Joint {
        &self.joints[idx.0]
    }
}
