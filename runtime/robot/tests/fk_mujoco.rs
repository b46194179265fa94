//! FK of the shipped description matches MuJoCo's mj_kinematics on mjlab's G1 (g1_mjlab_nomesh.xml, MuJoCo's
//! Python package from the workspace venv) for the same 1000 random configurations as the URDF test.
mod common;
use common::{python, random_qpos, shared, Rng};
use glam::{DMat3, DQuat, DVec3};
use kino_robot::{Frame, Model};
use std::io::Write;
use std::process::{Command, Stdio};

/// Position tolerance, m.
const TOL_P: f64 = 1e-6;
/// The MJCF writes its body quaternions with 6 significant digits (e.g. 0.996179 for cos(0.08745)), so frame
/// orientations differ from the exact URDF angles by up to 1.5e-6 rad at the hands (measured); the URDF test
/// holds 1e-6 exactly against the unrounded source.
const TOL_R: f64 = 3e-6;

#[test]
fn fk_of_the_shipped_model_matches_mujoco_mj_kinematics_on_the_mjlab_g1() {
    let model = Model::g1();
    let mut rng = Rng::seeded(5);
    let configs: Vec<Vec<f64>> = (0..1000).map(|_| random_qpos(&model, &mut rng)).collect();
    let bodies: Vec<&str> = model.bodies.iter().map(|b| b.name.as_str()).collect();
    let sites = [
        "left_foot",
        "right_foot",
        "left_palm",
        "right_palm",
        "imu_in_pelvis",
        "imu_in_torso",
    ];
    let xml = shared().join("robots/g1/g1_mjlab_nomesh.xml");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/mj_kinematics.py");
    let mut child = Command::new(python())
        .args([
            script,
            xml.to_str().unwrap(),
            &bodies.join(","),
            &sites.join(","),
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start python");
    let mut text = String::new();
    for q in &configs {
        let row: Vec<String> = q.iter().map(|x| format!("{x:.17e}")).collect();
        text.push_str(&row.join(" "));
        text.push('\n');
    }
    child
        .stdin
        .take()
        .unwrap()
        .write_all(text.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "mujoco oracle failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: Vec<Vec<f64>> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| l.split_whitespace().map(|t| t.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), configs.len());

    let mut kin = model.kinematics();
    let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
    let nb = bodies.len();
    for (q, row) in configs.iter().zip(&rows) {
        model.forward(q, &mut kin);
        for (i, name) in bodies.iter().enumerate() {
            let p = DVec3::new(row[3 * i], row[3 * i + 1], row[3 * i + 2]);
            let o = 3 * nb + 4 * i;
            let r = DQuat::from_xyzw(row[o + 1], row[o + 2], row[o + 3], row[o]).normalize();
            let (mp, mr) = model.frame_pose(&kin, Frame::Body(i));
            let dp = (mp - p).length();
            let dr = kino_robot::rot_log(mr * DMat3::from_quat(r).transpose()).length();
            worst_p = worst_p.max(dp);
            worst_r = worst_r.max(dr);
            assert!(
                dp <= TOL_P && dr <= TOL_R,
                "body {name}: {dp:e} m, {dr:e} rad"
            );
        }
        for (k, name) in sites.iter().enumerate() {
            let o = 7 * nb + 3 * k;
            let p = DVec3::new(row[o], row[o + 1], row[o + 2]);
            let m0 = 7 * nb + 3 * sites.len() + 9 * k;
            let m = DMat3::from_cols_array(&[
                row[m0],
                row[m0 + 3],
                row[m0 + 6],
                row[m0 + 1],
                row[m0 + 4],
                row[m0 + 7],
                row[m0 + 2],
                row[m0 + 5],
                row[m0 + 8],
            ]);
            let f = model.frame(name).unwrap();
            let (mp, mr) = model.frame_pose(&kin, f);
            let dp = (mp - p).length();
            let dr = kino_robot::rot_log(mr * m.transpose()).length();
            worst_p = worst_p.max(dp);
            worst_r = worst_r.max(dr);
            assert!(
                dp <= TOL_P && dr <= TOL_R,
                "site {name}: {dp:e} m, {dr:e} rad"
            );
        }
    }
    eprintln!("worst vs MuJoCo: {worst_p:e} m, {worst_r:e} rad");
}
