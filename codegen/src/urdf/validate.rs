//! Conversion of a parsed `urdf_rs::Robot` into a validated [`Robot`].
//!
//! Checks run in this order, so that the first error reported is the most
//! local one: links (names), then each joint in document order (name,
//! type, parent and child link, origin, axis, limits, mimic numbers), then
//! the tree (two parents, cycles, roots), then mimic targets and chains.

use std::collections::HashMap;

use super::error::UrdfError;
use super::model::{Joint, JointIdx, JointKind, Limits, Link, LinkIdx, Mimic, Origin};
use super::robot::Robot;

/// Source name used by `TryFrom<&urdf_rs::Robot>`, which has no file name.
pub const IN_MEMORY_SOURCE: &str = "<in-memory URDF>";

/// Norm below which an axis counts as zero.
const MIN_AXIS_NORM: f64 = 1e-12;

impl TryFrom<&urdf_rs::Robot> for Robot {
    type Error = UrdfError;

    /// Validates a robot parsed by urdf-rs; errors name
    /// [`IN_MEMORY_SOURCE`] as their source. Use [`Robot::from_urdf_rs`] to
    /// give a file name.
    fn try_from(robot: &urdf_rs::Robot) -> Result<Self, Self::Error> {
        Robot::from_urdf_rs(robot, IN_MEMORY_SOURCE)
    }
}

impl Robot {
    /// Validates a robot parsed by urdf-rs; `source` (a file name) is
    /// used in error messages.
    pub fn from_urdf_rs(robot: &urdf_rs::Robot, source: &str) -> Result<Robot, UrdfError> {
        Converter { file: source }.convert(robot)
    }
}

/// A joint's `<mimic>` as declared (target not yet resolved).
struct DeclaredMimic<'a> {
    target: &'a str,
    multiplier: f64,
    offset: f64,
}

struct Converter<'s> {
    file: &'s str,
}

