//! The two wire protocols: request bodies and reply envelopes.
//!
//! Ollama `POST /api/chat` (ollama/ollama docs/api.md): `stream: false`, `format` = the schema
//! object, images as raw base64 in `messages[].images`, `think`, `keep_alive`, `options`; the
//! reply's `message.content` is the answer as a JSON *string*, timing fields are nanoseconds.
//! OpenAI-compatible `POST /v1/chat/completions`: `response_format: {type: "json_schema",
//! json_schema: {name, schema, strict: true}}` (nested: llama.cpp ignores the flat form), images as
//! `image_url` parts with a `data:` URI; the answer is `choices[0].message.content`.

use std::time::Duration;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use thiserror::Error;

use crate::config::{GenerationOptions, OpenAiExtras};
use crate::library::SCHEMA_NAME;

/// Timing and token counts reported by the server (absent fields stay `None`; JSON in µs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ServerTiming {
    #[serde(with = "opt_us", rename = "total_us")]
    pub total: Option<Duration>,
    #[serde(with = "opt_us", rename = "load_us")]
    pub load: Option<Duration>,
    #[serde(with = "opt_us", rename = "prompt_eval_us")]
    pub prompt_eval: Option<Duration>,
    #[serde(with = "opt_us", rename = "eval_us")]
    pub eval: Option<Duration>,
    pub prompt_tokens: Option<u64>,
    pub eval_tokens: Option<u64>,
}

/// Durations as microseconds (f64) in logs and recordings.
pub(crate) mod us {
    use std::time::Duration;

    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(d.as_secs_f64() * 1e6)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
        Duration::try_from_secs_f64(f64::deserialize(d)? / 1e6).map_err(serde::de::Error::custom)
    }
}

pub(crate) mod opt_us {
    use std::time::Duration;

    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(d: &Option<Duration>, s: S) -> Result<S::Ok, S::Error> {
        match d {
            Some(d) => s.serialize_some(&(d.as_secs_f64() * 1e6)),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Duration>, D::Error> {
        Option::<f64>::deserialize(d)?
            .map(|us| Duration::try_from_secs_f64(us / 1e6).map_err(serde::de::Error::custom))
            .transpose()
    }
}

/// The reply envelope is wrong or says there is no usable answer.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum EnvelopeError {
    #[error("the reply body is not the server's JSON reply object: {0}")]
    NotJson(String),
    #[error("the server reported an error with status 200: {0}")]
    ServerError(String),
    #[error("the reply has no assistant message content")]
    MissingContent,
    #[error("the reply is not final (done: false)")]
    NotDone,
    #[error("generation stopped at the token limit (done/finish reason \"length\")")]
    TokenLimit,
    #[error("unexpected done/finish reason {0:?}")]
    UnexpectedStop(String),
}

/// The assistant's answer text and the server's timing.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServerAnswer {
    pub content: String,
    pub timing: ServerTiming,
}

/// Stands for the image while the body is serialised. Its control characters come out escaped
/// (`\u0001`), so [`splice_image`] finds exactly one occurrence unless some other text produced
/// the same bytes, in which case it declines.
pub const IMAGE_MARKER: &str = "\u{1}kino-image\u{1}";
const IMAGE_MARKER_JSON: &[u8] = b"\\u0001kino-image\\u0001";

/// Replaces the single serialised [`IMAGE_MARKER`] in `body` by `base64` (standard alphabet,
/// which JSON strings carry verbatim). `None` when the marker is absent or not unique.
pub fn splice_image(body: &[u8], base64: &str) -> Option<Vec<u8>> {
    let find = |from: usize| {
        body.get(from..)?
            .windows(IMAGE_MARKER_JSON.len())
            .position(|w| w == IMAGE_MARKER_JSON)
            .map(|i| i + from)
    };
    let at = find(0)?;
    if find(at + 1).is_some() {
        return None;
    }
    let mut out = Vec::with_capacity(body.len() + base64.len());
    out.extend_from_slice(&body[..at]);
    out.extend_from_slice(base64.as_bytes());
    out.extend_from_slice(&body[at + IMAGE_MARKER_JSON.len()..]);
    Some(out)
}

// ---------------------------------------------------------------- Ollama

#[derive(Serialize)]
struct OllamaRequest<'a> {
    model: &'a str,
    messages: [OllamaMessage<'a>; 2],
    stream: bool,
    format: &'a Value,
    #[serde(skip_serializing_if = "Option::is_none")]
    think: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    keep_alive: Option<i64>,
    options: OllamaOptions,
}

