//! Fuzzing of the control configuration (TOML): never a panic; an error names the file (parse errors, with line
//! and column) or the key whose value is out of range.
//!
//! The seed is `tests/corpus/control.toml` (every key; the repository ships no other control config), mutated by
//! truncation, byte flips, insertions and splices, plus arbitrary bytes.
use std::path::{Path, PathBuf};

use kino_control::config::{ConfigError, ControlConfig};
use kino_rt::fuzz::{config, input};
use proptest::prelude::*;

const SEED: &str = "tests/corpus/control.toml";

fn seed() -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join(SEED)).unwrap()
}

/// Parses and validates like `control --config`, from a file of this name.
fn load(path: &Path, bytes: &[u8]) -> Result<(), ConfigError> {
    let text = String::from_utf8_lossy(bytes);
    ControlConfig::from_toml(&text, &path.display().to_string())?.resolve()?;
    Ok(())
}

#[test]
fn the_seed_config_loads_and_differs_from_the_defaults() {
    let text = String::from_utf8(seed()).unwrap();
    let cfg = ControlConfig::from_toml(&text, SEED).unwrap();
    assert_eq!(cfg.damping_kd, Some(3.0));
    cfg.resolve().unwrap();
}

proptest! {
    #![proptest_config(config(400))]

    #[test]
    fn a_truncated_or_corrupted_control_config_is_refused_naming_the_file_line_or_key(
        bytes in input(vec![seed()], 1024)
    ) {
        let path = PathBuf::from("configs/control_case.toml");
        if let Err(e) = load(&path, &bytes) {
            let msg = e.to_string();
            match &e {
                ConfigError::Parse { path: p, detail } => {
                    prop_assert!(msg.contains(p.as_str()) && p.contains("control_case.toml"), "{}", msg);
                    // toml's errors say where: "TOML parse error at line L, column C".
                    prop_assert!(detail.contains("line"), "{}", msg);
                }
                ConfigError::OutOfRange { key, .. } => prop_assert!(msg.contains(key), "{}", msg),
                ConfigError::UnknownJoint(j) => prop_assert!(msg.contains(j.as_str()), "{}", msg),
            }
        }
    }

    #[test]
    fn any_number_in_any_key_is_either_in_range_or_refused_naming_that_key(
        key in prop::sample::select(vec![
            "rate_hz", "standup_seconds", "state_stale_ms", "resume_window_ms", "hold_speed_rad_s",
            "max_target_rate_rad_s", "max_kp", "max_kd", "status_rate_hz", "stationary_joint_speed",
            "stationary_base_speed", "stationary_seconds", "damping_kd", "fall_tilt_deg", "fall_seconds",
        ]),
        value in prop_oneof![any::<f64>(), Just(f64::NAN), Just(f64::INFINITY), Just(-0.0), -1e3..1e4f64],
    ) {
        let text = format!("{key} = {}\n", toml_float(value));
        let cfg = ControlConfig::from_toml(&text, "c.toml").unwrap();
        match cfg.resolve() {
            Ok(r) => {
                prop_assert!(value.is_finite());
                prop_assert!(r.period_ns > 0 && r.dt.is_finite() && r.stationary_joint_speed.is_finite());
            }
            Err(ConfigError::OutOfRange { key: k, .. }) => prop_assert_eq!(k, key),
            Err(e) => prop_assert!(false, "{}", e),
        }
    }
}

fn toml_float(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        }
    } else {
        format!("{v:?}")
    }
}
