//! FK of the shipped description equals FK of the Unitree URDF, computed here independently (nalgebra
//! isometries straight from the parsed URDF) for every link, on 1000 random configurations.
mod common;
use common::{random_qpos, shared, Rng};
use kino_robot::{Frame, Model};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::collections::HashMap;

/// World pose of every URDF link for a floating-base configuration, by recursion over the URDF joints.
fn urdf_fk(
    robot: &urdf_rs::Robot,
    root: &str,
    qpos: &[f64],
    joint_q: &HashMap<String, f64>,
) -> HashMap<String, Isometry3<f64>> {
    let mut out = HashMap::new();
    let rq = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        qpos[3], qpos[4], qpos[5], qpos[6],
    ));
    out.insert(
        root.to_string(),
        Isometry3::from_parts(Translation3::new(qpos[0], qpos[1], qpos[2]), rq),
    );
    let mut frontier = vec![root.to_string()];
    while let Some(link) = frontier.pop() {
        let parent = out[&link];
        for j in robot.joints.iter().filter(|j| j.parent.link == link) {
            let o = &j.origin;
            let origin = Isometry3::from_parts(
                Translation3::new(o.xyz[0], o.xyz[1], o.xyz[2]),
                UnitQuaternion::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]),
            );
            let motion = match j.joint_type {
                urdf_rs::JointType::Fixed => Isometry3::identity(),
                _ => {
                    let axis = nalgebra::Unit::new_normalize(Vector3::new(
                        j.axis.xyz[0],
                        j.axis.xyz[1],
                        j.axis.xyz[2],
                    ));
                    Isometry3::from_parts(
                        Translation3::identity(),
                        UnitQuaternion::from_axis_angle(&axis, joint_q[&j.name]),
                    )
                }
            };
            out.insert(j.child.link.clone(), parent * origin * motion);
            frontier.push(j.child.link.clone());
        }
    }
    out
}

#[test]
fn fk_of_the_shipped_model_equals_fk_of_the_unitree_urdf_on_1000_random_configurations() {
    let path = shared().join("robots/g1/g1_29dof_rev_1_0.urdf");
    let robot = urdf_rs::read_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let model = Model::g1();
    let mut kin = model.kinematics();
    let mut rng = Rng::seeded(5);
    let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
    let mut compared = 0;
    for _ in 0..1000 {
        let q = random_qpos(&model, &mut rng);
        let joint_q: HashMap<String, f64> = model
            .joints
            .iter()
            .map(|j| (j.name.clone(), q[j.qpos]))
            .collect();
        let truth = urdf_fk(&robot, "pelvis", &q, &joint_q);
        model.forward(&q, &mut kin);
        for link in &robot.links {
            let f = model
                .frame(&link.name)
                .unwrap_or_else(|e| panic!("link {} missing in the model: {e}", link.name));
            let (p, r) = model.frame_pose(&kin, f);
            let t = truth[&link.name];
            let dp = (Vector3::new(p.x, p.y, p.z) - t.translation.vector).norm();
            let rm = nalgebra::Matrix3::from_column_slice(&r.to_cols_array());
            let rq = UnitQuaternion::from_matrix(&rm);
            let dr = rq.angle_to(&t.rotation);
            worst_p = worst_p.max(dp);
            worst_r = worst_r.max(dr);
            compared += 1;
            assert!(
                dp <= 1e-6 && dr <= 1e-6,
                "{}: position error {dp:e} m, rotation error {dr:e} rad",
                link.name
            );
        }
    }
    assert_eq!(compared, 1000 * robot.links.len());
    eprintln!(
        "worst position error {worst_p:e} m, rotation error {worst_r:e} rad over {compared} frames"
    );
}

#[test]
fn every_urdf_link_becomes_a_body_or_a_site_and_joints_keep_sdk_order() {
    let path = shared().join("robots/g1/g1_29dof_rev_1_0.urdf");
    let robot = urdf_rs::read_file(&path).unwrap();
    let model = Model::g1();
    let moving = robot
        .joints
        .iter()
        .filter(|j| j.joint_type == urdf_rs::JointType::Revolute)
        .count();
    assert_eq!(model.joints.len(), moving);
    assert_eq!(model.bodies.len(), moving + 1);
    for (i, j) in model.joints.iter().enumerate() {
        assert_eq!(j.name, kino_robot::JOINTS[i].name, "joint {i}");
        assert_eq!(j.qpos, 7 + i);
    }
    for link in &robot.links {
        assert!(
            matches!(
                model.frame(&link.name),
                Ok(Frame::Body(_)) | Ok(Frame::Site(_))
            ),
            "{}",
            link.name
        );
    }
}