#[derive(Serialize)]
struct OllamaMessage<'a> {
    role: &'static str,
    content: &'a str,
    // Omitted on text-only requests: empty arrays confused some backends.
    #[serde(skip_serializing_if = "Option::is_none")]
    images: Option<[&'a str; 1]>,
}

#[derive(Serialize)]
struct OllamaOptions {
    temperature: f32,
    #[serde(skip_serializing_if = "Option::is_none")]
    seed: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    num_ctx: Option<u32>,
    num_predict: u32,
}

/// The `/api/chat` body.
pub fn ollama_body(
    model: &str,
    system: &str,
    user: &str,
    image_base64: Option<&str>,
    schema: &Value,
    opts: &GenerationOptions,
) -> Vec<u8> {
    let req = OllamaRequest {
        model,
        messages: [
            OllamaMessage {
                role: "system",
                content: system,
                images: None,
            },
            OllamaMessage {
                role: "user",
                content: user,
                images: image_base64.map(|b| [b]),
            },
        ],
        stream: false,
        format: schema,
        think: opts.think,
        keep_alive: opts.keep_alive_s,
        options: OllamaOptions {
            temperature: opts.temperature,
            seed: opts.seed,
            num_ctx: opts.num_ctx,
            num_predict: opts.max_tokens,
        },
    };
    // Serialising borrowed strings, numbers and a Value into a Vec cannot fail.
    serde_json::to_vec(&req).expect("serialising the Ollama request")
}

/// The `/api/chat` body that loads the model without generating (`done_reason: "load"`).
pub fn ollama_preload_body(model: &str, keep_alive_s: Option<i64>) -> Vec<u8> {
    let mut v = serde_json::json!({"model": model, "messages": []});
    if let Some(k) = keep_alive_s {
        v["keep_alive"] = k.into();
    }
    serde_json::to_vec(&v).expect("serialising the preload request")
}

#[derive(Deserialize)]
struct OllamaReply {
    message: Option<OllamaReplyMessage>,
    done: Option<bool>,
    done_reason: Option<String>,
    error: Option<String>,
    total_duration: Option<u64>,
    load_duration: Option<u64>,
    prompt_eval_count: Option<u64>,
    prompt_eval_duration: Option<u64>,
    eval_count: Option<u64>,
    eval_duration: Option<u64>,
}

#[derive(Deserialize)]
struct OllamaReplyMessage {
    content: Option<String>,
}

/// Reads an Ollama `/api/chat` reply (status 200).
pub fn parse_ollama_reply(body: &[u8]) -> Result<ServerAnswer, EnvelopeError> {
    let r: OllamaReply =
        serde_json::from_slice(body).map_err(|e| EnvelopeError::NotJson(e.to_string()))?;
    if let Some(e) = r.error {
        return Err(EnvelopeError::ServerError(e));
    }
    if r.done != Some(true) {
        return Err(EnvelopeError::NotDone);
    }
    match r.done_reason.as_deref() {
        None | Some("stop") => {}
        Some("length") => return Err(EnvelopeError::TokenLimit),
        Some(other) => return Err(EnvelopeError::UnexpectedStop(other.to_string())),
    }
    let content = r
        .message
        .and_then(|m| m.content)
        .ok_or(EnvelopeError::MissingContent)?;
    let ns = |v: Option<u64>| v.map(Duration::from_nanos);
    Ok(ServerAnswer {
        content,
        timing: ServerTiming {
            total: ns(r.total_duration),
            load: ns(r.load_duration),
            prompt_eval: ns(r.prompt_eval_duration),
            eval: ns(r.eval_duration),
            prompt_tokens: r.prompt_eval_count,
            eval_tokens: r.eval_count,
        },
    })
}

/// Reads an Ollama preload reply.
pub fn parse_ollama_preload(body: &[u8]) -> Result<(), EnvelopeError> {
    let r: OllamaReply =
        serde_json::from_slice(body).map_err(|e| EnvelopeError::NotJson(e.to_string()))?;
    if let Some(e) = r.error {
        return Err(EnvelopeError::ServerError(e));
    }
    match (r.done, r.done_reason.as_deref()) {
        (Some(true), Some("load")) => Ok(()),
        (Some(true), other) => Err(EnvelopeError::UnexpectedStop(
            other.unwrap_or("none").to_string(),
        )),
        _ => Err(EnvelopeError::NotDone),
    }
}

