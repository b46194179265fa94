//! The shipped description is exactly what the writer tool makes from the Unitree URDF, and the joint table,
//! the description and the shared facts agree.
mod common;
use common::shared;
use kino_robot::{g1_extra_sites, Description, Model, JOINTS, NUM_JOINTS};

#[test]
fn the_shipped_description_is_the_writer_tools_output_for_the_unitree_urdf() {
    let path = shared().join("robots/g1/g1_29dof_rev_1_0.urdf");
    let d = Description::from_urdf_file(&path, &g1_extra_sites()).unwrap();
    let text = d.to_toml().unwrap();
    assert!(
        text == kino_robot::G1_29DOF_TOML,
        "data/g1_29dof.toml is stale: regenerate with `urdf_to_description {} --g1-sites -o runtime/robot/data/g1_29dof.toml`",
        path.display()
    );
    assert_eq!(Description::g1(), d);
}

#[test]
fn the_joint_table_agrees_with_the_description_in_order_limits_effort_and_velocity() {
    let model = Model::g1();
    assert_eq!(model.joints.len(), NUM_JOINTS);
    for (j, t) in model.joints.iter().zip(JOINTS.iter()) {
        assert_eq!(j.name, t.name);
        assert_eq!(j.effort, t.effort, "{}", j.name);
        assert_eq!(j.velocity, t.velocity, "{}", j.name);
        // The table carries the CSV's 5-decimal rounding of the URDF limits (e.g. knee −0.087267 → −0.08727).
        assert!(
            (j.lower - t.lower).abs() <= 5e-6,
            "{}: {} vs {}",
            j.name,
            j.lower,
            t.lower
        );
        assert!(
            (j.upper - t.upper).abs() <= 5e-6,
            "{}: {} vs {}",
            j.name,
            j.upper,
            t.upper
        );
    }
}

#[test]
fn total_mass_equals_the_urdf_and_mjlab_total_of_33_341_kg() {
    // Fact from shared/robots/g1/README.md: identical total mass 33.341 kg in the URDF and mjlab's MJCF.
    let m = Model::g1().total_mass();
    assert!((m - 33.341).abs() < 5e-4, "total mass {m}");
}

#[test]
fn the_ik_sites_sit_where_mjlab_puts_them() {
    let model = Model::g1();
    for (site, body, pos) in [
        ("left_foot", "left_ankle_roll_link", [0.04, 0.0, -0.037]),
        ("right_palm", "right_wrist_yaw_link", [0.08, 0.0, 0.0]),
    ] {
        let s = &model.sites[model.site(site).unwrap()];
        assert_eq!(model.bodies[s.body].name, body);
        assert_eq!(s.pos.to_array(), pos);
    }
}

#[test]
fn malformed_descriptions_are_refused_with_the_offending_item_named() {
    let mut d = Description::g1();
    d.bodies[3].parent = "nowhere_link".into();
    let e = d.validate().unwrap_err().to_string();
    assert!(
        e.contains("nowhere_link") && e.contains(&d.bodies[3].name),
        "{e}"
    );
    let mut d = Description::g1();
    d.bodies[5].joint.as_mut().unwrap().lower = 9.0;
    assert!(d
        .validate()
        .unwrap_err()
        .to_string()
        .contains(&d.bodies[5].joint.as_ref().unwrap().name));
    let mut d = Description::g1();
    d.sites[0].body = "ghost".into();
    assert!(d.validate().unwrap_err().to_string().contains("ghost"));
}
