//! Fuzzing of what a VLM server sends back: the HTTP reply envelopes (Ollama `/api/chat`, OpenAI-compatible chat
//! completions) and the answer inside them. `src/reply.rs` already checks arbitrary short text and every valid
//! name; here the seeds are real replies kept in `tests/corpus/`, mutated (truncation, byte flips, insertions,
//! splices) or replaced by arbitrary bytes, and the whole path body → envelope → answer is run. The rule: never a
//! panic; an error says what (the envelope's JSON error with line and column, the answer's key or position).
use std::path::Path;

use kino_rt::fuzz::{config, input};
use kino_vlm_gateway::wire::{parse_ollama_preload, parse_ollama_reply, parse_openai_reply};
use kino_vlm_gateway::{validate_reply, EnvelopeError, ReplyError};
use proptest::prelude::*;

fn read(name: &str) -> Vec<u8> {
    std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/corpus")
            .join(name),
    )
    .unwrap()
}

fn names() -> Vec<String> {
    kino_keyframes::library::Library::embedded_g1()
        .names()
        .map(str::to_string)
        .collect()
}

/// The answer error locates or names what is wrong.
fn check_reply_error(e: &ReplyError) {
    let msg = e.to_string();
    match e {
        ReplyError::Syntax { line, column } | ReplyError::TrailingText { line, column } => {
            assert!(
                *line >= 1 && msg.contains(&format!("line {line}, column {column}")),
                "{msg}"
            )
        }
        ReplyError::UnknownKey(k)
        | ReplyError::DuplicateKey(k)
        | ReplyError::UnknownKeyframe(k) => {
            // Names are capped at 80 characters in errors (a runaway model can answer with megabytes).
            assert!(k.chars().count() <= 81, "{msg}");
        }
        ReplyError::MissingKey(k) | ReplyError::WrongType { key: k, .. } => {
            assert!(msg.contains(k), "{msg}")
        }
        _ => assert!(!msg.is_empty()),
    }
}

fn check_envelope(
    r: Result<kino_vlm_gateway::wire::ServerAnswer, EnvelopeError>,
    names: &[String],
) {
    match r {
        Ok(a) => {
            if let Err(e) = validate_reply(&a.content, names) {
                check_reply_error(&e);
            }
        }
        Err(EnvelopeError::NotJson(detail)) => assert!(detail.contains("line"), "{detail}"),
        Err(e) => assert!(!e.to_string().is_empty()),
    }
}

#[test]
fn the_seed_replies_are_valid_decisions() {
    let n = names();
    for r in [
        parse_ollama_reply(&read("ollama_chat_reply.json")),
        parse_openai_reply(&read("openai_chat_reply.json")),
    ] {
        validate_reply(&r.unwrap().content, &n).unwrap();
    }
    let answer = String::from_utf8(read("reply_pick.json")).unwrap();
    assert_eq!(
        validate_reply(&answer, &n).unwrap().keyframe,
        "crouch_to_pick_box"
    );
}

proptest! {
    #![proptest_config(config(500))]

    #[test]
    fn a_truncated_or_corrupted_server_reply_is_refused_with_the_envelope_or_answer_error_named(
        body in input(vec![read("ollama_chat_reply.json"), read("openai_chat_reply.json")], 1024)
    ) {
        let n = names();
        check_envelope(parse_ollama_reply(&body), &n);
        check_envelope(parse_openai_reply(&body), &n);
        let _ = parse_ollama_preload(&body);
    }

    #[test]
    fn a_truncated_or_corrupted_answer_is_refused_with_its_position_or_key_named(
        bytes in input(vec![read("reply_pick.json")], 256)
    ) {
        let n = names();
        let text = String::from_utf8_lossy(&bytes);
        match validate_reply(&text, &n) {
            Ok(c) => prop_assert_eq!(&n[c.keyframe_index], &c.keyframe),
            Err(e) => check_reply_error(&e),
        }
    }
}

#[test]
fn huge_or_negative_server_timings_are_dropped_instead_of_panicking() {
    for timings in [
        r#"{"prompt_ms":1e300,"predicted_ms":1.0}"#,
        r#"{"prompt_ms":1.7e22,"predicted_ms":1.7e22}"#,
        r#"{"prompt_ms":-5.0,"predicted_ms":1e308}"#,
    ] {
        let body = format!(
            r#"{{"choices":[{{"message":{{"content":"{{}}"}},"finish_reason":"stop"}}],"timings":{timings}}}"#
        );
        let a = parse_openai_reply(body.as_bytes()).unwrap();
        assert_eq!(a.content, "{}");
    }
}

#[test]
fn deeply_nested_answers_are_refused_without_exhausting_the_stack() {
    let n = names();
    for depth in [1_000, 100_000] {
        let text = format!("{}{}", "[".repeat(depth), "]".repeat(depth));
        assert!(validate_reply(&text, &n).is_err());
        let body = format!(
            r#"{{"message":{{"content":"x"}},"done":true,"error":{}}}"#,
            text
        );
        assert!(parse_ollama_reply(body.as_bytes()).is_err());
    }
}
