//! `tfa-fk` (issue 14, item 6): full-precision JSON, the link list when
//! the tip is unknown, and no UR10 default tip for another URDF.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::process::Command;

fn fk(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tfa-fk"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The numbers of the JSON array after `"key": `.
fn array(json: &str, key: &str) -> Vec<f64> {
    let start = json.find(&format!("\"{key}\": [")).unwrap() + key.len() + 5;
    let end = start + json[start..].find(']').unwrap();
    json[start..end]
        .split(',')
        .map(|s| s.trim().parse::<f64>().unwrap())
        .collect()
}

/// `--json` prints every number in its round-trip form: the position
/// equals the deploy path's own UR10 model to the last bit it can tell.
#[test]
fn json_output_is_full_precision() {
    let q = [0.3, -1.2, 1.4, -1.8, -1.5, 0.4];
    let qs: Vec<String> = q.iter().map(|v| v.to_string()).collect();
    let mut args = vec!["--json"];
    args.extend(qs.iter().map(String::as_str));
    let (ok, out, err) = fk(&args);
    assert!(ok, "{err}");
    let p = array(&out, "position");
    let model = tfa_examples::robot_model::RobotModel::tool0_of(None).unwrap();
    let want = model.fk(&q).unwrap().translation.vector;
    for i in 0..3 {
        assert!((p[i] - want[i]).abs() < 1e-15, "{p:?} vs {want:?}");
    }
    // More digits than the table's six.
    assert!(out.contains(&format!("{:?}", p[0])), "{out}");
    assert_eq!(array(&out, "q"), q);
    assert!(out.contains("\"tip\": \"tool0\""), "{out}");
}

/// An unknown tip names the robot's links; another URDF has no `tool0`
/// default: its one end link is used, or several ends are listed.
#[test]
fn tips_are_explained() {
    let (ok, _, err) = fk(&["--tip", "flange", "0", "0", "0", "0", "0", "0"]);
    assert!(!ok);
    assert!(
        err.contains("no link named `flange`") && err.contains("tool0"),
        "{err}"
    );
    let panda = concat!(env!("CARGO_MANIFEST_DIR"), "/panda-app/robots/panda.urdf");
    let (ok, out, err) = fk(&["--urdf", panda, "0", "0", "0", "-1.5", "0", "1.5", "0"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("pose of `panda_link8` in `panda_link0`"),
        "{out}"
    );
    let dir = std::env::temp_dir().join(format!("tfa-fk-two-ends-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let urdf = dir.join("fork.urdf");
    std::fs::write(
        &urdf,
        r#"<robot name="fork"><link name="base"/><link name="left"/><link name="right"/>
<joint name="a" type="revolute"><parent link="base"/><child link="left"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
<joint name="b" type="revolute"><parent link="base"/><child link="right"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
</robot>"#,
    )
    .unwrap();
    let (ok, _, err) = fk(&["--urdf", urdf.to_str().unwrap(), "0", "0"]);
    assert!(!ok);
    assert!(
        err.contains("2 end links (left, right): choose one with --tip"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
