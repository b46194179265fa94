//! The shipped joint table agrees with the facts compiled in ../shared/robots/g1/g1_joints.csv.
use kino_robot::{joint_index, JOINTS, NUM_JOINTS};

#[test]
fn joint_table_matches_the_shared_csv_in_order_and_values() {
    let path = kino_rt::shared_dir().join("robots/g1/g1_joints.csv");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let mut count = 0;
    for line in lines.filter(|l| !l.trim().is_empty()) {
        let f: Vec<&str> = line.split(',').collect();
        let i: usize = f[col("sdk_index")].parse().unwrap();
        let j = &JOINTS[i];
        assert_eq!(j.name, f[col("joint_name")]);
        let num = |n: &str| f[col(n)].parse::<f64>().unwrap();
        assert_eq!(j.lower, num("lower_rad"), "{}", j.name);
        assert_eq!(j.upper, num("upper_rad"), "{}", j.name);
        assert_eq!(j.effort, num("effort_limit_nm"), "{}", j.name);
        assert_eq!(j.velocity, num("velocity_limit_rads"), "{}", j.name);
        assert_eq!(j.default_q, num("default_q_beyondmimic"), "{}", j.name);
        assert_eq!(j.hold_kp, num("kp_unitree_rl_gym"), "{}", j.name);
        assert_eq!(j.hold_kd, num("kd_unitree_rl_gym"), "{}", j.name);
        assert_eq!(j.armature, num("armature"), "{}", j.name);
        count += 1;
    }
    assert_eq!(count, NUM_JOINTS);
}

#[test]
fn every_default_pose_lies_inside_its_joint_limits() {
    for j in &JOINTS {
        assert!(
            j.lower <= j.default_q && j.default_q <= j.upper,
            "{}",
            j.name
        );
    }
}

#[test]
fn joints_are_found_by_name_and_unknown_names_are_not() {
    assert_eq!(joint_index("waist_yaw_joint"), Some(12));
    assert_eq!(joint_index("right_wrist_yaw_joint"), Some(28));
    assert_eq!(joint_index("tail_joint"), None);
}
