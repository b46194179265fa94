//! Async gateway to VLM servers (Ollama, OpenAI-compatible) with strict reply validation.
//!
//! The planner of KINO asks a VLM for the next keyframe of the library, constrained to the JSON
//! `{keyframe, object_to_manipulate, task_complete}`. This crate is the only part of the runtime
//! that talks to the network:
//! - [`Gateway::choose`] builds the request (system prompt from `prompts/system.md`, instruction,
//!   planner context, PNG image), sends it with connect/attempt/total timeouts and bounded retries,
//!   caps the reply size, and validates the answer in Rust ([`validate_reply`]) whatever the server
//!   claims about its constraint;
//! - [`Gateway::self_test`] checks the configured server at start-up;
//! - [`BlockingGateway`] wraps it for code without an async runtime;
//! - [`testserver`] holds loopback servers that speak the real protocols, with fault modes;
//! - its cost per request is measured by `kino bench planner` (`kino_benchmarks`);
//! - [`serve`] is the bus side: `VlmRequest` in, validated `VlmReply` out.

pub mod config;
pub mod gateway;
pub mod http;
pub mod library;
pub mod prompt;
pub mod reply;
pub mod request;
pub mod serve;
pub mod testserver;
pub mod wire;

pub use config::{
    Backend, ConfigError, GatewayConfig, GenerationOptions, ImageCompression, OpenAiExtras,
};
pub use gateway::{
    self_test_request, AttemptError, BlockingGateway, BuiltRequest, Gateway, GatewayError,
    SelfTestReport, VlmTiming, SELF_TEST_BAIT,
};
pub use http::{HttpError, Phase};
pub use library::{decision_schema, KeyframeInfo};
pub use reply::{validate_reply, Choice, JsonKind, ReplyError};
pub use request::{GoalErrors, ImageError, PlannerContext, PlannerRequest, Pose2, RgbImage};
pub use wire::{EnvelopeError, ServerTiming};
