//! The system prompt: a template file (`prompts/system.md`) with placeholders filled from the library.
//!
//! Placeholders: `{{keyframe_library}}` (one line per keyframe with its description),
//! `{{output_schema}}` (the decision schema as JSON), `{{keyframe_names}}` (the names, comma-separated).
//! The template must contain the first two; any other `{{...}}` is an error, so a typo cannot reach the model.

use thiserror::Error;

use crate::library::KeyframeInfo;

/// The built-in template shipped with the gateway.
pub const DEFAULT_TEMPLATE: &str = include_str!("../prompts/system.md");

#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum PromptError {
    #[error("the system prompt template has no {0} placeholder")]
    MissingPlaceholder(&'static str),
    #[error("the system prompt template has an unknown placeholder {0:?}")]
    UnknownPlaceholder(String),
}

const LIBRARY: &str = "{{keyframe_library}}";
const SCHEMA: &str = "{{output_schema}}";
const NAMES: &str = "{{keyframe_names}}";

/// One line per keyframe: "- `name`: description" (line breaks in descriptions folded to spaces).
pub fn library_listing(keyframes: &[KeyframeInfo]) -> String {
    let mut out = String::new();
    for k in keyframes {
        let description: Vec<&str> = k.description.split_whitespace().collect();
        out.push_str("- `");
        out.push_str(&k.name);
        out.push('`');
        if !description.is_empty() {
            out.push_str(": ");
            out.push_str(&description.join(" "));
        }
        out.push('\n');
    }
    out.truncate(out.trim_end().len());
    out
}

/// Fills the template.
pub fn render(
    template: &str,
    keyframes: &[KeyframeInfo],
    schema: &serde_json::Value,
) -> Result<String, PromptError> {
    for (placeholder, name) in [
        (LIBRARY, "{{keyframe_library}}"),
        (SCHEMA, "{{output_schema}}"),
    ] {
        if !template.contains(placeholder) {
            return Err(PromptError::MissingPlaceholder(name));
        }
    }
    // Check before substituting, so braces inside descriptions are never mistaken for placeholders.
    let mut rest = template;
    while let Some(start) = rest.find("{{") {
        let after = &rest[start..];
        let end = after.find("}}").map(|e| e + 2).unwrap_or(after.len());
        let token = &after[..end];
        if ![LIBRARY, SCHEMA, NAMES].contains(&token) {
            return Err(PromptError::UnknownPlaceholder(
                token.chars().take(60).collect(),
            ));
        }
        rest = &after[end..];
    }
    let names: Vec<String> = keyframes.iter().map(|k| format!("`{}`", k.name)).collect();
    let schema_text = serde_json::to_string_pretty(schema).unwrap_or_else(|_| schema.to_string());
    // Single pass over the template so substituted text is never scanned again.
    let mut out = String::with_capacity(template.len() + 4096);
    let mut rest = template;
    while let Some(start) = rest.find("{{") {
        out.push_str(&rest[..start]);
        let after = &rest[start..];
        let end = after.find("}}").map(|e| e + 2).unwrap_or(after.len());
        match &after[..end] {
            LIBRARY => out.push_str(&library_listing(keyframes)),
            SCHEMA => out.push_str(&schema_text),
            _ => out.push_str(&names.join(", ")),
        }
        rest = &after[end..];
    }
    out.push_str(rest);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::library::decision_schema;

    fn lib() -> Vec<KeyframeInfo> {
        vec![
            KeyframeInfo::new("stand", "Stand upright,\n feet apart."),
            KeyframeInfo::new(
                "crouch_to_pick_box",
                "Crouch {{with}} both hands on the box.",
            ),
        ]
    }

    #[test]
    fn the_default_template_lists_every_keyframe_with_its_description_and_the_schema() {
        let names: Vec<String> = lib().iter().map(|k| k.name.clone()).collect();
        let text = render(DEFAULT_TEMPLATE, &lib(), &decision_schema(&names)).unwrap();
        assert!(text.contains("- `stand`: Stand upright, feet apart."));
        assert!(text.contains("- `crouch_to_pick_box`: Crouch {{with}} both hands on the box."));
        assert!(text.contains("\"additionalProperties\": false"));
        assert!(text.contains("`stand`, `crouch_to_pick_box`"));
        for duty in [
            "one keyframe at a time",
            "task_complete",
            "retry",
            "recovery keyframe",
            "PLANNER CONTEXT",
        ] {
            assert!(text.contains(duty), "system prompt lacks {duty:?}");
        }
        assert!(!text.contains("{{keyframe_library}}") && !text.contains("{{output_schema}}"));
    }

    #[test]
    fn a_template_without_the_library_placeholder_is_rejected() {
        let r = render("schema: {{output_schema}}", &lib(), &serde_json::json!({}));
        assert_eq!(
            r,
            Err(PromptError::MissingPlaceholder("{{keyframe_library}}"))
        );
    }

    #[test]
    fn a_misspelt_placeholder_is_rejected() {
        let r = render(
            "{{keyframe_library}} {{output_schema}} {{keyframe_name}}",
            &lib(),
            &serde_json::json!({}),
        );
        assert_eq!(
            r,
            Err(PromptError::UnknownPlaceholder("{{keyframe_name}}".into()))
        );
    }
}
