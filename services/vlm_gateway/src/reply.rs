//! Strict validation of the model's answer, whatever the server claims about its constraint.
//!
//! The answer must be exactly one JSON object with the keys `keyframe` (a library name),
//! `object_to_manipulate` and `task_complete` (booleans): no other key, no repeated key, nothing
//! before or after it but JSON whitespace.

use std::fmt;

use serde::de::{self, IgnoredAny, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The planner's validated decision.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Choice {
    /// A name from the keyframe library (checked).
    pub keyframe: String,
    /// Position of `keyframe` in the library the gateway was built with.
    pub keyframe_index: usize,
    pub object_to_manipulate: bool,
    pub task_complete: bool,
}

/// The JSON type of a value, for error messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JsonKind {
    Null,
    Bool,
    Number,
    String,
    Array,
    Object,
}

impl JsonKind {
    fn of(v: &serde_json::Value) -> JsonKind {
        match v {
            serde_json::Value::Null => JsonKind::Null,
            serde_json::Value::Bool(_) => JsonKind::Bool,
            serde_json::Value::Number(_) => JsonKind::Number,
            serde_json::Value::String(_) => JsonKind::String,
            serde_json::Value::Array(_) => JsonKind::Array,
            serde_json::Value::Object(_) => JsonKind::Object,
        }
    }
}

impl fmt::Display for JsonKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            JsonKind::Null => "null",
            JsonKind::Bool => "a boolean",
            JsonKind::Number => "a number",
            JsonKind::String => "a string",
            JsonKind::Array => "an array",
            JsonKind::Object => "an object",
        })
    }
}

/// Why an answer is not a decision.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum ReplyError {
    #[error("the answer is empty")]
    Empty,
    #[error("the answer ends inside the JSON value (truncated)")]
    Truncated,
    #[error("the answer is not JSON (line {line}, column {column})")]
    Syntax { line: usize, column: usize },
    #[error("text follows the JSON value (line {line}, column {column})")]
    TrailingText { line: usize, column: usize },
    #[error("the answer is {found}, not an object")]
    NotAnObject { found: JsonKind },
    #[error("unexpected key {0:?}")]
    UnknownKey(String),
    #[error("key {0:?} appears more than once")]
    DuplicateKey(String),
    #[error("missing key {0:?}")]
    MissingKey(&'static str),
    #[error("{key:?} must be {expected}, found {found}")]
    WrongType {
        key: &'static str,
        expected: JsonKind,
        found: JsonKind,
    },
    #[error("keyframe {0:?} is not in the library")]
    UnknownKeyframe(String),
}

/// The three keys, in schema order.
pub const KEYS: [&str; 3] = ["keyframe", "object_to_manipulate", "task_complete"];

/// Names in errors are capped: a runaway model can answer with a megabyte-long "name".
const MAX_NAME_IN_ERROR: usize = 80;

fn capped(s: &str) -> String {
    match s.char_indices().nth(MAX_NAME_IN_ERROR) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_string(),
    }
}

/// The top level of the answer: an object with its entries in order (duplicates kept), or
/// the kind of whatever else it is.
enum TopLevel {
    Object(Vec<(String, serde_json::Value)>),
    Other(JsonKind),
}

impl<'de> Deserialize<'de> for TopLevel {
    fn deserialize<D: de::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(TopVisitor)
    }
}

struct TopVisitor;