// ---------------------------------------------------------------- OpenAI-compatible

#[derive(Serialize)]
struct OpenAiRequest<'a> {
    model: &'a str,
    messages: [OpenAiMessage<'a>; 2],
    stream: bool,
    temperature: f32,
    #[serde(skip_serializing_if = "Option::is_none")]
    seed: Option<u64>,
    max_tokens: u32,
    #[serde(skip_serializing_if = "Option::is_none")]
    response_format: Option<ResponseFormat<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    structured_outputs: Option<StructuredOutputs<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    chat_template_kwargs: Option<TemplateKwargs>,
    #[serde(skip_serializing_if = "Option::is_none")]
    reasoning_effort: Option<&'static str>,
}

#[derive(Serialize)]
struct OpenAiMessage<'a> {
    role: &'static str,
    content: OpenAiContent<'a>,
}

#[derive(Serialize)]
#[serde(untagged)]
enum OpenAiContent<'a> {
    Text(&'a str),
    Parts(Vec<Part<'a>>),
}

#[derive(Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum Part<'a> {
    Text { text: &'a str },
    ImageUrl { image_url: ImageUrl<'a> },
}

#[derive(Serialize)]
struct ImageUrl<'a> {
    url: &'a str,
}

#[derive(Serialize)]
struct ResponseFormat<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    json_schema: JsonSchemaSpec<'a>,
}

#[derive(Serialize)]
struct JsonSchemaSpec<'a> {
    name: &'static str,
    schema: &'a Value,
    strict: bool,
}

#[derive(Serialize)]
struct StructuredOutputs<'a> {
    json: &'a Value,
}

#[derive(Serialize)]
struct TemplateKwargs {
    enable_thinking: bool,
}

/// `data:image/png;base64,…` for an already base64-encoded PNG.
pub fn png_data_uri(png_base64: &str) -> String {
    const PREFIX: &str = "data:image/png;base64,";
    let mut s = String::with_capacity(PREFIX.len() + png_base64.len());
    s.push_str(PREFIX);
    s.push_str(png_base64);
    s
}

/// The `/v1/chat/completions` body. `image_data_uri` is a full `data:` URI.
pub fn openai_body(
    model: &str,
    system: &str,
    user: &str,
    image_data_uri: Option<&str>,
    schema: &Value,
    opts: &GenerationOptions,
    extras: &OpenAiExtras,
) -> Vec<u8> {
    let user_content = match image_data_uri {
        Some(url) => OpenAiContent::Parts(vec![
            Part::Text { text: user },
            Part::ImageUrl {
                image_url: ImageUrl { url },
            },
        ]),
        None => OpenAiContent::Text(user),
    };
    let (response_format, structured_outputs) = if extras.vllm_structured_outputs {
        (None, Some(StructuredOutputs { json: schema }))
    } else {
        (
            Some(ResponseFormat {
                kind: "json_schema",
                json_schema: JsonSchemaSpec {
                    name: SCHEMA_NAME,
                    schema,
                    strict: true,
                },
            }),
            None,
        )
    };
    let req = OpenAiRequest {
        model,
        messages: [
            OpenAiMessage {
                role: "system",
                content: OpenAiContent::Text(system),
            },
            OpenAiMessage {
                role: "user",
                content: user_content,
            },
        ],
        stream: false,
        temperature: opts.temperature,
        seed: opts.seed,
        max_tokens: opts.max_tokens,
        response_format,
        structured_outputs,
        chat_template_kwargs: extras
            .disable_thinking_template_kwarg
            .then_some(TemplateKwargs {
                enable_thinking: false,
            }),
        reasoning_effort: extras.reasoning_effort_none.then_some("none"),
    };
    serde_json::to_vec(&req).expect("serialising the OpenAI request")
}

#[derive(Deserialize)]
struct OpenAiReply {
    choices: Option<Vec<OpenAiChoice>>,
    usage: Option<Usage>,
    timings: Option<LlamaCppTimings>,
    error: Option<Value>,
}

#[derive(Deserialize)]
struct OpenAiChoice {
    message: Option<OpenAiReplyMessage>,
    finish_reason: Option<String>,
}

#[derive(Deserialize)]
struct OpenAiReplyMessage {
    content: Option<String>,
}

