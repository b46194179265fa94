//! Gateway configuration: backend, generation options, timeouts, retries and limits.
//!
//! A config comes from TOML/JSON (serde, every field defaulted) or from the `--planner` spec
//! string `ollama:URL#MODEL`, `openai:URL#MODEL`, `openai+vllm:URL#MODEL`, `openai+llamacpp:URL#MODEL`.

use std::path::PathBuf;
use std::str::FromStr;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Errors in the configuration or the keyframe library given to the gateway.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum ConfigError {
    #[error(
        "planner spec {spec:?} is not `ollama:URL#MODEL` or `openai[+vllm|+llamacpp]:URL#MODEL`"
    )]
    BadSpec { spec: String },
    #[error("unknown backend kind {0:?} (expected ollama, openai, openai+vllm, openai+llamacpp)")]
    UnknownBackend(String),
    #[error("server URL {url:?}: {reason}")]
    BadUrl { url: String, reason: String },
    #[error("model name is empty")]
    EmptyModel,
    #[error("the keyframe library is empty: the schema would have an empty enum")]
    EmptyLibrary,
    #[error("keyframe #{index} has an empty name")]
    EmptyKeyframeName { index: usize },
    #[error("keyframe name {0:?} appears more than once")]
    DuplicateKeyframe(String),
    #[error("{field} must be positive")]
    NonPositive { field: &'static str },
    #[error("cannot read the system prompt template {path:?}: {message}")]
    PromptFile { path: PathBuf, message: String },
}

/// Which server protocol the gateway speaks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Backend {
    /// Ollama's native `POST /api/chat` (preferred against Ollama: `num_ctx` and `think` work per request).
    Ollama { url: String, model: String },
    /// OpenAI-compatible `POST /v1/chat/completions` (vLLM, llama.cpp `llama-server`, SGLang).
    #[serde(rename = "openai")]
    OpenAi {
        url: String,
        model: String,
        #[serde(default)]
        extras: OpenAiExtras,
    },
}

impl Backend {
    pub fn url(&self) -> &str {
        match self {
            Backend::Ollama { url, .. } | Backend::OpenAi { url, .. } => url,
        }
    }

    pub fn model(&self) -> &str {
        match self {
            Backend::Ollama { model, .. } | Backend::OpenAi { model, .. } => model,
        }
    }
}

/// Server-specific additions to an OpenAI-compatible request.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OpenAiExtras {
    /// vLLM ≥ 0.12: send the schema as `structured_outputs: {json: schema}` instead of
    /// `response_format` (vLLM counts both as constraints; one per request).
    pub vllm_structured_outputs: bool,
    /// `chat_template_kwargs: {enable_thinking: false}`: turns Qwen3-style thinking off in
    /// vLLM, SGLang and llama.cpp (`--jinja`).
    pub disable_thinking_template_kwarg: bool,
    /// `reasoning_effort: "none"` (llama.cpp, Ollama's `/v1`).
    pub reasoning_effort_none: bool,
}

impl OpenAiExtras {
    /// The extras for vLLM (`openai+vllm:`).
    pub fn vllm() -> Self {
        OpenAiExtras {
            vllm_structured_outputs: true,
            disable_thinking_template_kwarg: true,
            reasoning_effort_none: false,
        }
    }

    /// The extras for llama.cpp `llama-server` (`openai+llamacpp:`).
    pub fn llama_cpp() -> Self {
        OpenAiExtras {
            vllm_structured_outputs: false,
            disable_thinking_template_kwarg: true,
            reasoning_effort_none: true,
        }
    }
}

impl FromStr for Backend {
    type Err = ConfigError;

    /// Parses `KIND:URL#MODEL`; the model may contain `:` and `/` (`qwen2.5vl:7b`, `Qwen/Qwen2.5-VL-7B-Instruct`).
    fn from_str(spec: &str) -> Result<Self, Self::Err> {
        let bad = || ConfigError::BadSpec {
            spec: spec.to_string(),
        };
        let (kind, rest) = spec.split_once(':').ok_or_else(bad)?;
        let (url, model) = rest.split_once('#').ok_or_else(bad)?;
        if url.is_empty() {
            return Err(bad());
        }
        if model.trim().is_empty() {
            return Err(ConfigError::EmptyModel);
        }
        let (url, model) = (url.to_string(), model.to_string());
        match kind {
            "ollama" => Ok(Backend::Ollama { url, model }),
            "openai" => Ok(Backend::OpenAi {
                url,
                model,
                extras: OpenAiExtras::default(),
            }),
            "openai+vllm" => Ok(Backend::OpenAi {
                url,
                model,
                extras: OpenAiExtras::vllm(),
            }),
            "openai+llamacpp" => Ok(Backend::OpenAi {
                url,
                model,
                extras: OpenAiExtras::llama_cpp(),
            }),
            other => Err(ConfigError::UnknownBackend(other.to_string())),
        }
    }
}

