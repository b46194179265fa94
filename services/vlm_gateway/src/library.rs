//! The keyframe library as the gateway sees it (names + descriptions), and the decision schema
//! built from it. The gateway takes names and descriptions only, so it does not link the library crate.

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use crate::config::ConfigError;

/// One library entry: the enum value the model must answer with and what it means.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyframeInfo {
    pub name: String,
    pub description: String,
}

impl KeyframeInfo {
    pub fn new(name: impl Into<String>, description: impl Into<String>) -> Self {
        KeyframeInfo {
            name: name.into(),
            description: description.into(),
        }
    }
}

/// Checks that the library can be an enum: not empty, no empty or repeated names.
pub fn check_library(keyframes: &[KeyframeInfo]) -> Result<(), ConfigError> {
    if keyframes.is_empty() {
        return Err(ConfigError::EmptyLibrary);
    }
    for (i, k) in keyframes.iter().enumerate() {
        if k.name.is_empty() {
            return Err(ConfigError::EmptyKeyframeName { index: i });
        }
        if keyframes[..i].iter().any(|p| p.name == k.name) {
            return Err(ConfigError::DuplicateKeyframe(k.name.clone()));
        }
    }
    Ok(())
}

/// The decision schema: plain keywords only (`type`, `properties`, `required`, string `enum`,
/// `additionalProperties: false`), the subset every server's grammar compiler accepts.
pub fn decision_schema(names: &[String]) -> Value {
    json!({
        "type": "object",
        "properties": {
            "keyframe": {"type": "string", "enum": names},
            "object_to_manipulate": {"type": "boolean"},
            "task_complete": {"type": "boolean"}
        },
        "required": ["keyframe", "object_to_manipulate", "task_complete"],
        "additionalProperties": false
    })
}

/// The schema's `name` in OpenAI's `json_schema` wrapper.
pub const SCHEMA_NAME: &str = "keyframe_choice";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schema_lists_the_names_as_a_closed_string_enum() {
        let names = vec!["a".to_string(), "b".to_string()];
        let s = decision_schema(&names);
        assert_eq!(s["properties"]["keyframe"]["enum"], json!(["a", "b"]));
        assert_eq!(s["additionalProperties"], json!(false));
        assert_eq!(s["required"].as_array().unwrap().len(), 3);
        assert_eq!(s["properties"].as_object().unwrap().len(), 3);
    }

    #[test]
    fn libraries_that_cannot_be_an_enum_are_rejected() {
        assert_eq!(check_library(&[]), Err(ConfigError::EmptyLibrary));
        assert_eq!(
            check_library(&[KeyframeInfo::new("a", ""), KeyframeInfo::new("", "x")]),
            Err(ConfigError::EmptyKeyframeName { index: 1 })
        );
        assert_eq!(
            check_library(&[
                KeyframeInfo::new("a", "1"),
                KeyframeInfo::new("b", ""),
                KeyframeInfo::new("a", "2")
            ]),
            Err(ConfigError::DuplicateKeyframe("a".into()))
        );
        assert_eq!(check_library(&[KeyframeInfo::new("a", "")]), Ok(()));
    }
}
