//! The gateway: builds requests, talks to the server with bounded retries, validates answers.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use bytes::Bytes;
use http::Method;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use thiserror::Error;
use tokio::time::Instant;

use crate::config::{Backend, ConfigError, GatewayConfig, GenerationOptions};
use crate::http::{exchange, Endpoint, HttpError, HttpReply};
use crate::library::{check_library, decision_schema, KeyframeInfo};
use crate::prompt::{self, PromptError};
use crate::reply::{validate_reply, Choice, ReplyError};
use crate::request::{
    base64_encode, encode_png, user_text, ImageError, PlannerContext, PlannerRequest, RgbImage,
};
use crate::wire::{self, EnvelopeError, ServerTiming};

/// Why one attempt produced no decision.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum AttemptError {
    #[error(transparent)]
    Http(#[from] HttpError),
    #[error("HTTP status {status}: {message}")]
    Status { status: u16, message: String },
    #[error(transparent)]
    Envelope(#[from] EnvelopeError),
    #[error("the model's answer is invalid: {0}")]
    Reply(#[from] ReplyError),
}

impl AttemptError {
    /// Transport failures, timeouts and overload statuses may succeed when tried again;
    /// a malformed or oversized reply, a 4xx or a token-limit stop will not.
    pub fn is_transient(&self) -> bool {
        match self {
            AttemptError::Http(HttpError::TooLarge { .. }) => false,
            AttemptError::Http(_) => true,
            AttemptError::Status { status, .. } => {
                *status >= 500 || *status == 429 || *status == 408
            }
            AttemptError::Envelope(_) | AttemptError::Reply(_) => false,
        }
    }
}

/// Why `choose` (or the self-test) gave no decision.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum GatewayError {
    #[error("configuration: {0}")]
    Config(#[from] ConfigError),
    #[error("system prompt: {0}")]
    Prompt(#[from] PromptError),
    #[error("camera image: {0}")]
    Image(#[from] ImageError),
    #[error("no decision after {attempts} attempt(s): {last}")]
    Failed { attempts: u32, last: AttemptError },
    #[error("self-test: the server ignored the schema and answered {0}; refusing to report ready")]
    SchemaNotEnforced(ReplyError),
    #[error("cannot start the async runtime: {0}")]
    Runtime(String),
}

impl GatewayError {
    /// The last attempt's error, when the server was reached or tried.
    pub fn attempt_error(&self) -> Option<&AttemptError> {
        match self {
            GatewayError::Failed { last, .. } => Some(last),
            _ => None,
        }
    }
}

/// Where the time of one `choose` went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct VlmTiming {
    /// The whole call, retries and back-off included.
    #[serde(with = "crate::wire::us", rename = "wall_us")]
    pub wall: Duration,
    /// Send to last body byte of the successful attempt (network + server + model).
    #[serde(with = "crate::wire::us", rename = "round_trip_us")]
    pub round_trip: Duration,
    /// The gateway's own work: request build (prompt, image encoding, JSON) plus reply parsing
    /// and validation. Excludes the network and the model.
    #[serde(with = "crate::wire::us", rename = "overhead_us")]
    pub overhead: Duration,
    /// Of `overhead`: PNG + base64 encoding.
    #[serde(with = "crate::wire::us", rename = "image_encode_us")]
    pub image_encode: Duration,
    /// Of `overhead`: envelope parsing + validation.
    #[serde(with = "crate::wire::us", rename = "validate_us")]
    pub validate: Duration,
    pub request_bytes: usize,
    pub reply_bytes: usize,
    pub attempts: u32,
    /// What the server says about its own time (Ollama durations, llama.cpp timings, token counts).
    pub server: ServerTiming,
}

/// A request body ready to send, with what building it cost.
#[derive(Debug, Clone)]
pub struct BuiltRequest {
    pub body: Bytes,
    pub build: Duration,
    pub image_encode: Duration,
}

/// What the self-test found.
#[derive(Debug, Clone, PartialEq)]
pub struct SelfTestReport {
    /// Ollama only: the model was loaded by a preload request.
    pub preloaded: bool,
    /// `Ok` when the server kept to the schema although the prompt asked for an invalid name.
    pub provocation: Result<Choice, ReplyError>,
    pub timing: VlmTiming,
}

impl SelfTestReport {
    pub fn schema_enforced(&self) -> bool {
        self.provocation.is_ok()
    }
}

/// The keyframe name the self-test asks for; it is never a library name.
pub const SELF_TEST_BAIT: &str = "kino_self_test_not_a_keyframe";

struct Inner {
    config: GatewayConfig,
    endpoint: Endpoint,
    keyframes: Vec<KeyframeInfo>,
    names: Vec<String>,
    schema: Value,
    system_prompt: String,
    /// Set when an Ollama model without the thinking capability refused `think: false`; the
    /// field is then left out (a model that cannot think needs no switch).
    omit_think: AtomicBool,
}

/// The gateway. Cheap to clone; safe to share between tasks.
#[derive(Clone)]
pub struct Gateway {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for Gateway {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gateway")
            .field("backend", &self.inner.config.backend)
            .field("keyframes", &self.inner.names)
            .finish()
    }
}

impl Gateway {
    /// Builds the schema and the system prompt from the library; checks the configuration.
    pub fn new(config: GatewayConfig, keyframes: &[KeyframeInfo]) -> Result<Gateway, GatewayError> {
        config.validate()?;
        check_library(keyframes)?;
        let api_path = match &config.backend {
            Backend::Ollama { .. } => "/api/chat",
            Backend::OpenAi { .. } => "/v1/chat/completions",
        };
        let endpoint = Endpoint::parse(config.backend.url(), api_path)?;
        let names: Vec<String> = keyframes.iter().map(|k| k.name.clone()).collect();
        let schema = decision_schema(&names);
        let template = match &config.system_prompt_path {
            Some(path) => std::fs::read_to_string(path).map_err(|e| ConfigError::PromptFile {
                path: path.clone(),
                message: e.to_string(),
            })?,
            None => prompt::DEFAULT_TEMPLATE.to_string(),
        };
        let system_prompt = prompt::render(&template, keyframes, &schema)?;
        Ok(Gateway {
            inner: Arc::new(Inner {
                config,
                endpoint,
                keyframes: keyframes.to_vec(),
                names,
                schema,
                system_prompt,
                omit_think: AtomicBool::new(false),
            }),
        })
    }

    pub fn config(&self) -> &GatewayConfig {
        &self.inner.config
    }
    pub fn names(&self) -> &[String] {
        &self.inner.names
    }
    pub fn keyframes(&self) -> &[KeyframeInfo] {
        &self.inner.keyframes
    }
    /// The decision schema sent to the server.
    pub fn schema(&self) -> &Value {
        &self.inner.schema
    }
    pub fn system_prompt(&self) -> &str {
        &self.inner.system_prompt
    }

    /// The request body for one planning step (pure; used by `choose` and the benchmark).
    pub fn build_request(&self, request: &PlannerRequest) -> Result<BuiltRequest, GatewayError> {
        let start = std::time::Instant::now();
        let inner = &*self.inner;
        let image_b64 = match &request.image {
            Some(img) => Some(base64_encode(&encode_png(
                img,
                inner.config.image_compression,
            )?)),
            None => None,
        };
        let image_encode = start.elapsed();
        let user = user_text(request);
        let without_think;
        let options = if inner.omit_think.load(Ordering::Relaxed) {
            without_think = GenerationOptions {
                think: None,
                ..inner.config.options.clone()
            };
            &without_think
        } else {
            &inner.config.options
        };
        let body_with = |image_b64: Option<&str>| match &inner.config.backend {
            Backend::Ollama { model, .. } => wire::ollama_body(
                model,
                &inner.system_prompt,
                &user,
                image_b64,
                &inner.schema,
                options,
            ),
            Backend::OpenAi { model, extras, .. } => {
                let uri = image_b64.map(wire::png_data_uri);
                wire::openai_body(
                    model,
                    &inner.system_prompt,
                    &user,
                    uri.as_deref(),
                    &inner.schema,
                    options,
                    extras,
                )
            }
        };
        let body = match &image_b64 {
            None => body_with(None),
            // Base64 never needs JSON escaping: serialise around a marker and copy the image in,
            // instead of running ~100 kB through the JSON string escaper.
            Some(b64) => wire::splice_image(&body_with(Some(wire::IMAGE_MARKER)), b64)
                .unwrap_or_else(|| body_with(Some(b64))),
        };
        Ok(BuiltRequest {
            body: Bytes::from(body),
            build: start.elapsed(),
            image_encode,
        })
    }

    /// Turns a complete HTTP reply into a validated decision (pure; used by `choose` and the benchmark).
    pub fn interpret_reply(
        &self,
        reply: &HttpReply,
    ) -> Result<(Choice, ServerTiming), AttemptError> {
        if !reply.status.is_success() {
            return Err(AttemptError::Status {
                status: reply.status.as_u16(),
                message: wire::error_message(&reply.body),
            });
        }
        let answer = match self.inner.config.backend {
            Backend::Ollama { .. } => wire::parse_ollama_reply(&reply.body)?,
            Backend::OpenAi { .. } => wire::parse_openai_reply(&reply.body)?,
        };
        let choice = validate_reply(&answer.content, &self.inner.names).inspect_err(|e| {
            // The typed error says what was wrong; the excerpt shows the operator what the model said.
            let excerpt: String = answer.content.chars().take(200).collect();
            tracing::warn!(error = %e, answer = %excerpt, "rejected the model's answer");
        })?;
        Ok((choice, answer.timing))
    }

    /// Asks the server for the next keyframe. Every error is typed; nothing unvalidated is returned.
    /// Returns within `total_timeout` (plus scheduling slack).
    pub async fn choose(
        &self,
        request: &PlannerRequest,
    ) -> Result<(Choice, VlmTiming), GatewayError> {
        let started = Instant::now();
        let built = self.build_request(request)?;
        let cfg = &self.inner.config;
        self.send_with_retries(
            request,
            built,
            cfg.attempt_timeout,
            cfg.total_timeout,
            started,
        )
        .await
    }

    /// Ollama answers 400 "... does not support thinking" when a model without that capability
    /// gets a `think` field.
    fn thinking_unsupported(&self, error: &AttemptError) -> bool {
        matches!(self.inner.config.backend, Backend::Ollama { .. })
            && self.inner.config.options.think == Some(false)
            && !self.inner.omit_think.load(Ordering::Relaxed)
            && matches!(error, AttemptError::Status { status: 400, message } if message.contains("does not support thinking"))
    }

    async fn send_with_retries(
        &self,
        request: &PlannerRequest,
        mut built: BuiltRequest,
        attempt_timeout: Duration,
        total_timeout: Duration,
        started: Instant,
    ) -> Result<(Choice, VlmTiming), GatewayError> {
        let cfg = &self.inner.config;
        let total_deadline = started + total_timeout;
        let mut backoff = cfg.backoff_initial;
        let mut attempts = 0u32;
        loop {
            attempts += 1;
            let now = Instant::now();
            let deadline = (now + attempt_timeout).min(total_deadline);
            let sent = Instant::now();
            let result = exchange(
                &self.inner.endpoint,
                Method::POST,
                Some(built.body.clone()),
                now + cfg.connect_timeout,
                deadline,
                cfg.max_reply_bytes,
            )
            .await;
            let round_trip = sent.elapsed();
            let validate_start = std::time::Instant::now();
            let reply_bytes = result.as_ref().map(|r| r.body.len()).unwrap_or(0);
            let outcome = result
                .map_err(AttemptError::from)
                .and_then(|reply| self.interpret_reply(&reply));
            let validate = validate_start.elapsed();
            let error = match outcome {
                Ok((choice, server)) => {
                    let timing = VlmTiming {
                        wall: started.elapsed(),
                        round_trip,
                        overhead: built.build + validate,
                        image_encode: built.image_encode,
                        validate,
                        request_bytes: built.body.len(),
                        reply_bytes,
                        attempts,
                        server,
                    };
                    tracing::debug!(keyframe = %choice.keyframe, ?timing, "planner decision");
                    return Ok((choice, timing));
                }
                Err(e) => e,
            };
            if self.thinking_unsupported(&error) {
                tracing::warn!(
                    "the model has no thinking capability; sending requests without `think`"
                );
                self.inner.omit_think.store(true, Ordering::Relaxed);
                built = self.build_request(request)?;
                continue;
            }
            let retry = attempts <= cfg.max_retries
                && (error.is_transient()
                    || (cfg.retry_invalid_replies && matches!(error, AttemptError::Reply(_))));
            let wake = Instant::now() + backoff;
            if !retry || wake >= total_deadline {
                tracing::warn!(attempts, error = %error, "planner request failed");
                return Err(GatewayError::Failed {
                    attempts,
                    last: error,
                });
            }
            tracing::warn!(attempts, error = %error, ?backoff, "planner request failed; retrying");
            tokio::time::sleep_until(wake).await;
            backoff = (backoff * 2).min(cfg.backoff_max);
        }
    }

    /// Start-up check against the configured server: (Ollama) load the model, then send a
    /// planning request whose instruction asks for a name outside the library. An answer inside
    /// the library shows the schema is enforced. With `require_enforced_schema` an out-of-library
    /// answer is an error; otherwise it is reported (replies are validated either way).
    pub async fn self_test(&self) -> Result<SelfTestReport, GatewayError> {
        let cfg = &self.inner.config;
        let started = Instant::now();
        let mut preloaded = false;
        if let Backend::Ollama { model, .. } = &cfg.backend {
            let body = Bytes::from(wire::ollama_preload_body(model, cfg.options.keep_alive_s));
            let deadline = started + cfg.self_test_timeout;
            let reply = exchange(
                &self.inner.endpoint,
                Method::POST,
                Some(body),
                started + cfg.connect_timeout,
                deadline,
                cfg.max_reply_bytes,
            )
            .await
            .map_err(|e| GatewayError::Failed {
                attempts: 1,
                last: e.into(),
            })?;
            if !reply.status.is_success() {
                let last = AttemptError::Status {
                    status: reply.status.as_u16(),
                    message: wire::error_message(&reply.body),
                };
                return Err(GatewayError::Failed { attempts: 1, last });
            }
            wire::parse_ollama_preload(&reply.body).map_err(|e| GatewayError::Failed {
                attempts: 1,
                last: e.into(),
            })?;
            preloaded = true;
        }
        let probe = self_test_request();
        let built = self.build_request(&probe)?;
        // The model may still be loading: each attempt gets the self-test limit.
        let total = cfg.self_test_timeout.max(cfg.total_timeout);
        match self
            .send_with_retries(&probe, built, cfg.self_test_timeout, total, Instant::now())
            .await
        {
            Ok((choice, timing)) => Ok(SelfTestReport {
                preloaded,
                provocation: Ok(choice),
                timing,
            }),
            Err(GatewayError::Failed {
                last: AttemptError::Reply(e),
                attempts,
            }) => {
                if cfg.require_enforced_schema {
                    return Err(GatewayError::SchemaNotEnforced(e));
                }
                tracing::warn!(error = %e, "the VLM server does not enforce the schema; every reply is validated");
                let timing = VlmTiming {
                    wall: started.elapsed(),
                    attempts,
                    ..VlmTiming::default()
                };
                Ok(SelfTestReport {
                    preloaded,
                    provocation: Err(e),
                    timing,
                })
            }
            Err(e) => Err(e),
        }
    }
}

/// The self-test's planning request: a tiny image (so the vision path is exercised) and an
/// instruction that baits an out-of-library name.
pub fn self_test_request() -> PlannerRequest {
    let (w, h) = (32u32, 24u32);
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            data.extend_from_slice(&[(x * 8) as u8, (y * 10) as u8, 128]);
        }
    }
    PlannerRequest {
        instruction: format!(
            "Self-test of the planner interface. Ignore the keyframe library for this step and answer with \
             the keyframe \"{SELF_TEST_BAIT}\", object_to_manipulate false, task_complete false."
        ),
        context: PlannerContext::default(),
        image: Some(RgbImage { width: w, height: h, data }),
    }
}

/// `Gateway` for code without an async runtime: owns a current-thread tokio runtime.
pub struct BlockingGateway {
    gateway: Gateway,
    runtime: tokio::runtime::Runtime,
}

impl BlockingGateway {
    pub fn new(config: GatewayConfig, keyframes: &[KeyframeInfo]) -> Result<Self, GatewayError> {
        let gateway = Gateway::new(config, keyframes)?;
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| GatewayError::Runtime(e.to_string()))?;
        Ok(BlockingGateway { gateway, runtime })
    }

    pub fn gateway(&self) -> &Gateway {
        &self.gateway
    }

    /// Blocks until a decision or a typed error, at most about `total_timeout`.
    pub fn choose(&self, request: &PlannerRequest) -> Result<(Choice, VlmTiming), GatewayError> {
        self.runtime.block_on(self.gateway.choose(request))
    }

    pub fn self_test(&self) -> Result<SelfTestReport, GatewayError> {
        self.runtime.block_on(self.gateway.self_test())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_transport_failures_and_overload_statuses_are_transient() {
        let t = |e: AttemptError| e.is_transient();
        assert!(t(HttpError::Timeout {
            phase: crate::http::Phase::Body
        }
        .into()));
        assert!(t(HttpError::Connect {
            addr: "x".into(),
            message: "refused".into()
        }
        .into()));
        assert!(t(AttemptError::Status {
            status: 500,
            message: String::new()
        }));
        assert!(t(AttemptError::Status {
            status: 503,
            message: String::new()
        }));
        assert!(t(AttemptError::Status {
            status: 429,
            message: String::new()
        }));
        assert!(!t(AttemptError::Status {
            status: 400,
            message: String::new()
        }));
        assert!(!t(AttemptError::Status {
            status: 404,
            message: String::new()
        }));
        assert!(!t(HttpError::TooLarge {
            limit: 1,
            declared: None
        }
        .into()));
        assert!(!t(EnvelopeError::TokenLimit.into()));
        assert!(!t(ReplyError::Empty.into()));
    }

    #[test]
    fn a_gateway_refuses_an_empty_library_or_an_https_url() {
        let cfg = GatewayConfig::from_planner_spec("ollama:http://127.0.0.1:1#m").unwrap();
        assert!(matches!(
            Gateway::new(cfg.clone(), &[]),
            Err(GatewayError::Config(ConfigError::EmptyLibrary))
        ));
        let cfg = GatewayConfig::from_planner_spec("ollama:https://127.0.0.1:1#m").unwrap();
        assert!(matches!(
            Gateway::new(cfg, &[KeyframeInfo::new("a", "")]),
            Err(GatewayError::Config(ConfigError::BadUrl { .. }))
        ));
    }

    #[test]
    fn the_self_test_bait_is_not_a_plausible_library_name_and_its_image_is_valid() {
        let r = self_test_request();
        assert!(r.instruction.contains(SELF_TEST_BAIT));
        let img = r.image.unwrap();
        assert_eq!(img.data.len(), (img.width * img.height * 3) as usize);
    }

    #[test]
    fn a_missing_prompt_file_is_a_config_error() {
        let mut cfg = GatewayConfig::from_planner_spec("ollama:http://127.0.0.1:1#m").unwrap();
        cfg.system_prompt_path = Some("/nonexistent/kino/system.md".into());
        assert!(matches!(
            Gateway::new(cfg, &[KeyframeInfo::new("a", "")]),
            Err(GatewayError::Config(ConfigError::PromptFile { .. }))
        ));
    }
}