/// Sampling and server options sent with every request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GenerationOptions {
    /// 0 = greedy: the same scene gives the same decision.
    pub temperature: f32,
    pub seed: Option<u64>,
    /// Ollama only (`options.num_ctx`): images cost many tokens, the server default (4096) can be too small.
    pub num_ctx: Option<u32>,
    /// Token cap (`num_predict` / `max_tokens`): the decision needs < 64 tokens; a cap stops endless whitespace.
    pub max_tokens: u32,
    /// Ollama `keep_alive` in seconds; negative keeps the model loaded forever.
    pub keep_alive_s: Option<i64>,
    /// Ollama `think`; `Some(false)` turns thinking off on thinking models. `None` omits the field.
    pub think: Option<bool>,
}

impl Default for GenerationOptions {
    fn default() -> Self {
        GenerationOptions {
            temperature: 0.0,
            seed: Some(0),
            num_ctx: Some(8192),
            max_tokens: 128,
            keep_alive_s: Some(-1),
            think: Some(false),
        }
    }
}

/// PNG compression used for the camera image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImageCompression {
    /// Stored deflate blocks: the fastest to encode (the default: keeps the gateway's overhead
    /// far below 1 ms at 320x240), the largest request (about 4/3 of the raw pixels after base64).
    #[default]
    None,
    /// Light compression: roughly half the bytes on camera-like images, about 1.7x the encode time.
    Fastest,
    Fast,
    Balanced,
}

/// Everything the gateway needs. Durations are written in milliseconds in files (`*_ms`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GatewayConfig {
    pub backend: Backend,
    #[serde(default)]
    pub options: GenerationOptions,
    /// TCP connect limit per attempt.
    #[serde(default = "d::connect", with = "ms", rename = "connect_timeout_ms")]
    pub connect_timeout: Duration,
    /// Limit for one attempt: connect, send, headers and the whole body.
    #[serde(default = "d::attempt", with = "ms", rename = "attempt_timeout_ms")]
    pub attempt_timeout: Duration,
    /// Limit for one `choose` call, all attempts and back-off sleeps included.
    #[serde(default = "d::total", with = "ms", rename = "total_timeout_ms")]
    pub total_timeout: Duration,
    /// Attempts after the first one, for transport failures, timeouts and 5xx/429/408.
    #[serde(default = "d::retries")]
    pub max_retries: u32,
    #[serde(
        default = "d::backoff_initial",
        with = "ms",
        rename = "backoff_initial_ms"
    )]
    pub backoff_initial: Duration,
    #[serde(default = "d::backoff_max", with = "ms", rename = "backoff_max_ms")]
    pub backoff_max: Duration,
    /// Also retry when the model's answer fails validation (useful with temperature > 0 only).
    #[serde(default)]
    pub retry_invalid_replies: bool,
    /// Largest HTTP reply body accepted; a larger one is an error, not a truncation.
    #[serde(default = "d::max_reply")]
    pub max_reply_bytes: usize,
    /// Per-attempt limit for the start-up self-test (it may wait for the model to load).
    #[serde(default = "d::self_test", with = "ms", rename = "self_test_timeout_ms")]
    pub self_test_timeout: Duration,
    /// Refuse "ready" when the self-test provokes an out-of-enum answer (the server ignores the
    /// schema). Every reply is validated either way.
    #[serde(default = "d::yes")]
    pub require_enforced_schema: bool,
    #[serde(default)]
    pub image_compression: ImageCompression,
    /// Another system prompt template instead of the built-in `prompts/system.md`.
    #[serde(default)]
    pub system_prompt_path: Option<PathBuf>,
}

mod d {
    use std::time::Duration;
    pub fn connect() -> Duration {
        Duration::from_secs(2)
    }
    pub fn attempt() -> Duration {
        Duration::from_secs(15)
    }
    pub fn total() -> Duration {
        Duration::from_secs(30)
    }
    pub fn retries() -> u32 {
        2
    }
    pub fn backoff_initial() -> Duration {
        Duration::from_millis(200)
    }
    pub fn backoff_max() -> Duration {
        Duration::from_secs(2)
    }
    pub fn max_reply() -> usize {
        256 * 1024
    }
    pub fn self_test() -> Duration {
        Duration::from_secs(120)
    }
    pub fn yes() -> bool {
        true
    }
}

mod ms {
    use std::time::Duration;

    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u64(d.as_millis().min(u64::MAX as u128) as u64)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
        u64::deserialize(d).map(Duration::from_millis)
    }
}

impl GatewayConfig {
    /// Defaults around one backend.
    pub fn new(backend: Backend) -> Self {
        GatewayConfig {
            backend,
            options: GenerationOptions::default(),
            connect_timeout: d::connect(),
            attempt_timeout: d::attempt(),
            total_timeout: d::total(),
            max_retries: d::retries(),
            backoff_initial: d::backoff_initial(),
            backoff_max: d::backoff_max(),
            retry_invalid_replies: false,
            max_reply_bytes: d::max_reply(),
            self_test_timeout: d::self_test(),
            require_enforced_schema: true,
            image_compression: ImageCompression::default(),
            system_prompt_path: None,
        }
    }

