//! Configuration: defaults, the bring-up guide's example, and refusals.

use kino_g1_bridge::config::{BridgeConfig, G1_29DOF_REV_1_0};
use kino_g1_bridge::remote::Combo;

#[test]
fn the_defaults_are_the_real_robot_on_domain_0_and_validate() {
    let c = BridgeConfig::default();
    c.validate().unwrap();
    assert_eq!(
        (c.dds.domain_id, c.safety.expected_mode_machine),
        (0, G1_29DOF_REV_1_0)
    );
    assert_eq!(
        (c.dds.lowstate_topic.as_str(), c.dds.lowcmd_topic.as_str()),
        ("rt/lowstate", "rt/lowcmd")
    );
    assert!(
        !c.safety.trace_in_reserve,
        "no reserve-word tracing on the robot by default"
    );
}

#[test]
fn the_configuration_in_the_bringup_guide_parses_and_validates() {
    let doc = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/G1_BRINGUP.md"
    ))
    .unwrap();
    let start = doc.find("```toml\n").expect("a toml block in the guide") + 8;
    let end = start + doc[start..].find("```").unwrap();
    let cfg: BridgeConfig = toml::from_str(&doc[start..end]).expect("the guide's example parses");
    cfg.validate().unwrap();
    assert_eq!(cfg.dds.interface.as_deref(), Some("enp3s0"));
    assert_eq!(
        cfg.safety.estop_buttons,
        Combo::from_names(&["L2", "B"]).unwrap()
    );
}

#[test]
fn the_printed_configuration_reads_back_identically() {
    let mut c = BridgeConfig::default();
    c.dds.interface = Some("lo".into());
    c.rt.cpu = Some(3);
    let text = toml::to_string_pretty(&c).unwrap();
    assert_eq!(toml::from_str::<BridgeConfig>(&text).unwrap(), c);
}

#[test]
fn bad_configurations_are_refused_with_the_key_named() {
    assert!(
        toml::from_str::<BridgeConfig>("[safety]\nestop_buttons = [\"L3\"]\n")
            .unwrap_err()
            .to_string()
            .contains("L3")
    );
    assert!(toml::from_str::<BridgeConfig>("[safety]\nestop_buttons = []\n").is_err());
    assert!(
        toml::from_str::<BridgeConfig>("[dds]\ndomian_id = 3\n").is_err(),
        "unknown keys are refused"
    );
    let mut c = BridgeConfig::default();
    c.safety.command_timeout_ms = 0.0;
    assert!(c
        .validate()
        .unwrap_err()
        .to_string()
        .contains("command_timeout_ms"));
    let mut c = BridgeConfig::default();
    c.safety.damping_kd = 80.0;
    assert!(c.validate().unwrap_err().to_string().contains("damping_kd"));
    let mut c = BridgeConfig::default();
    c.safety.estop_release_buttons = c.safety.estop_buttons;
    assert!(c.validate().is_err());
    let mut c = BridgeConfig::default();
    c.bus.root = "a/b".into();
    assert!(c.validate().is_err());
}