impl Converter<'_> {
    fn file(&self) -> String {
        self.file.to_owned()
    }

    fn convert(&self, robot: &urdf_rs::Robot) -> Result<Robot, UrdfError> {
        let (mut links, link_names) = self.links(robot)?;

        let mut joints = Vec::with_capacity(robot.joints.len());
        let mut joint_names = HashMap::with_capacity(robot.joints.len());
        let mut declared_mimics = Vec::with_capacity(robot.joints.len());
        for (i, uj) in robot.joints.iter().enumerate() {
            if uj.name.is_empty() {
                return Err(UrdfError::EmptyName {
                    file: self.file(),
                    element: "joint",
                    position: i + 1,
                });
            }
            if joint_names.insert(uj.name.clone(), JointIdx(i)).is_some() {
                return Err(UrdfError::DuplicateJoint {
                    file: self.file(),
                    joint: uj.name.clone(),
                });
            }
            let (joint, mimic) = self.joint(uj, &link_names)?;
            joints.push(joint);
            declared_mimics.push(mimic);
        }

        let root = self.tree(&mut links, &joints)?;
        self.resolve_mimics(&mut joints, &declared_mimics, &joint_names)?;

        let mut actuated = Vec::new();
        let mut actuated_pos = vec![None; joints.len()];
        for (i, joint) in joints.iter().enumerate() {
            if joint.is_actuated() {
                if let Some(slot) = actuated_pos.get_mut(i) {
                    *slot = Some(actuated.len());
                }
                actuated.push(JointIdx(i));
            }
        }

        Ok(Robot {
            name: robot.name.clone(),
            source: self.file(),
            links,
            joints,
            root,
            link_names,
            joint_names,
            actuated,
            actuated_pos,
        })
    }

    /// Links with unique non-empty names (tree fields still empty).
    fn links(
        &self,
        robot: &urdf_rs::Robot,
    ) -> Result<(Vec<Link>, HashMap<String, LinkIdx>), UrdfError> {
        if robot.links.is_empty() {
            return Err(UrdfError::NoLinks { file: self.file() });
        }
        let mut links = Vec::with_capacity(robot.links.len());
        let mut names = HashMap::with_capacity(robot.links.len());
        for (i, ul) in robot.links.iter().enumerate() {
            if ul.name.is_empty() {
                return Err(UrdfError::EmptyName {
                    file: self.file(),
                    element: "link",
                    position: i + 1,
                });
            }
            if names.insert(ul.name.clone(), LinkIdx(i)).is_some() {
                return Err(UrdfError::DuplicateLink {
                    file: self.file(),
                    link: ul.name.clone(),
                });
            }
            links.push(Link {
                name: ul.name.clone(),
                parent_joint: None,
                child_joints: Vec::new(),
            });
        }
        Ok((links, names))
    }

    /// One joint's own data; the mimic target is resolved later.
    fn joint<'a>(
        &self,
        uj: &'a urdf_rs::Joint,
        link_names: &HashMap<String, LinkIdx>,
    ) -> Result<(Joint, Option<DeclaredMimic<'a>>), UrdfError> {
        let name = &uj.name;
        let kind = match uj.joint_type {
            urdf_rs::JointType::Revolute => JointKind::Revolute,
            urdf_rs::JointType::Continuous => JointKind::Continuous,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            urdf_rs::JointType::Fixed => JointKind::Fixed,
            urdf_rs::JointType::Floating => return Err(self.unsupported(name, "floating")),
            urdf_rs::JointType::Planar => return Err(self.unsupported(name, "planar")),
            urdf_rs::JointType::Spherical => return Err(self.unsupported(name, "spherical")),
        };
        let parent =
            *link_names
                .get(&uj.parent.link)
                .ok_or_else(|| UrdfError::UnknownParentLink {
                    file: self.file(),
                    joint: name.clone(),
                    link: uj.parent.link.clone(),
                })?;
        let child = *link_names
            .get(&uj.child.link)
            .ok_or_else(|| UrdfError::UnknownChildLink {
                file: self.file(),
                joint: name.clone(),
                link: uj.child.link.clone(),
            })?;

        const XYZ: [&str; 3] = ["origin xyz[0]", "origin xyz[1]", "origin xyz[2]"];
        const RPY: [&str; 3] = ["origin rpy[0]", "origin rpy[1]", "origin rpy[2]"];
        for ((field_xyz, field_rpy), (&x, &r)) in XYZ
            .iter()
            .zip(RPY.iter())
            .zip(uj.origin.xyz.iter().zip(uj.origin.rpy.iter()))
        {
            self.finite(name, field_xyz, x)?;
            self.finite(name, field_rpy, r)?;
        }
        let origin = Origin {
            xyz: uj.origin.xyz.0,
            rpy: uj.origin.rpy.0,
        };

        let axis = if kind == JointKind::Fixed {
            [1.0, 0.0, 0.0]
        } else {
            self.axis(name, uj.axis.xyz.0)?
        };
        let limits = self.limits(name, kind, &uj.limit)?;

        let mimic = match &uj.mimic {
            None => None,
            Some(_) if kind == JointKind::Fixed => {
                return Err(UrdfError::FixedJointMimics {
                    file: self.file(),
                    joint: name.clone(),
                });
            }
            Some(m) => {
                let multiplier = m.multiplier.unwrap_or(1.0);
                let offset = m.offset.unwrap_or(0.0);
                self.finite(name, "mimic multiplier", multiplier)?;
                self.finite(name, "mimic offset", offset)?;
                Some(DeclaredMimic {
                    target: &m.joint,
                    multiplier,
                    offset,
                })
            }
        };

        Ok((
            Joint {
                name: name.clone(),
                kind,
                parent,
                child,
                origin,
                axis,
                limits,
                // Resolved by `resolve_mimics`.
                mimic: None,
            },
            mimic,
        ))
    }

    fn unsupported(&self, joint: &str, kind: &'static str) -> UrdfError {
        UrdfError::UnsupportedJointType {
            file: self.file(),
            joint: joint.to_owned(),
            kind,
        }
    }

    fn finite(&self, joint: &str, field: &'static str, value: f64) -> Result<(), UrdfError> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(UrdfError::NonFinite {
                file: self.file(),
                joint: joint.to_owned(),
                field,
                value,
            })
        }
    }

    /// The normalized axis of a movable joint.
    fn axis(&self, joint: &str, axis: [f64; 3]) -> Result<[f64; 3], UrdfError> {
        const FIELDS: [&str; 3] = ["axis[0]", "axis[1]", "axis[2]"];
        for (field, &c) in FIELDS.iter().zip(axis.iter()) {
            self.finite(joint, field, c)?;
        }
        // Scale by the largest component first: no overflow for huge
        // components, no underflow for tiny ones.
        let scale = axis.iter().fold(0.0_f64, |m, c| m.max(c.abs()));
        let zero = || UrdfError::ZeroAxis {
            file: self.file(),
            joint: joint.to_owned(),
            axis,
        };
        if scale == 0.0 {
            return Err(zero());
        }
        let scaled = axis.map(|c| c / scale);
        let unit_norm = scaled.iter().map(|c| c * c).sum::<f64>().sqrt();
        if scale * unit_norm < MIN_AXIS_NORM {
            return Err(zero());
        }
        Ok(scaled.map(|c| c / unit_norm))
    }

    fn limits(
        &self,
        joint: &str,
        kind: JointKind,
        limit: &urdf_rs::JointLimit,
    ) -> Result<Option<Limits>, UrdfError> {
        // urdf-rs turns an absent <limit> into all zeros.
        let absent = limit.lower == 0.0
            && limit.upper == 0.0
            && limit.velocity == 0.0
            && limit.effort == 0.0;
        match kind {
            JointKind::Fixed => Ok(None),
            JointKind::Continuous => {
                let (velocity, effort) = if absent {
                    (f64::INFINITY, f64::INFINITY)
                } else {
                    (
                        self.rate_limit(joint, "limit velocity", limit.velocity)?,
                        self.rate_limit(joint, "limit effort", limit.effort)?,
                    )
                };
                Ok(Some(Limits {
                    lower: f64::NEG_INFINITY,
                    upper: f64::INFINITY,
                    velocity,
                    effort,
                }))
            }
            JointKind::Revolute | JointKind::Prismatic => {
                if absent {
                    return Err(UrdfError::MissingLimits {
                        file: self.file(),
                        joint: joint.to_owned(),
                        kind: kind.as_str(),
                    });
                }
                self.finite(joint, "limit lower", limit.lower)?;
                self.finite(joint, "limit upper", limit.upper)?;
                let velocity = self.rate_limit(joint, "limit velocity", limit.velocity)?;
                let effort = self.rate_limit(joint, "limit effort", limit.effort)?;
                if limit.lower > limit.upper {
                    return Err(UrdfError::LowerAboveUpper {
                        file: self.file(),
                        joint: joint.to_owned(),
                        lower: limit.lower,
                        upper: limit.upper,
                    });
                }
                Ok(Some(Limits {
                    lower: limit.lower,
                    upper: limit.upper,
                    velocity,
                    effort,
                }))
            }
        }
    }

    /// A velocity or effort limit: `>= 0`, `+inf` allowed (unlimited).
    fn rate_limit(&self, joint: &str, field: &'static str, value: f64) -> Result<f64, UrdfError> {
        if value.is_nan() || value == f64::NEG_INFINITY {
            return Err(UrdfError::NonFinite {
                file: self.file(),
                joint: joint.to_owned(),
                field,
                value,
            });
        }
        if value < 0.0 {
            return Err(UrdfError::NegativeLimit {
                file: self.file(),
                joint: joint.to_owned(),
                field,
                value,
            });
        }
        Ok(value)
    }

    /// Fills the links' parent and child joints, checks that they form one
    /// tree, and returns its root.
    fn tree(&self, links: &mut [Link], joints: &[Joint]) -> Result<LinkIdx, UrdfError> {
        for (i, joint) in joints.iter().enumerate() {
            let joint_idx = JointIdx(i);
            let Some(child) = links.get_mut(joint.child.0) else {
                continue;
            };
            if let Some(first) = child.parent_joint {
                return Err(UrdfError::MultipleParents {
                    file: self.file(),
                    link: child.name.clone(),
                    first: joint_name(joints, first),
                    second: joint.name.clone(),
                });
            }
            child.parent_joint = Some(joint_idx);
            if let Some(parent) = links.get_mut(joint.parent.0) {
                parent.child_joints.push(joint_idx);
            }
        }

        self.check_acyclic(links, joints)?;

        let roots: Vec<LinkIdx> = (0..links.len())
            .map(LinkIdx)
            .filter(|&l| links.get(l.0).is_some_and(|l| l.parent_joint.is_none()))
            .collect();
        match roots.as_slice() {
            [root] => Ok(*root),
            // No root at all implies a cycle, reported above.
            _ => Err(UrdfError::MultipleRoots {
                file: self.file(),
                roots: roots.iter().map(|&l| link_name(links, l)).collect(),
            }),
        }
    }

    /// Walks up from every link; a walk that meets itself is a cycle.
    fn check_acyclic(&self, links: &[Link], joints: &[Joint]) -> Result<(), UrdfError> {
        #[derive(Clone, Copy, PartialEq)]
        enum State {
            Unvisited,
            OnPath,
            Done,
        }
        let mut state = vec![State::Unvisited; links.len()];
        let mut path: Vec<LinkIdx> = Vec::new();
        for start in 0..links.len() {
            path.clear();
            let mut current = LinkIdx(start);
            loop {
                match state.get(current.0) {
                    Some(State::Unvisited) => {}
                    Some(State::OnPath) => {
                        let from = path.iter().position(|&l| l == current).unwrap_or(0);
                        return Err(UrdfError::Cycle {
                            file: self.file(),
                            links: path
                                .get(from..)
                                .unwrap_or_default()
                                .iter()
                                .map(|&l| link_name(links, l))
                                .collect(),
                        });
                    }
                    Some(State::Done) | None => break,
                }
                if let Some(s) = state.get_mut(current.0) {
                    *s = State::OnPath;
                }
                path.push(current);
                let parent = links
                    .get(current.0)
                    .and_then(|l| l.parent_joint)
                    .and_then(|j| joints.get(j.0))
                    .map(|j| j.parent);
                match parent {
                    Some(p) => current = p,
                    None => break,
                }
            }
            for l in &path {
                if let Some(s) = state.get_mut(l.0) {
                    *s = State::Done;
                }
            }
        }
        Ok(())
    }

    /// Resolves every mimic to an independent joint, composing chains.
    fn resolve_mimics(
        &self,
        joints: &mut [Joint],
        declared: &[Option<DeclaredMimic<'_>>],
        joint_names: &HashMap<String, JointIdx>,
    ) -> Result<(), UrdfError> {
        // Targets first: every declared target exists and is movable.
        let mut targets: Vec<Option<(JointIdx, f64, f64)>> = Vec::with_capacity(declared.len());
        for (i, d) in declared.iter().enumerate() {
            let Some(d) = d else {
                targets.push(None);
                continue;
            };
            let name = joint_name(joints, JointIdx(i));
            let target =
                *joint_names
                    .get(d.target)
                    .ok_or_else(|| UrdfError::UnknownMimicJoint {
                        file: self.file(),
                        joint: name.clone(),
                        target: d.target.to_owned(),
                    })?;
            if joints
                .get(target.0)
                .is_none_or(|t| t.kind == JointKind::Fixed)
            {
                return Err(UrdfError::MimicOfFixed {
                    file: self.file(),
                    joint: name,
                    target: d.target.to_owned(),
                });
            }
            targets.push(Some((target, d.multiplier, d.offset)));
        }

        // Then chains: q_j = m q_t + o, q_t = m_t q_u + o_t
        //   => q_j = (m m_t) q_u + (m o_t + o).
        let mut on_chain = vec![false; joints.len()];
        let mut chain: Vec<JointIdx> = Vec::new();
        let mut resolved = Vec::with_capacity(joints.len());
        for (i, first) in targets.iter().enumerate() {
            let Some(&(mut target, mut multiplier, mut offset)) = first.as_ref() else {
                resolved.push(None);
                continue;
            };
            for j in chain.drain(..) {
                if let Some(flag) = on_chain.get_mut(j.0) {
                    *flag = false;
                }
            }
            chain.push(JointIdx(i));
            if let Some(flag) = on_chain.get_mut(i) {
                *flag = true;
            }
            while let Some(&Some((next, m_t, o_t))) = targets.get(target.0) {
                if on_chain.get(target.0).copied().unwrap_or(true) {
                    let from = chain.iter().position(|&j| j == target).unwrap_or(0);
                    return Err(UrdfError::MimicCycle {
                        file: self.file(),
                        joints: chain
                            .get(from..)
                            .unwrap_or_default()
                            .iter()
                            .map(|&j| joint_name(joints, j))
                            .collect(),
                    });
                }
                chain.push(target);
                if let Some(flag) = on_chain.get_mut(target.0) {
                    *flag = true;
                }
                offset += multiplier * o_t;
                multiplier *= m_t;
                target = next;
            }
            let name = joint_name(joints, JointIdx(i));
            self.finite(
                &name,
                "mimic multiplier (composed along a mimic chain)",
                multiplier,
            )?;
            self.finite(&name, "mimic offset (composed along a mimic chain)", offset)?;
            resolved.push(Some(Mimic {
                joint: target,
                multiplier,
                offset,
            }));
        }
        for (joint, mimic) in joints.iter_mut().zip(resolved) {
            joint.mimic = mimic;
        }
        Ok(())
    }
}

fn joint_name(joints: &[Joint], j: JointIdx) -> String {
    joints.get(j.0).map(|j| j.name.clone()).unwrap_or_default()
}

fn link_name(links: &[Link], l: LinkIdx) -> String {
    links.get(l.0).map(|l| l.name.clone()).unwrap_or_default()
}