#[derive(Deserialize)]
struct Usage {
    prompt_tokens: Option<u64>,
    completion_tokens: Option<u64>,
}

/// llama.cpp's extra `timings` object (milliseconds).
#[derive(Deserialize)]
struct LlamaCppTimings {
    prompt_ms: Option<f64>,
    predicted_ms: Option<f64>,
}

fn ms(v: Option<f64>) -> Option<Duration> {
    // `try_`: a finite but huge value (1e300 ms) does not fit a Duration, and `from_secs_f64` panics on it.
    v.and_then(|x| Duration::try_from_secs_f64(x / 1000.0).ok())
}

/// The message of an error body (`{error: "..."}` or `{error: {message: "..."}}`), for status errors.
pub fn error_message(body: &[u8]) -> String {
    let text = match serde_json::from_slice::<Value>(body) {
        Ok(v) => error_value_message(&v["error"])
            .unwrap_or_else(|| String::from_utf8_lossy(body).into_owned()),
        Err(_) => String::from_utf8_lossy(body).into_owned(),
    };
    text.chars().take(300).collect()
}

fn error_value_message(e: &Value) -> Option<String> {
    match e {
        Value::String(s) => Some(s.clone()),
        Value::Object(o) => Some(
            o.get("message")
                .and_then(Value::as_str)
                .unwrap_or("unspecified")
                .to_string(),
        ),
        _ => None,
    }
}

