//! Mutation fuzzing of URDF import: mutated versions of the bundled robots
//! must give `Ok` or `Err`, never a panic, and every `Ok` must satisfy the
//! documented invariants of `Robot`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use tfa_codegen::urdf::{JointKind, Robot, TEST_MIXED_URDF, UR10_URDF};

/// Replacement attribute values: numbers that are not, names that exist,
/// joint types that are rejected.
const VALUES: &[&str] = &[
    "",
    " ",
    "nan",
    "NaN",
    "-nan",
    "inf",
    "-inf",
    "1e400",
    "-1e400",
    "1e-400",
    "0",
    "-0",
    "1e308 1e308 1e308",
    "0 0 0",
    "1e-13 0 0",
    "1 2",
    "1 2 3 4",
    "1 x 2",
    "abc",
    "&amp;",
    "\u{e9}\u{1F916}",
    "base_link",
    "tool0",
    "base",
    "tip",
    "link1",
    "shoulder_link",
    "shoulder_pan_joint",
    "elbow_joint",
    "j1_revolute",
    "j5_mimic",
    "j4_continuous",
    "floating",
    "planar",
    "spherical",
    "fixed",
    "continuous",
    "prismatic",
    "revolute",
    "bogus",
];

/// Snippets worth inserting anywhere.
const SNIPPETS: &[&str] = &[
    "<",
    ">",
    "/>",
    "\"",
    "</joint>",
    "<link name=\"extra\"/>",
    "<joint name=\"x\" type=\"fixed\"><parent link=\"tip\"/><child link=\"base_link\"/></joint>",
    "<mimic joint=\"j1_revolute\"/>",
    "<mimic joint=\"shoulder_pan_joint\" multiplier=\"nan\"/>",
    "<limit lower=\"1\" upper=\"0\" velocity=\"1\" effort=\"1\"/>",
    "<axis xyz=\"0 0 0\"/>",
    "<origin xyz=\"nan 0 0\"/>",
    "<!--",
    "-->",
    "<![CDATA[",
    "&#0;",
    "&#xFFFFFFFF;",
    "&bogus;",
    "<?xml version=\"1.0\"?>",
    "\u{0}",
];

#[derive(Debug, Clone)]
enum Mutation {
    Delete {
        at: usize,
        len: usize,
    },
    InsertBytes {
        at: usize,
        bytes: Vec<u8>,
    },
    InsertSnippet {
        at: usize,
        snippet: usize,
    },
    Replace {
        at: usize,
        len: usize,
        bytes: Vec<u8>,
    },
    SetAttribute {
        nth: usize,
        value: usize,
    },
    SetAttributeNumber {
        nth: usize,
        value: f64,
    },
    DuplicateElement {
        nth: usize,
    },
    DeleteElement {
        nth: usize,
    },
    Nest {
        at: usize,
        depth: usize,
    },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let at = any::<usize>();
    prop_oneof![
        (at, 0..64_usize).prop_map(|(at, len)| Mutation::Delete { at, len }),
        (at, prop::collection::vec(any::<u8>(), 0..12))
            .prop_map(|(at, bytes)| Mutation::InsertBytes { at, bytes }),
        (at, 0..SNIPPETS.len()).prop_map(|(at, snippet)| Mutation::InsertSnippet { at, snippet }),
        (at, 0..16_usize, prop::collection::vec(any::<u8>(), 0..8))
            .prop_map(|(at, len, bytes)| Mutation::Replace { at, len, bytes }),
        (any::<usize>(), 0..VALUES.len())
            .prop_map(|(nth, value)| Mutation::SetAttribute { nth, value }),
        (any::<usize>(), any::<f64>())
            .prop_map(|(nth, value)| Mutation::SetAttributeNumber { nth, value }),
        any::<usize>().prop_map(|nth| Mutation::DuplicateElement { nth }),
        any::<usize>().prop_map(|nth| Mutation::DeleteElement { nth }),
        (at, 0..100_usize).prop_map(|(at, depth)| Mutation::Nest { at, depth }),
    ]
}

/// Byte ranges of attribute values (between `="` and the next `"`).
fn attribute_values(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i + 1 < text.len() {
        if text[i] == b'=' && text[i + 1] == b'"' {
            let start = i + 2;
            if let Some(len) = text[start..].iter().position(|&b| b == b'"') {
                out.push((start, start + len));
                i = start + len;
            }
        }
        i += 1;
    }
    out
}

/// Byte ranges of `<link .../>`, `<joint ...</joint>` and their children
/// elements such as `<limit .../>` (self-closing ones only).
fn elements(text: &[u8]) -> Vec<(usize, usize)> {
    let s = String::from_utf8_lossy(text);
    let mut out = Vec::new();
    for (start, _) in s.match_indices("<joint ") {
        if let Some(len) = s[start..].find("</joint>") {
            out.push((start, start + len + "</joint>".len()));
        }
    }
    for (start, _) in s.match_indices('<') {
        if s[start..].starts_with("</") {
            continue;
        }
        if let Some(len) = s[start..].find('>')
            && s[start..start + len].ends_with('/')
        {
            out.push((start, start + len + 1));
        }
    }
    // `match_indices` works on the lossy text; keep ranges valid for bytes.
    out.retain(|&(a, b)| a <= b && b <= text.len());
    out
}