impl<'de> Visitor<'de> for TopVisitor {
    type Value = TopLevel;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, _: bool) -> Result<TopLevel, E> {
        Ok(TopLevel::Other(JsonKind::Bool))
    }
    fn visit_i64<E>(self, _: i64) -> Result<TopLevel, E> {
        Ok(TopLevel::Other(JsonKind::Number))
    }
    fn visit_u64<E>(self, _: u64) -> Result<TopLevel, E> {
        Ok(TopLevel::Other(JsonKind::Number))
    }
    fn visit_f64<E>(self, _: f64) -> Result<TopLevel, E> {
        Ok(TopLevel::Other(JsonKind::Number))
    }
    fn visit_str<E>(self, _: &str) -> Result<TopLevel, E> {
        Ok(TopLevel::Other(JsonKind::String))
    }
    fn visit_unit<E>(self) -> Result<TopLevel, E> {
        Ok(TopLevel::Other(JsonKind::Null))
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<TopLevel, A::Error> {
        while seq.next_element::<IgnoredAny>()?.is_some() {}
        Ok(TopLevel::Other(JsonKind::Array))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<TopLevel, A::Error> {
        let mut entries = Vec::with_capacity(3);
        while let Some((k, v)) = map.next_entry::<String, serde_json::Value>()? {
            entries.push((k, v));
        }
        Ok(TopLevel::Object(entries))
    }
}

fn syntax(e: &serde_json::Error) -> ReplyError {
    match e.classify() {
        serde_json::error::Category::Eof => ReplyError::Truncated,
        _ => ReplyError::Syntax {
            line: e.line(),
            column: e.column(),
        },
    }
}

/// Validates one answer against the library `names`; the only way a [`Choice`] is made from text.
pub fn validate_reply(text: &str, names: &[String]) -> Result<Choice, ReplyError> {
    if text.trim().is_empty() {
        return Err(ReplyError::Empty);
    }
    let mut de = serde_json::Deserializer::from_str(text);
    let top = TopLevel::deserialize(&mut de).map_err(|e| syntax(&e))?;
    // `end` accepts trailing JSON whitespace only.
    de.end().map_err(|e| ReplyError::TrailingText {
        line: e.line(),
        column: e.column(),
    })?;
    let entries = match top {
        TopLevel::Object(entries) => entries,
        TopLevel::Other(found) => return Err(ReplyError::NotAnObject { found }),
    };
    let mut slots: [Option<&serde_json::Value>; 3] = [None; 3];
    for (key, value) in &entries {
        let Some(i) = KEYS.iter().position(|k| k == key) else {
            return Err(ReplyError::UnknownKey(capped(key)));
        };
        if slots[i].replace(value).is_some() {
            return Err(ReplyError::DuplicateKey(key.clone()));
        }
    }
    let [Some(kf), Some(obj), Some(done)] = slots else {
        let missing = KEYS
            .iter()
            .zip(slots)
            .find(|(_, s)| s.is_none())
            .map(|(k, _)| *k)
            .unwrap_or(KEYS[0]);
        return Err(ReplyError::MissingKey(missing));
    };
    let serde_json::Value::String(keyframe) = kf else {
        return Err(ReplyError::WrongType {
            key: KEYS[0],
            expected: JsonKind::String,
            found: JsonKind::of(kf),
        });
    };
    let flag = |key: &'static str, v: &serde_json::Value| match v {
        serde_json::Value::Bool(b) => Ok(*b),
        other => Err(ReplyError::WrongType {
            key,
            expected: JsonKind::Bool,
            found: JsonKind::of(other),
        }),
    };
    let object_to_manipulate = flag(KEYS[1], obj)?;
    let task_complete = flag(KEYS[2], done)?;
    let keyframe_index = names
        .iter()
        .position(|n| n == keyframe)
        .ok_or_else(|| ReplyError::UnknownKeyframe(capped(keyframe)))?;
    Ok(Choice {
        keyframe: keyframe.clone(),
        keyframe_index,
        object_to_manipulate,
        task_complete,
    })
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    fn names() -> Vec<String> {
        ["stand", "walk_to_box", "crouch_to_pick_box", "place_box"]
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    fn ok(text: &str) -> Choice {
        validate_reply(text, &names()).unwrap_or_else(|e| panic!("{text:?} rejected: {e}"))
    }

    fn err(text: &str) -> ReplyError {
        match validate_reply(text, &names()) {
            Ok(c) => panic!("{text:?} accepted as {c:?}"),
            Err(e) => e,
        }
    }

    #[test]
    fn a_valid_answer_becomes_a_choice_with_its_library_index() {
        let c = ok(
            r#"{"keyframe":"crouch_to_pick_box","object_to_manipulate":true,"task_complete":false}"#,
        );
        assert_eq!(
            c,
            Choice {
                keyframe: "crouch_to_pick_box".into(),
                keyframe_index: 2,
                object_to_manipulate: true,
                task_complete: false
            }
        );
    }

    #[test]
    fn key_order_and_surrounding_whitespace_do_not_matter() {
        let c = ok(" \n\t{ \"task_complete\" : true ,\n \"keyframe\":\"stand\", \"object_to_manipulate\": false }\r\n ");
        assert_eq!(
            (c.keyframe.as_str(), c.keyframe_index, c.task_complete),
            ("stand", 0, true)
        );
    }

    #[test]
    fn empty_and_whitespace_only_answers_are_empty() {
        assert_eq!(err(""), ReplyError::Empty);
        assert_eq!(err("  \n\t "), ReplyError::Empty);
    }

    #[test]
    fn a_name_outside_the_library_is_rejected() {
        assert_eq!(
            err(r#"{"keyframe":"fly","object_to_manipulate":false,"task_complete":false}"#),
            ReplyError::UnknownKeyframe("fly".into())
        );
        // Case and whitespace are significant: the enum is exact.
        assert_eq!(
            err(r#"{"keyframe":"Stand","object_to_manipulate":false,"task_complete":false}"#),
            ReplyError::UnknownKeyframe("Stand".into())
        );
        assert_eq!(
            err(r#"{"keyframe":"stand ","object_to_manipulate":false,"task_complete":false}"#),
            ReplyError::UnknownKeyframe("stand ".into())
        );
    }

    #[test]
    fn an_unknown_keyframe_name_is_capped_in_the_error() {
        let long = "x".repeat(10_000);
        let text = format!(
            r#"{{"keyframe":"{long}","object_to_manipulate":false,"task_complete":false}}"#
        );
        match err(&text) {
            ReplyError::UnknownKeyframe(n) => assert!(n.chars().count() <= MAX_NAME_IN_ERROR + 1),
            e => panic!("{e:?}"),
        }
    }

    #[test]
    fn extra_keys_are_rejected_even_when_the_rest_is_valid() {
        assert_eq!(
            err(
                r#"{"keyframe":"stand","object_to_manipulate":false,"task_complete":false,"reason":"x"}"#
            ),
            ReplyError::UnknownKey("reason".into())
        );
        assert_eq!(
            err(
                r#"{"thinking":"...","keyframe":"stand","object_to_manipulate":false,"task_complete":false}"#
            ),
            ReplyError::UnknownKey("thinking".into())
        );
    }

    #[test]
    fn a_repeated_key_is_rejected_instead_of_taking_the_last() {
        assert_eq!(
            err(
                r#"{"keyframe":"stand","keyframe":"fly","object_to_manipulate":false,"task_complete":false}"#
            ),
            ReplyError::DuplicateKey("keyframe".into())
        );
    }

    #[test]
    fn each_missing_key_is_named() {
        assert_eq!(
            err(r#"{"object_to_manipulate":false,"task_complete":false}"#),
            ReplyError::MissingKey("keyframe")
        );
        assert_eq!(
            err(r#"{"keyframe":"stand","task_complete":false}"#),
            ReplyError::MissingKey("object_to_manipulate")
        );
        assert_eq!(
            err(r#"{"keyframe":"stand","object_to_manipulate":true}"#),
            ReplyError::MissingKey("task_complete")
        );
        assert_eq!(err("{}"), ReplyError::MissingKey("keyframe"));
    }

    #[test]
    fn wrong_value_types_are_rejected() {
        assert_eq!(
            err(r#"{"keyframe":3,"object_to_manipulate":false,"task_complete":false}"#),
            ReplyError::WrongType {
                key: "keyframe",
                expected: JsonKind::String,
                found: JsonKind::Number
            }
        );
        assert_eq!(
            err(r#"{"keyframe":["stand"],"object_to_manipulate":false,"task_complete":false}"#),
            ReplyError::WrongType {
                key: "keyframe",
                expected: JsonKind::String,
                found: JsonKind::Array
            }
        );
        // Stringly booleans and 0/1 are not booleans.
        assert_eq!(
            err(r#"{"keyframe":"stand","object_to_manipulate":"true","task_complete":false}"#),
            ReplyError::WrongType {
                key: "object_to_manipulate",
                expected: JsonKind::Bool,
                found: JsonKind::String
            }
        );
        assert_eq!(
            err(r#"{"keyframe":"stand","object_to_manipulate":false,"task_complete":1}"#),
            ReplyError::WrongType {
                key: "task_complete",
                expected: JsonKind::Bool,
                found: JsonKind::Number
            }
        );
        assert_eq!(
            err(r#"{"keyframe":"stand","object_to_manipulate":null,"task_complete":false}"#),
            ReplyError::WrongType {
                key: "object_to_manipulate",
                expected: JsonKind::Bool,
                found: JsonKind::Null
            }
        );
    }

    #[test]
    fn text_after_the_object_is_rejected() {
        let e = err(
            r#"{"keyframe":"stand","object_to_manipulate":false,"task_complete":false} I chose stand."#,
        );
        assert!(
            matches!(e, ReplyError::TrailingText { line: 1, .. }),
            "{e:?}"
        );
        let e = err(r#"{"keyframe":"stand","object_to_manipulate":false,"task_complete":false}{}"#);
        assert!(matches!(e, ReplyError::TrailingText { .. }), "{e:?}");
    }

    #[test]
    fn text_before_the_object_or_a_fenced_block_is_not_json() {
        assert!(matches!(
            err(r#"Sure! {"keyframe":"stand","object_to_manipulate":false,"task_complete":false}"#),
            ReplyError::Syntax { .. }
        ));
        assert!(matches!(
            err("```json\n{\"keyframe\":\"stand\",\"object_to_manipulate\":false,\"task_complete\":false}\n```"),
            ReplyError::Syntax { .. }
        ));
        assert!(matches!(
            err("<think>hmm</think>{\"keyframe\":\"stand\",\"object_to_manipulate\":false,\"task_complete\":false}"),
            ReplyError::Syntax { .. }
        ));
        assert!(matches!(
            err("{'keyframe': 'stand'}"),
            ReplyError::Syntax { .. }
        ));
    }

    #[test]
    fn a_cut_off_answer_is_truncated() {
        let full =
            r#"{"keyframe":"walk_to_box","object_to_manipulate":false,"task_complete":false}"#;
        for cut in 1..full.len() {
            let e = err(&full[..cut]);
            assert_eq!(e, ReplyError::Truncated, "cut at {cut}: {:?}", &full[..cut]);
        }
    }

    #[test]
    fn non_object_values_report_their_kind() {
        assert_eq!(
            err("\"stand\""),
            ReplyError::NotAnObject {
                found: JsonKind::String
            }
        );
        assert_eq!(
            err("[1,2,{}]"),
            ReplyError::NotAnObject {
                found: JsonKind::Array
            }
        );
        assert_eq!(
            err("null"),
            ReplyError::NotAnObject {
                found: JsonKind::Null
            }
        );
        assert_eq!(
            err("true"),
            ReplyError::NotAnObject {
                found: JsonKind::Bool
            }
        );
        assert_eq!(
            err("-1.5e3"),
            ReplyError::NotAnObject {
                found: JsonKind::Number
            }
        );
    }

    #[test]
    fn a_nested_object_as_keyframe_is_a_type_error() {
        assert_eq!(
            err(
                r#"{"keyframe":{"name":"stand"},"object_to_manipulate":false,"task_complete":false}"#
            ),
            ReplyError::WrongType {
                key: "keyframe",
                expected: JsonKind::String,
                found: JsonKind::Object
            }
        );
    }

    #[test]
    fn escaped_names_are_compared_after_unescaping() {
        let c =
            ok(r#"{"keyframe":"st\u0061nd","object_to_manipulate":false,"task_complete":false}"#);
        assert_eq!(c.keyframe, "stand");
    }

    #[test]
    fn an_empty_library_accepts_nothing() {
        let r = validate_reply(
            r#"{"keyframe":"stand","object_to_manipulate":false,"task_complete":false}"#,
            &[],
        );
        assert_eq!(r, Err(ReplyError::UnknownKeyframe("stand".into())));
    }

    proptest! {
        #[test]
        fn every_library_name_and_flag_combination_round_trips(i in 0usize..4, o: bool, t: bool) {
            let n = names();
            let text = serde_json::json!({"keyframe": n[i], "object_to_manipulate": o, "task_complete": t}).to_string();
            let c = validate_reply(&text, &n).unwrap();
            prop_assert_eq!(c, Choice { keyframe: n[i].clone(), keyframe_index: i, object_to_manipulate: o, task_complete: t });
        }

        #[test]
        fn arbitrary_text_never_panics_and_only_valid_decisions_pass(text in ".{0,200}") {
            if let Ok(c) = validate_reply(&text, &names()) {
                prop_assert!(names().contains(&c.keyframe));
            }
        }

        #[test]
        fn arbitrary_names_outside_the_library_are_rejected(name in "[a-z_]{1,24}") {
            prop_assume!(!names().contains(&name));
            let text = serde_json::json!({"keyframe": name, "object_to_manipulate": true, "task_complete": false}).to_string();
            prop_assert_eq!(validate_reply(&text, &names()), Err(ReplyError::UnknownKeyframe(name)));
        }
    }
}