/// Reads an OpenAI-compatible chat completion (status 200).
pub fn parse_openai_reply(body: &[u8]) -> Result<ServerAnswer, EnvelopeError> {
    let r: OpenAiReply =
        serde_json::from_slice(body).map_err(|e| EnvelopeError::NotJson(e.to_string()))?;
    if let Some(e) = r.error {
        let message = error_value_message(&e).unwrap_or_else(|| e.to_string());
        return Err(EnvelopeError::ServerError(
            message.chars().take(300).collect(),
        ));
    }
    let choice = r
        .choices
        .and_then(|c| c.into_iter().next())
        .ok_or(EnvelopeError::MissingContent)?;
    match choice.finish_reason.as_deref() {
        None | Some("stop") => {}
        Some("length") => return Err(EnvelopeError::TokenLimit),
        Some(other) => return Err(EnvelopeError::UnexpectedStop(other.to_string())),
    }
    // The answer must be in `content`: JSON that lands in `reasoning(_content)` is not accepted.
    let content = choice
        .message
        .and_then(|m| m.content)
        .ok_or(EnvelopeError::MissingContent)?;
    let (prompt_tokens, eval_tokens) = r
        .usage
        .map(|u| (u.prompt_tokens, u.completion_tokens))
        .unwrap_or((None, None));
    let (prompt_eval, eval) = r
        .timings
        .map(|t| (ms(t.prompt_ms), ms(t.predicted_ms)))
        .unwrap_or((None, None));
    let total = match (prompt_eval, eval) {
        // Checked: two huge timings must not overflow (Duration's `+` panics).
        (Some(p), Some(e)) => p.checked_add(e),
        _ => None,
    };
    Ok(ServerAnswer {
        content,
        timing: ServerTiming {
            total,
            load: None,
            prompt_eval,
            eval,
            prompt_tokens,
            eval_tokens,
        },
    })
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    fn schema() -> Value {
        crate::library::decision_schema(&["a".to_string()])
    }

    #[test]
    fn timings_are_written_in_microseconds_and_read_back() {
        let t = ServerTiming {
            total: Some(Duration::from_micros(1500)),
            eval_tokens: Some(3),
            ..Default::default()
        };
        let v = serde_json::to_value(t).unwrap();
        assert_eq!(v["total_us"], 1500.0);
        assert_eq!(v["load_us"], Value::Null);
        assert_eq!(serde_json::from_value::<ServerTiming>(v).unwrap(), t);
    }

    #[test]
    fn splicing_the_image_gives_the_same_bytes_as_serialising_it() {
        let b64 = "iVBORw0KGgo+/AAAA==";
        let opts = GenerationOptions::default();
        let direct = ollama_body("m", "sys", "usr", Some(b64), &schema(), &opts);
        let skeleton = ollama_body("m", "sys", "usr", Some(IMAGE_MARKER), &schema(), &opts);
        assert_eq!(splice_image(&skeleton, b64).unwrap(), direct);
        let extras = OpenAiExtras::default();
        let direct = openai_body(
            "m",
            "s",
            "u",
            Some(&png_data_uri(b64)),
            &schema(),
            &opts,
            &extras,
        );
        let skeleton = openai_body(
            "m",
            "s",
            "u",
            Some(&png_data_uri(IMAGE_MARKER)),
            &schema(),
            &opts,
            &extras,
        );
        assert_eq!(splice_image(&skeleton, b64).unwrap(), direct);
    }

    #[test]
    fn splicing_declines_when_other_text_serialises_like_the_marker() {
        let opts = GenerationOptions::default();
        // The marker itself, and escaped-looking text that ends in the control character.
        for user in [IMAGE_MARKER, "\\u0001kino-image\u{1}"] {
            let skeleton = ollama_body("m", "s", user, Some(IMAGE_MARKER), &schema(), &opts);
            assert_eq!(splice_image(&skeleton, "AAAA"), None, "{user:?}");
        }
        assert_eq!(splice_image(b"{}", "AAAA"), None);
    }

    #[test]
    fn the_ollama_body_has_the_documented_shape() {
        let body = ollama_body(
            "m:7b",
            "sys",
            "usr",
            Some("QUJD"),
            &schema(),
            &GenerationOptions::default(),
        );
        let v: Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(v["model"], "m:7b");
        assert_eq!(v["stream"], false);
        assert_eq!(v["think"], false);
        assert_eq!(v["keep_alive"], -1);
        assert_eq!(
            v["format"],
            schema(),
            "format is the schema object, not a string"
        );
        assert_eq!(
            v["messages"][0],
            json!({"role": "system", "content": "sys"})
        );
        assert_eq!(
            v["messages"][1],
            json!({"role": "user", "content": "usr", "images": ["QUJD"]})
        );
        assert_eq!(
            v["options"],
            json!({"temperature": 0.0, "seed": 0, "num_ctx": 8192, "num_predict": 128})
        );
    }

    #[test]
    fn a_text_only_ollama_request_has_no_images_field() {
        let body = ollama_body(
            "m",
            "s",
            "u",
            None,
            &schema(),
            &GenerationOptions::default(),
        );
        let v: Value = serde_json::from_slice(&body).unwrap();
        assert!(v["messages"][1].get("images").is_none());
    }

    #[test]
    fn the_openai_body_nests_the_schema_and_sends_the_image_as_a_data_uri_part() {
        let uri = png_data_uri("QUJD");
        let body = openai_body(
            "m",
            "s",
            "u",
            Some(&uri),
            &schema(),
            &GenerationOptions::default(),
            &OpenAiExtras::default(),
        );
        let v: Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(
            v["response_format"],
            json!({"type": "json_schema", "json_schema": {"name": SCHEMA_NAME, "schema": schema(), "strict": true}})
        );
        assert_eq!(
            v["messages"][1]["content"][0],
            json!({"type": "text", "text": "u"})
        );
        assert_eq!(
            v["messages"][1]["content"][1],
            json!({"type": "image_url", "image_url": {"url": "data:image/png;base64,QUJD"}})
        );
        assert_eq!(v["max_tokens"], 128);
        assert_eq!(v["stream"], false);
        for absent in [
            "structured_outputs",
            "chat_template_kwargs",
            "reasoning_effort",
            "think",
            "format",
        ] {
            assert!(v.get(absent).is_none(), "{absent} present");
        }
    }

    #[test]
    fn vllm_extras_move_the_schema_to_structured_outputs_and_turn_thinking_off() {
        let body = openai_body(
            "m",
            "s",
            "u",
            None,
            &schema(),
            &GenerationOptions::default(),
            &OpenAiExtras::vllm(),
        );
        let v: Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(v["structured_outputs"], json!({"json": schema()}));
        assert!(v.get("response_format").is_none());
        assert_eq!(v["chat_template_kwargs"], json!({"enable_thinking": false}));
        assert_eq!(v["messages"][1]["content"], "u");
        let body = openai_body(
            "m",
            "s",
            "u",
            None,
            &schema(),
            &GenerationOptions::default(),
            &OpenAiExtras::llama_cpp(),
        );
        let v: Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(v["reasoning_effort"], "none");
        assert!(v["response_format"].is_object());
    }

    #[test]
    fn an_ollama_reply_yields_its_content_and_nanosecond_timings() {
        let body = json!({
            "model": "m", "created_at": "2026-12-12T08:00:00Z",
            "message": {"role": "assistant", "content": "{\"x\":1}"},
            "done": true, "done_reason": "stop",
            "total_duration": 150_000_000u64, "load_duration": 2_000_000u64,
            "prompt_eval_count": 900, "prompt_eval_duration": 100_000_000u64,
            "eval_count": 20, "eval_duration": 40_000_000u64
        });
        let a = parse_ollama_reply(body.to_string().as_bytes()).unwrap();
        assert_eq!(a.content, "{\"x\":1}");
        assert_eq!(a.timing.total, Some(Duration::from_millis(150)));
        assert_eq!(a.timing.load, Some(Duration::from_millis(2)));
        assert_eq!(a.timing.prompt_eval, Some(Duration::from_millis(100)));
        assert_eq!(a.timing.eval, Some(Duration::from_millis(40)));
        assert_eq!(
            (a.timing.prompt_tokens, a.timing.eval_tokens),
            (Some(900), Some(20))
        );
    }

    #[test]
    fn ollama_replies_without_a_final_answer_are_envelope_errors() {
        let p = |v: Value| parse_ollama_reply(v.to_string().as_bytes());
        assert_eq!(
            p(json!({"message": {"content": "{"}, "done": true, "done_reason": "length"})),
            Err(EnvelopeError::TokenLimit)
        );
        assert_eq!(
            p(json!({"message": {"content": "x"}, "done": false})),
            Err(EnvelopeError::NotDone)
        );
        assert_eq!(
            p(json!({"error": "model is loading"})),
            Err(EnvelopeError::ServerError("model is loading".into()))
        );
        assert_eq!(
            p(json!({"done": true, "done_reason": "stop"})),
            Err(EnvelopeError::MissingContent)
        );
        assert_eq!(
            p(json!({"message": {"content": ""}, "done": true, "done_reason": "load"})),
            Err(EnvelopeError::UnexpectedStop("load".into()))
        );
        assert!(matches!(
            parse_ollama_reply(b"<html>502</html>"),
            Err(EnvelopeError::NotJson(_))
        ));
    }

    #[test]
    fn an_openai_reply_yields_content_usage_and_llama_cpp_timings() {
        let body = json!({
            "id": "chatcmpl-1", "object": "chat.completion", "created": 1, "model": "m",
            "choices": [{"index": 0, "message": {"role": "assistant", "content": "{}"}, "finish_reason": "stop"}],
            "usage": {"prompt_tokens": 10, "completion_tokens": 5, "total_tokens": 15},
            "timings": {"prompt_n": 10, "prompt_ms": 12.5, "predicted_n": 5, "predicted_ms": 7.5}
        });
        let a = parse_openai_reply(body.to_string().as_bytes()).unwrap();
        assert_eq!(a.content, "{}");
        assert_eq!(a.timing.prompt_eval, Some(Duration::from_micros(12_500)));
        assert_eq!(a.timing.total, Some(Duration::from_millis(20)));
        assert_eq!(
            (a.timing.prompt_tokens, a.timing.eval_tokens),
            (Some(10), Some(5))
        );
    }

    #[test]
    fn openai_answers_only_in_reasoning_or_cut_at_the_limit_are_rejected() {
        let p = |v: Value| parse_openai_reply(v.to_string().as_bytes());
        assert_eq!(
            p(
                json!({"choices": [{"message": {"content": null, "reasoning_content": "{}"}, "finish_reason": "stop"}]})
            ),
            Err(EnvelopeError::MissingContent)
        );
        assert_eq!(
            p(json!({"choices": [{"message": {"content": "{"}, "finish_reason": "length"}]})),
            Err(EnvelopeError::TokenLimit)
        );
        assert_eq!(
            p(json!({"choices": []})),
            Err(EnvelopeError::MissingContent)
        );
        assert!(
            matches!(p(json!({"error": {"message": "boom", "type": "server_error"}})), Err(EnvelopeError::ServerError(m)) if m == "boom")
        );
    }

    #[test]
    fn error_messages_are_read_from_both_error_shapes() {
        assert_eq!(
            error_message(br#"{"error":"model 'x' not found"}"#),
            "model 'x' not found"
        );
        assert_eq!(
            error_message(br#"{"error":{"message":"bad","type":"invalid_request_error"}}"#),
            "bad"
        );
        assert_eq!(
            error_message(b"Internal Server Error"),
            "Internal Server Error"
        );
    }
}