fn apply(text: &mut Vec<u8>, m: &Mutation) {
    let n = text.len();
    match m {
        Mutation::Delete { at, len } => {
            let a = at % (n + 1);
            let b = (a + len).min(n);
            text.drain(a..b);
        }
        Mutation::InsertBytes { at, bytes } => {
            let a = at % (n + 1);
            text.splice(a..a, bytes.iter().copied());
        }
        Mutation::InsertSnippet { at, snippet } => {
            let a = at % (n + 1);
            text.splice(a..a, SNIPPETS[*snippet].bytes());
        }
        Mutation::Replace { at, len, bytes } => {
            let a = at % (n + 1);
            let b = (a + len).min(n);
            text.splice(a..b, bytes.iter().copied());
        }
        Mutation::SetAttribute { nth, value } => {
            let values = attribute_values(text);
            if !values.is_empty() {
                let (a, b) = values[nth % values.len()];
                text.splice(a..b, VALUES[*value].bytes());
            }
        }
        Mutation::SetAttributeNumber { nth, value } => {
            let values = attribute_values(text);
            if !values.is_empty() {
                let (a, b) = values[nth % values.len()];
                text.splice(a..b, value.to_string().into_bytes());
            }
        }
        Mutation::DuplicateElement { nth } => {
            let elements = elements(text);
            if !elements.is_empty() {
                let (a, b) = elements[nth % elements.len()];
                let copy = text[a..b].to_vec();
                text.splice(b..b, copy);
            }
        }
        Mutation::Nest { at, depth } => {
            let a = at % (n + 1);
            let nest = "<x>".repeat(*depth) + &"</x>".repeat(*depth);
            text.splice(a..a, nest.into_bytes());
        }
        Mutation::DeleteElement { nth } => {
            let elements = elements(text);
            if !elements.is_empty() {
                let (a, b) = elements[nth % elements.len()];
                text.drain(a..b);
            }
        }
    }
}

/// The documented invariants of an accepted robot.
fn check_invariants(robot: &Robot) {
    let root = robot.root();
    assert!(!robot.links().is_empty());
    assert_eq!(robot.parent_joint(root), None);
    let roots = robot
        .links()
        .iter()
        .filter(|l| l.parent_joint.is_none())
        .count();
    assert_eq!(roots, 1);
    for (i, link) in robot.links().iter().enumerate() {
        let idx = robot.link(&link.name).unwrap();
        assert_eq!(idx.index(), i);
        let path = robot.path_to_root(idx);
        match path.last() {
            Some(&j) => assert_eq!(robot[j].parent, root),
            None => assert_eq!(idx, root),
        }
    }
    for (i, joint) in robot.joints().iter().enumerate() {
        assert_eq!(robot.joint(&joint.name).unwrap().index(), i);
        assert!(
            joint
                .origin
                .xyz
                .iter()
                .chain(&joint.origin.rpy)
                .all(|v| v.is_finite())
        );
        let norm = joint.axis.iter().map(|c| c * c).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-12, "{joint:?}");
        match (joint.kind, joint.limits) {
            (JointKind::Fixed, None) => {}
            (JointKind::Continuous, Some(l)) => {
                assert!(!l.has_position_limits());
                assert!(l.velocity >= 0.0 && l.effort >= 0.0);
            }
            (JointKind::Revolute | JointKind::Prismatic, Some(l)) => {
                assert!(l.has_position_limits() && l.lower <= l.upper);
                assert!(l.velocity >= 0.0 && l.effort >= 0.0);
            }
            other => panic!("limits {other:?}"),
        }
        if let Some(m) = joint.mimic {
            assert!(joint.kind.is_movable());
            assert!(robot[m.joint].is_actuated());
            assert!(m.multiplier.is_finite() && m.offset.is_finite());
        }
    }
    for &j in robot.actuated_joints() {
        assert!(robot[j].is_actuated());
    }
    let actuated = robot.joints().iter().filter(|j| j.is_actuated()).count();
    assert_eq!(actuated, robot.actuated_joints().len());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn urdf_import_never_panics(
        ur10 in any::<bool>(),
        mutations in prop::collection::vec(mutation(), 1..5),
    ) {
        let base = if ur10 { UR10_URDF } else { TEST_MIXED_URDF };
        let mut text = base.as_bytes().to_vec();
        for m in &mutations {
            apply(&mut text, m);
        }
        let text = String::from_utf8_lossy(&text);
        if let Ok(robot) = Robot::from_urdf_str(&text, "fuzz.urdf") {
            check_invariants(&robot);
        }
    }
}

#[test]
fn urdf_bundled_robots_satisfy_invariants() {
    for (text, source) in [
        (UR10_URDF, "ur10.urdf"),
        (TEST_MIXED_URDF, "test_mixed.urdf"),
    ] {
        check_invariants(&Robot::from_urdf_str(text, source).unwrap());
    }
}