    /// Defaults around a `--planner` spec string.
    pub fn from_planner_spec(spec: &str) -> Result<Self, ConfigError> {
        Ok(Self::new(spec.parse()?))
    }

    /// Checks limits that would make the gateway useless (zero timeouts, zero reply size).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let checks: [(&'static str, bool); 6] = [
            ("connect_timeout", self.connect_timeout.is_zero()),
            ("attempt_timeout", self.attempt_timeout.is_zero()),
            ("total_timeout", self.total_timeout.is_zero()),
            ("self_test_timeout", self.self_test_timeout.is_zero()),
            ("max_reply_bytes", self.max_reply_bytes == 0),
            ("options.max_tokens", self.options.max_tokens == 0),
        ];
        if let Some((field, _)) = checks.iter().find(|(_, bad)| *bad) {
            return Err(ConfigError::NonPositive { field });
        }
        if self.backend.model().trim().is_empty() {
            return Err(ConfigError::EmptyModel);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_ollama_spec_keeps_the_colon_in_the_model_tag() {
        let b: Backend = "ollama:http://127.0.0.1:11434#qwen2.5vl:7b"
            .parse()
            .unwrap();
        assert_eq!(
            b,
            Backend::Ollama {
                url: "http://127.0.0.1:11434".into(),
                model: "qwen2.5vl:7b".into()
            }
        );
    }

    #[test]
    fn openai_spec_flavours_select_their_extras() {
        let plain: Backend = "openai:http://gpu:8000#Qwen/Qwen2.5-VL-7B-Instruct"
            .parse()
            .unwrap();
        let vllm: Backend = "openai+vllm:http://gpu:8000#m".parse().unwrap();
        let lcpp: Backend = "openai+llamacpp:http://gpu:8080/v1#m".parse().unwrap();
        match (plain, vllm, lcpp) {
            (
                Backend::OpenAi {
                    extras: e0, model, ..
                },
                Backend::OpenAi { extras: e1, .. },
                Backend::OpenAi {
                    extras: e2, url, ..
                },
            ) => {
                assert_eq!(model, "Qwen/Qwen2.5-VL-7B-Instruct");
                assert_eq!(e0, OpenAiExtras::default());
                assert!(e1.vllm_structured_outputs && e1.disable_thinking_template_kwarg);
                assert!(!e2.vllm_structured_outputs && e2.reasoning_effort_none);
                assert_eq!(url, "http://gpu:8080/v1");
            }
            other => panic!("wrong backends {other:?}"),
        }
    }

    #[test]
    fn malformed_specs_are_rejected_with_typed_errors() {
        assert!(matches!(
            "http://x#m".parse::<Backend>(),
            Err(ConfigError::UnknownBackend(_))
        ));
        assert!(matches!(
            "ollama:http://x".parse::<Backend>(),
            Err(ConfigError::BadSpec { .. })
        ));
        assert!(matches!(
            "ollama:http://x#  ".parse::<Backend>(),
            Err(ConfigError::EmptyModel)
        ));
        assert!(matches!(
            "ollama:#m".parse::<Backend>(),
            Err(ConfigError::BadSpec { .. })
        ));
        assert!(
            matches!("grpc:http://x#m".parse::<Backend>(), Err(ConfigError::UnknownBackend(k)) if k == "grpc")
        );
        assert!(matches!(
            "nothing".parse::<Backend>(),
            Err(ConfigError::BadSpec { .. })
        ));
    }

    #[test]
    fn a_toml_config_fills_unspecified_fields_with_defaults() {
        let text = r#"
            connect_timeout_ms = 500
            max_retries = 0
            [backend]
            kind = "openai"
            url = "http://127.0.0.1:8000"
            model = "m"
            extras = { vllm_structured_outputs = true }
        "#;
        let c: GatewayConfig = toml::from_str(text).unwrap();
        assert_eq!(c.connect_timeout, Duration::from_millis(500));
        assert_eq!(c.max_retries, 0);
        assert_eq!(c.total_timeout, Duration::from_secs(30));
        assert_eq!(c.options, GenerationOptions::default());
        assert!(c.require_enforced_schema);
        let back: GatewayConfig = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn unknown_config_keys_are_rejected() {
        let text = "conect_timeout_ms = 5\n[backend]\nkind = \"ollama\"\nurl = \"http://x\"\nmodel = \"m\"\n";
        assert!(toml::from_str::<GatewayConfig>(text).is_err());
    }

    #[test]
    fn zero_limits_fail_validation() {
        let mut c = GatewayConfig::from_planner_spec("ollama:http://x#m").unwrap();
        assert_eq!(c.validate(), Ok(()));
        c.max_reply_bytes = 0;
        assert_eq!(
            c.validate(),
            Err(ConfigError::NonPositive {
                field: "max_reply_bytes"
            })
        );
        c.max_reply_bytes = 1;
        c.attempt_timeout = Duration::ZERO;
        assert_eq!(
            c.validate(),
            Err(ConfigError::NonPositive {
                field: "attempt_timeout"
            })
        );
    }
}
