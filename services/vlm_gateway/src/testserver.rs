//! Loopback servers that speak the real Ollama `/api/chat` and OpenAI-compatible
//! `/v1/chat/completions` protocols, for tests and demos.
//!
//! Each request is checked against the documented shape (stream off, schema placement, images as
//! raw base64 / `data:` URIs that decode to PNG, thinking off when required); a request that
//! deviates gets the server's 400 error and is recorded with its shape errors. Answers come from a
//! [`Policy`] (first keyframe, a keyframe sequence that advances on success, a script, or a
//! callback) and may be faults: stalls, 500, truncated or oversized bodies, headers then nothing,
//! out-of-enum names, malformed JSON.
//!
//! Faithful details: an unconstrained request (llama.cpp's ignored flat `response_format`, an
//! Ollama request without `format`) gets prose around the JSON, as a real model would answer;
//! Ollama's `message.content` is a JSON string; timing fields are nanoseconds (Ollama) or
//! llama.cpp `timings` in milliseconds.

use std::collections::VecDeque;
use std::convert::Infallible;
use std::future::Future;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use base64::Engine as _;
use bytes::Bytes;
use http::{header, Method, Response, StatusCode};
use http_body_util::BodyExt;
use hyper::body::{Body, Frame, Incoming, SizeHint};
use hyper_util::rt::TokioIo;
use serde_json::{json, Value};

use crate::request::{parse_user_context, parse_user_instruction, PlannerContext};

/// Which protocol the server speaks (also the `--protocol` option of `vlm_gateway mock` and `kino bench planner`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Protocol {
    Ollama,
    #[value(name = "openai")]
    OpenAi,
}

/// A server-side failure to inject.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Fault {
    /// Sleep this long before answering (normally) — longer than the client's timeout.
    Stall(Duration),
    /// HTTP 500 with the protocol's error body.
    Status500,
    /// HTTP 503 (Ollama: queue full).
    Status503,
    /// Headers announce a Content-Length, half the body is sent, the connection is cut.
    TruncatedBody,
    /// The model hit the token limit: content cut mid-JSON, `done_reason`/`finish_reason` "length".
    TruncatedAnswer,
    /// A well-formed reply of about this many bytes (Content-Length set).
    Oversized(usize),
    /// A reply of about this many bytes sent chunked (no Content-Length).
    OversizedChunked(usize),
    /// Status and headers, then the body never comes.
    HeadersThenNothing,
    /// The answer names a keyframe that is not in the library.
    OutOfEnum,
    /// The body is not JSON at all (a proxy's HTML error page with status 200).
    MalformedBody,
    /// The answer is prose, not JSON.
    MalformedAnswer,
    /// Empty assistant content.
    EmptyAnswer,
}

/// What the server does with one chat request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Behaviour {
    /// Answer with this decision (serialised as the model would).
    Answer {
        keyframe: String,
        object_to_manipulate: bool,
        task_complete: bool,
    },
    /// Answer with this assistant content verbatim.
    Content(String),
    Fault(Fault),
    /// Wait, then do the inner behaviour (a model that is slow or a server that hangs for a while; a client that
    /// gives up first never sees the answer).
    Delayed(Duration, Box<Behaviour>),
}

impl Behaviour {
    pub fn answer(keyframe: &str, object_to_manipulate: bool, task_complete: bool) -> Behaviour {
        Behaviour::Answer {
            keyframe: keyframe.to_string(),
            object_to_manipulate,
            task_complete,
        }
    }
}

/// A chat request as the server understood it.
#[derive(Debug, Clone)]
pub struct ObservedRequest {
    /// 0 for the first chat request (preloads are not counted).
    pub index: usize,
    pub protocol: Protocol,
    pub path: String,
    pub model: String,
    pub system: String,
    pub user_text: String,
    /// `(width, height)` of each attached image after decoding it as PNG.
    pub image_sizes: Vec<(u32, u32)>,
    /// The schema's enum when the request carries a constraint the server honours; `None` when
    /// the server would answer unconstrained.
    pub enum_names: Option<Vec<String>>,
    /// Thinking disabled (`think: false` / `enable_thinking: false` / `reasoning_effort: "none"`).
    pub thinking_off: bool,
    /// Deviations from the documented request shape (the server answered 400 when not empty).
    pub shape_errors: Vec<String>,
    /// Ollama preload (empty `messages`).
    pub preload: bool,
    pub body: Value,
}

impl ObservedRequest {
    /// The planner context sent by the gateway, parsed back.
    pub fn planner_context(&self) -> Option<PlannerContext> {
        parse_user_context(&self.user_text)
    }
    pub fn instruction(&self) -> Option<&str> {
        parse_user_instruction(&self.user_text)
    }
}

type Callback = dyn Fn(&ObservedRequest) -> Behaviour + Send + Sync;

/// How the server picks its answers.
#[derive(Clone)]
pub enum Policy {
    /// Always the first name of the request's enum.
    FirstKeyframe,
    /// Walk through these `(keyframe, object_to_manipulate)` steps: stay on a step until the
    /// context reports it succeeded, then move on; after the last, answer it with `task_complete`.
    Sequence(Arc<Mutex<SequenceState>>),
    /// The i-th chat request gets the i-th behaviour; the last one repeats.
    Script(Arc<Vec<Behaviour>>),
    Callback(Arc<Callback>),
}

/// Progress of a [`Policy::Sequence`].
#[derive(Debug)]
pub struct SequenceState {
    steps: Vec<(String, bool)>,
    cursor: usize,
}

impl Policy {
    pub fn sequence<S: Into<String>>(steps: impl IntoIterator<Item = (S, bool)>) -> Policy {
        let steps = steps.into_iter().map(|(s, o)| (s.into(), o)).collect();
        Policy::Sequence(Arc::new(Mutex::new(SequenceState { steps, cursor: 0 })))
    }
    pub fn script(behaviours: impl IntoIterator<Item = Behaviour>) -> Policy {
        Policy::Script(Arc::new(behaviours.into_iter().collect()))
    }
    pub fn callback(f: impl Fn(&ObservedRequest) -> Behaviour + Send + Sync + 'static) -> Policy {
        Policy::Callback(Arc::new(f))
    }

    /// A server that hangs: from the `at_request`-th chat request on, every request received within `stall` of
    /// that one is answered (by `inner`) only when the stall is over; later requests are answered at once.
    pub fn stalling(inner: Policy, at_request: usize, stall: Duration) -> Policy {
        let started: Mutex<Option<Instant>> = Mutex::new(None);
        Policy::callback(move |req| {
            let answer = inner.decide(req);
            if req.index < at_request {
                return answer;
            }
            let t0 = *started
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .get_or_insert_with(Instant::now);
            match (t0 + stall).checked_duration_since(Instant::now()) {
                Some(left) if !left.is_zero() => Behaviour::Delayed(left, Box::new(answer)),
                _ => answer,
            }
        })
    }

    /// The behaviour for one request.
    pub fn decide(&self, req: &ObservedRequest) -> Behaviour {
        match self {
            Policy::FirstKeyframe => {
                let name = req
                    .enum_names
                    .as_ref()
                    .and_then(|n| n.first())
                    .cloned()
                    .unwrap_or_else(|| "stand".into());
                Behaviour::Answer {
                    keyframe: name,
                    object_to_manipulate: false,
                    task_complete: false,
                }
            }
            Policy::Sequence(state) => {
                let mut s = state.lock().unwrap_or_else(|p| p.into_inner());
                if s.steps.is_empty() {
                    return Behaviour::Fault(Fault::EmptyAnswer);
                }
                if let Some(ctx) = req.planner_context() {
                    let current = s.steps.get(s.cursor).map(|(k, _)| k.clone());
                    if ctx.previous_succeeded
                        && ctx.previous_keyframe.is_some()
                        && ctx.previous_keyframe == current
                    {
                        s.cursor += 1;
                    }
                }
                let done = s.cursor >= s.steps.len();
                let (k, o) = s.steps[s.cursor.min(s.steps.len() - 1)].clone();
                Behaviour::Answer {
                    keyframe: k,
                    object_to_manipulate: o,
                    task_complete: done,
                }
            }
            Policy::Script(list) => list
                .get(req.index)
                .or(list.last())
                .cloned()
                .unwrap_or(Behaviour::Fault(Fault::EmptyAnswer)),
            Policy::Callback(f) => f(req),
        }
    }
}

/// Server settings.
#[derive(Clone)]
pub struct MockConfig {
    pub protocol: Protocol,
    pub policy: Policy,
    /// Reject (400) requests that leave thinking on.
    pub require_thinking_off: bool,
    /// When set, other model names get the server's "model not found" (404).
    pub model: Option<String>,
    /// Ollama: `false` models a model without the thinking capability, which answers 400
    /// "does not support thinking" to any `think` field (use with `require_thinking_off: false`).
    pub thinking_capable: bool,
}

impl MockConfig {
    pub fn new(protocol: Protocol, policy: Policy) -> MockConfig {
        MockConfig {
            protocol,
            policy,
            require_thinking_off: true,
            model: None,
            thinking_capable: true,
        }
    }
}

struct State {
    config: MockConfig,
    log: Mutex<Vec<ObservedRequest>>,
    chat_count: AtomicUsize,
}

/// A running server on 127.0.0.1 with its own thread and runtime; stops when dropped.
pub struct MockServer {
    addr: SocketAddr,
    state: Arc<State>,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl MockServer {
    pub fn start(config: MockConfig) -> std::io::Result<MockServer> {
        let listener = std::net::TcpListener::bind("127.0.0.1:0")?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let state = Arc::new(State {
            config,
            log: Mutex::new(Vec::new()),
            chat_count: AtomicUsize::new(0),
        });
        let (tx, mut rx) = tokio::sync::oneshot::channel::<()>();
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        let st = state.clone();
        let thread = std::thread::Builder::new().name("vlm-mock".into()).spawn(move || {
            runtime.block_on(async move {
                let Ok(listener) = tokio::net::TcpListener::from_std(listener) else { return };
                loop {
                    tokio::select! {
                        _ = &mut rx => break,
                        accepted = listener.accept() => {
                            let Ok((stream, _)) = accepted else { continue };
                            let st = st.clone();
                            tokio::spawn(async move {
                                let service = hyper::service::service_fn(move |req| handle(req, st.clone()));
                                let _ = hyper::server::conn::http1::Builder::new()
                                    .serve_connection(TokioIo::new(stream), service)
                                    .await;
                            });
                        }
                    }
                }
            });
            // Dropping the runtime here cancels stalled connections.
        })?;
        Ok(MockServer {
            addr,
            state,
            shutdown: Some(tx),
            thread: Some(thread),
        })
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// `http://127.0.0.1:PORT`.
    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// A `--planner` spec for this server.
    pub fn planner_spec(&self, model: &str) -> String {
        match self.state.config.protocol {
            Protocol::Ollama => format!("ollama:{}#{model}", self.url()),
            Protocol::OpenAi => format!("openai:{}#{model}", self.url()),
        }
    }

    /// Every request received so far, in order.
    pub fn requests(&self) -> Vec<ObservedRequest> {
        self.state
            .log
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }
}

impl Drop for MockServer {
    fn drop(&mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Response bodies, including broken ones.
enum MockBody {
    Full(Option<Bytes>),
    /// Chunked: these pieces, then the end.
    Chunks(VecDeque<Bytes>),
    /// This data, a pause (so hyper flushes what it has), then an error: hyper cuts the
    /// connection short of the Content-Length.
    CutAfter(Option<Bytes>, Pin<Box<tokio::time::Sleep>>),
    /// Never yields.
    Hang,
}

impl Body for MockBody {
    type Data = Bytes;
    type Error = std::io::Error;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, std::io::Error>>> {
        match self.get_mut() {
            MockBody::Full(b) => Poll::Ready(b.take().map(|d| Ok(Frame::data(d)))),
            MockBody::Chunks(q) => Poll::Ready(q.pop_front().map(|d| Ok(Frame::data(d)))),
            MockBody::CutAfter(b, pause) => match b.take() {
                Some(d) => Poll::Ready(Some(Ok(Frame::data(d)))),
                None => pause.as_mut().poll(cx).map(|()| {
                    Some(Err(std::io::Error::new(
                        std::io::ErrorKind::ConnectionAborted,
                        "cut on purpose",
                    )))
                }),
            },
            // Never woken: the connection stays open with no body until the server stops.
            MockBody::Hang => Poll::Pending,
        }
    }

    fn is_end_stream(&self) -> bool {
        matches!(self, MockBody::Full(None))
    }

    fn size_hint(&self) -> SizeHint {
        match self {
            MockBody::Full(Some(b)) => SizeHint::with_exact(b.len() as u64),
            MockBody::Full(None) => SizeHint::with_exact(0),
            _ => SizeHint::default(),
        }
    }
}

fn json_response(status: StatusCode, body: &Value) -> Response<MockBody> {
    let bytes = Bytes::from(serde_json::to_vec(body).unwrap_or_default());
    Response::builder()
        .status(status)
        .header(header::CONTENT_TYPE, "application/json; charset=utf-8")
        .body(MockBody::Full(Some(bytes)))
        .unwrap_or_else(|_| Response::new(MockBody::Full(None)))
}

fn error_response(protocol: Protocol, status: StatusCode, message: &str) -> Response<MockBody> {
    let body = match protocol {
        Protocol::Ollama => json!({"error": message}),
        Protocol::OpenAi => json!({"error": {
            "message": message,
            "type": if status.is_server_error() { "server_error" } else { "invalid_request_error" },
            "code": status.as_u16()
        }}),
    };
    json_response(status, &body)
}

async fn handle(
    req: hyper::Request<Incoming>,
    st: Arc<State>,
) -> Result<Response<MockBody>, Infallible> {
    let protocol = st.config.protocol;
    let path = req.uri().path().to_string();
    let expected_path = match protocol {
        Protocol::Ollama => "/api/chat",
        Protocol::OpenAi => "/v1/chat/completions",
    };
    if path != expected_path {
        return Ok(error_response(
            protocol,
            StatusCode::NOT_FOUND,
            &format!("404 page not found: {path}"),
        ));
    }
    if req.method() != Method::POST {
        return Ok(error_response(
            protocol,
            StatusCode::METHOD_NOT_ALLOWED,
            "method not allowed",
        ));
    }
    let json_content = req
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/json"));
    let body = match req.into_body().collect().await {
        Ok(b) => b.to_bytes(),
        Err(_) => {
            return Ok(error_response(
                protocol,
                StatusCode::BAD_REQUEST,
                "cannot read the request body",
            ))
        }
    };
    let value: Value = match serde_json::from_slice(&body) {
        Ok(v) => v,
        Err(e) => {
            return Ok(error_response(
                protocol,
                StatusCode::BAD_REQUEST,
                &format!("invalid JSON: {e}"),
            ))
        }
    };
    let mut observed = match protocol {
        Protocol::Ollama => observe_ollama(&value, st.config.require_thinking_off),
        Protocol::OpenAi => observe_openai(&value, st.config.require_thinking_off),
    };
    observed.path = path;
    if !json_content {
        observed
            .shape_errors
            .push("Content-Type is not application/json".into());
    }
    if let Some(m) = &st.config.model {
        if &observed.model != m && observed.shape_errors.is_empty() {
            let model = observed.model.clone();
            record(&st, observed);
            let msg = format!("model '{model}' not found");
            return Ok(error_response(protocol, StatusCode::NOT_FOUND, &msg));
        }
    }
    if protocol == Protocol::Ollama && !st.config.thinking_capable && value.get("think").is_some() {
        let msg = format!("\"{}\" does not support thinking", observed.model);
        record(&st, observed);
        return Ok(error_response(protocol, StatusCode::BAD_REQUEST, &msg));
    }
    if !observed.shape_errors.is_empty() {
        let msg = observed.shape_errors.join("; ");
        record(&st, observed);
        return Ok(error_response(protocol, StatusCode::BAD_REQUEST, &msg));
    }
    if observed.preload {
        let model = observed.model.clone();
        record(&st, observed);
        return Ok(json_response(
            StatusCode::OK,
            &json!({"model": model, "created_at": rfc3339_now(), "message": {"role": "assistant", "content": ""},
                    "done_reason": "load", "done": true}),
        ));
    }
    observed.index = st.chat_count.fetch_add(1, Ordering::SeqCst);
    let behaviour = st.config.policy.decide(&observed);
    let started = Instant::now();
    let unconstrained = observed.enum_names.is_none();
    let model = observed.model.clone();
    record(&st, observed);
    Ok(respond(protocol, &model, behaviour, unconstrained, started).await)
}

fn record(st: &State, observed: ObservedRequest) {
    st.log
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .push(observed);
}

fn decision_json(keyframe: &str, object_to_manipulate: bool, task_complete: bool) -> String {
    json!({"keyframe": keyframe, "object_to_manipulate": object_to_manipulate, "task_complete": task_complete}).to_string()
}

async fn respond(
    protocol: Protocol,
    model: &str,
    behaviour: Behaviour,
    unconstrained: bool,
    started: Instant,
) -> Response<MockBody> {
    let mut behaviour = behaviour;
    while let Behaviour::Delayed(d, inner) = behaviour {
        tokio::time::sleep(d).await;
        behaviour = *inner;
    }
    let (content, stop) = match behaviour {
        Behaviour::Answer {
            keyframe,
            object_to_manipulate,
            task_complete,
        } => {
            let d = decision_json(&keyframe, object_to_manipulate, task_complete);
            // Without a constraint a chat model wraps its JSON in prose.
            let c = if unconstrained {
                format!("Sure! Here is the next keyframe:\n```json\n{d}\n```")
            } else {
                d
            };
            (c, "stop")
        }
        Behaviour::Content(c) => (c, "stop"),
        Behaviour::Delayed(..) => unreachable!("delays are waited out above"),
        Behaviour::Fault(fault) => match fault {
            Fault::Stall(d) => {
                tokio::time::sleep(d).await;
                (decision_json("stand", false, false), "stop")
            }
            Fault::Status500 => {
                return error_response(
                    protocol,
                    StatusCode::INTERNAL_SERVER_ERROR,
                    "llm server error",
                )
            }
            Fault::Status503 => {
                return error_response(
                    protocol,
                    StatusCode::SERVICE_UNAVAILABLE,
                    "server busy, please try again. maximum pending requests exceeded",
                )
            }
            Fault::TruncatedBody => {
                let full = envelope(
                    protocol,
                    model,
                    &decision_json("stand", false, false),
                    "stop",
                    started,
                );
                let bytes = serde_json::to_vec(&full).unwrap_or_default();
                let half = Bytes::copy_from_slice(&bytes[..bytes.len() / 2]);
                return Response::builder()
                    .status(StatusCode::OK)
                    .header(header::CONTENT_TYPE, "application/json; charset=utf-8")
                    .header(header::CONTENT_LENGTH, bytes.len())
                    .body(MockBody::CutAfter(
                        Some(half),
                        Box::pin(tokio::time::sleep(Duration::from_millis(50))),
                    ))
                    .unwrap_or_else(|_| Response::new(MockBody::Full(None)));
            }
            Fault::TruncatedAnswer => ("{\"keyframe\": \"walk_to_b".to_string(), "length"),
            Fault::Oversized(n) => (padded_answer(n), "stop"),
            Fault::OversizedChunked(n) => {
                let full = envelope(protocol, model, &padded_answer(n), "stop", started);
                let bytes = Bytes::from(serde_json::to_vec(&full).unwrap_or_default());
                let chunks: VecDeque<Bytes> = (0..bytes.len())
                    .step_by(16 * 1024)
                    .map(|i| bytes.slice(i..(i + 16 * 1024).min(bytes.len())))
                    .collect();
                return Response::builder()
                    .status(StatusCode::OK)
                    .header(header::CONTENT_TYPE, "application/json; charset=utf-8")
                    .body(MockBody::Chunks(chunks))
                    .unwrap_or_else(|_| Response::new(MockBody::Full(None)));
            }
            Fault::HeadersThenNothing => {
                return Response::builder()
                    .status(StatusCode::OK)
                    .header(header::CONTENT_TYPE, "application/json; charset=utf-8")
                    .header(header::CONTENT_LENGTH, 400)
                    .body(MockBody::Hang)
                    .unwrap_or_else(|_| Response::new(MockBody::Full(None)));
            }
            Fault::OutOfEnum => (decision_json("do_a_backflip", false, false), "stop"),
            Fault::MalformedBody => {
                return Response::builder()
                    .status(StatusCode::OK)
                    .header(header::CONTENT_TYPE, "text/html")
                    .body(MockBody::Full(Some(Bytes::from_static(
                        b"<html><body>Bad Gateway</body></html>",
                    ))))
                    .unwrap_or_else(|_| Response::new(MockBody::Full(None)));
            }
            Fault::MalformedAnswer => (
                "The robot should crouch and pick up the box.".to_string(),
                "stop",
            ),
            Fault::EmptyAnswer => (String::new(), "stop"),
        },
    };
    json_response(
        StatusCode::OK,
        &envelope(protocol, model, &content, stop, started),
    )
}

/// A valid decision padded with JSON whitespace to about `n` bytes: valid, only too big.
fn padded_answer(n: usize) -> String {
    let d = decision_json("stand", false, false);
    let mut s = String::with_capacity(n.max(d.len()));
    s.push_str(&d[..d.len() - 1]);
    s.extend(std::iter::repeat_n(' ', n.saturating_sub(d.len())));
    s.push('}');
    s
}

/// The server's reply object around the assistant content.
fn envelope(protocol: Protocol, model: &str, content: &str, stop: &str, started: Instant) -> Value {
    let elapsed_ns = started.elapsed().as_nanos() as u64;
    let eval_count = (content.len() / 4).max(1) as u64;
    match protocol {
        Protocol::Ollama => json!({
            "model": model,
            "created_at": rfc3339_now(),
            "message": {"role": "assistant", "content": content},
            "done_reason": stop,
            "done": true,
            "total_duration": elapsed_ns + 1_000,
            "load_duration": 1_000u64,
            "prompt_eval_count": 512,
            "prompt_eval_duration": elapsed_ns / 2,
            "eval_count": eval_count,
            "eval_duration": elapsed_ns / 2,
        }),
        Protocol::OpenAi => {
            let created = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            let ms = elapsed_ns as f64 / 1e6;
            json!({
                "id": format!("chatcmpl-{created}"),
                "object": "chat.completion",
                "created": created,
                "model": model,
                "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": stop}],
                "usage": {"prompt_tokens": 512, "completion_tokens": eval_count, "total_tokens": 512 + eval_count},
                "timings": {"prompt_n": 512, "prompt_ms": ms / 2.0, "predicted_n": eval_count, "predicted_ms": ms / 2.0}
            })
        }
    }
}

/// UTC now as `YYYY-MM-DDTHH:MM:SS.nnnnnnnnnZ`, as Ollama writes `created_at`.
fn rfc3339_now() -> String {
    let d = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default();
    let secs = d.as_secs() as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{:09}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60,
        d.subsec_nanos()
    )
}

fn blank(protocol: Protocol, body: &Value) -> ObservedRequest {
    ObservedRequest {
        index: 0,
        protocol,
        path: String::new(),
        model: String::new(),
        system: String::new(),
        user_text: String::new(),
        image_sizes: Vec::new(),
        enum_names: None,
        thinking_off: false,
        shape_errors: Vec::new(),
        preload: false,
        body: body.clone(),
    }
}

/// Checks the decision schema's shape and returns its enum.
fn check_schema(schema: &Value, errors: &mut Vec<String>) -> Option<Vec<String>> {
    let before = errors.len();
    if schema["type"] != "object" {
        errors.push("schema: type must be \"object\"".into());
    }
    if schema["additionalProperties"] != false {
        errors.push("schema: additionalProperties must be false".into());
    }
    let props = schema["properties"].as_object();
    if props.map(|p| p.len()) != Some(3) {
        errors.push(
            "schema: properties must be exactly keyframe, object_to_manipulate, task_complete"
                .into(),
        );
    }
    let required: Vec<&str> = schema["required"]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default();
    for key in ["keyframe", "object_to_manipulate", "task_complete"] {
        if !required.contains(&key) {
            errors.push(format!("schema: {key} must be required"));
        }
    }
    for key in ["object_to_manipulate", "task_complete"] {
        if schema["properties"][key]["type"] != "boolean" {
            errors.push(format!("schema: {key} must be a boolean"));
        }
    }
    let kf = &schema["properties"]["keyframe"];
    if kf["type"] != "string" {
        errors.push("schema: keyframe must be a string".into());
    }
    let names: Option<Vec<String>> = kf["enum"].as_array().map(|a| {
        a.iter()
            .filter_map(|v| v.as_str().map(str::to_string))
            .collect()
    });
    match &names {
        Some(n) if !n.is_empty() && n.len() == kf["enum"].as_array().map_or(0, Vec::len) => {}
        _ => errors.push("schema: keyframe must have a non-empty string enum".into()),
    }
    if errors.len() == before {
        names
    } else {
        None
    }
}

/// Decodes one base64 PNG; returns its size.
fn check_png(b64: &str, what: &str, errors: &mut Vec<String>) -> Option<(u32, u32)> {
    let bytes = match base64::engine::general_purpose::STANDARD.decode(b64) {
        Ok(b) => b,
        Err(e) => {
            errors.push(format!("{what}: invalid base64: {e}"));
            return None;
        }
    };
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = match decoder.read_info() {
        Ok(r) => r,
        Err(e) => {
            errors.push(format!("{what}: not a PNG: {e}"));
            return None;
        }
    };
    let Some(size) = reader.output_buffer_size() else {
        errors.push(format!("{what}: PNG too large"));
        return None;
    };
    let mut buf = vec![0; size];
    match reader.next_frame(&mut buf) {
        Ok(info) => Some((info.width, info.height)),
        Err(e) => {
            errors.push(format!("{what}: PNG does not decode: {e}"));
            None
        }
    }
}

fn check_messages_roles(messages: &[Value], errors: &mut Vec<String>) {
    let roles: Vec<&str> = messages
        .iter()
        .map(|m| m["role"].as_str().unwrap_or(""))
        .collect();
    if roles != ["system", "user"] {
        errors.push(format!("messages must be [system, user], got {roles:?}"));
    }
}

fn observe_ollama(body: &Value, require_thinking_off: bool) -> ObservedRequest {
    let mut o = blank(Protocol::Ollama, body);
    let e = &mut o.shape_errors;
    match body["model"].as_str() {
        Some(m) if !m.is_empty() => o.model = m.to_string(),
        _ => e.push("model is required".into()),
    }
    let Some(messages) = body["messages"].as_array() else {
        e.push("messages must be an array".into());
        return o;
    };
    if messages.is_empty() {
        // Preload: only model and keep_alive make sense.
        o.preload = true;
        return o;
    }
    if body["stream"] != false {
        e.push("stream must be false (the default is a ndjson stream)".into());
    }
    check_messages_roles(messages, e);
    for (i, m) in messages.iter().enumerate() {
        let Some(content) = m["content"].as_str() else {
            e.push(format!("messages[{i}].content must be a string (image_url parts are not accepted on /api/chat)"));
            continue;
        };
        match m["role"].as_str() {
            Some("system") => o.system = content.to_string(),
            Some("user") => o.user_text = content.to_string(),
            _ => {}
        }
        match m.get("images") {
            None => {}
            Some(Value::Array(images)) if !images.is_empty() => {
                for (j, img) in images.iter().enumerate() {
                    let what = format!("messages[{i}].images[{j}]");
                    match img.as_str() {
                        Some(s) if s.starts_with("data:") => {
                            e.push(format!("{what}: raw base64 expected, not a data: URI"))
                        }
                        Some(s) => {
                            if let Some(size) = check_png(s, &what, e) {
                                o.image_sizes.push(size);
                            }
                        }
                        None => e.push(format!("{what} must be a base64 string")),
                    }
                }
            }
            Some(_) => e.push(format!(
                "messages[{i}].images must be a non-empty array of strings when present"
            )),
        }
    }
    match &body["format"] {
        Value::Object(_) => o.enum_names = check_schema(&body["format"], e),
        Value::Null => {}
        Value::String(s) if s == "json" => {}
        Value::String(_) => e.push("format must be a JSON schema object, not a string".into()),
        _ => e.push("format must be \"json\" or a JSON schema object".into()),
    }
    o.thinking_off = body["think"] == false;
    if require_thinking_off && !o.thinking_off {
        e.push("think must be false for this thinking model".into());
    }
    if let Some(k) = body.get("keep_alive") {
        if !(k.is_i64() || k.is_string()) {
            e.push("keep_alive must be a duration string or a number of seconds".into());
        }
    }
    if let Some(opts) = body.get("options") {
        for (key, ok) in [
            (
                "temperature",
                opts.get("temperature").is_none_or(Value::is_number),
            ),
            ("seed", opts.get("seed").is_none_or(Value::is_i64)),
            ("num_ctx", opts.get("num_ctx").is_none_or(Value::is_u64)),
            (
                "num_predict",
                opts.get("num_predict").is_none_or(Value::is_i64),
            ),
        ] {
            if !ok {
                e.push(format!("options.{key} has the wrong type"));
            }
        }
    }
    o
}

fn observe_openai(body: &Value, require_thinking_off: bool) -> ObservedRequest {
    let mut o = blank(Protocol::OpenAi, body);
    let e = &mut o.shape_errors;
    match body["model"].as_str() {
        Some(m) if !m.is_empty() => o.model = m.to_string(),
        _ => e.push("model is required".into()),
    }
    if body.get("stream").is_some_and(|s| s != false) {
        e.push("stream must be false".into());
    }
    let Some(messages) = body["messages"].as_array() else {
        e.push("messages must be an array".into());
        return o;
    };
    check_messages_roles(messages, e);
    for (i, m) in messages.iter().enumerate() {
        let mut text = String::new();
        match &m["content"] {
            Value::String(s) => text.push_str(s),
            Value::Array(parts) => {
                for (j, p) in parts.iter().enumerate() {
                    let what = format!("messages[{i}].content[{j}]");
                    match p["type"].as_str() {
                        Some("text") => text.push_str(p["text"].as_str().unwrap_or("")),
                        Some("image_url") => match p["image_url"]["url"].as_str() {
                            Some(url) => match url.strip_prefix("data:image/png;base64,") {
                                Some(b64) => {
                                    if let Some(size) = check_png(b64, &what, e) {
                                        o.image_sizes.push(size);
                                    }
                                }
                                None => {
                                    e.push(format!("{what}: expected a data:image/png;base64 URI"))
                                }
                            },
                            None => e.push(format!("{what}: image_url.url must be a string")),
                        },
                        _ => e.push(format!("{what}: unknown content part type")),
                    }
                }
            }
            _ => e.push(format!(
                "messages[{i}].content must be a string or an array of parts"
            )),
        }
        match m["role"].as_str() {
            Some("system") => o.system = text,
            Some("user") => o.user_text = text,
            _ => {}
        }
    }
    // The nested form and vLLM's structured_outputs constrain; llama.cpp ignores the flat form.
    let rf = &body["response_format"];
    let so = &body["structured_outputs"];
    match (rf["type"].as_str(), so.is_object()) {
        (Some(_), true) => e.push(
            "response_format and structured_outputs are both set (one constraint per request)"
                .into(),
        ),
        (Some("json_schema"), false) if rf["json_schema"].is_object() => {
            let js = &rf["json_schema"];
            if !js["name"].is_string() {
                e.push("response_format.json_schema.name must be a string".into());
            }
            if js["strict"] != true {
                e.push("response_format.json_schema.strict must be true".into());
            }
            o.enum_names = check_schema(&js["schema"], e);
        }
        (Some("json_schema"), false) => {} // flat form: silently unconstrained, status 200
        (Some(other), false) => {
            e.push(format!("response_format.type {other:?} is not json_schema"))
        }
        (None, true) => o.enum_names = check_schema(&so["json"], e),
        (None, false) => {}
    }
    o.thinking_off = body["chat_template_kwargs"]["enable_thinking"] == false
        || body["reasoning_effort"] == "none";
    if require_thinking_off && !o.thinking_off {
        e.push("thinking must be off: chat_template_kwargs.enable_thinking false or reasoning_effort \"none\"".into());
    }
    if !body["max_tokens"].is_u64() && !body["max_completion_tokens"].is_u64() {
        e.push("max_tokens must be set (unbounded generation with thinking off can emit endless whitespace)".into());
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_timestamps_have_the_documented_layout() {
        let s = rfc3339_now();
        assert_eq!(s.len(), 30, "{s}");
        assert_eq!(&s[4..5], "-");
        assert_eq!(&s[10..11], "T");
        assert!(s.ends_with('Z'));
        let year: i32 = s[..4].parse().unwrap();
        assert!(year >= 2024);
    }

    #[test]
    fn a_padded_answer_is_still_a_valid_decision() {
        let s = padded_answer(10_000);
        assert!(s.len() >= 10_000);
        let names = vec!["stand".to_string()];
        assert!(crate::reply::validate_reply(&s, &names).is_ok());
    }

    #[test]
    fn the_flat_response_format_is_accepted_but_unconstrained_like_llama_cpp() {
        let body = json!({
            "model": "m", "max_tokens": 10, "reasoning_effort": "none",
            "messages": [{"role": "system", "content": "s"}, {"role": "user", "content": "u"}],
            "response_format": {"type": "json_schema", "schema": crate::library::decision_schema(&["a".into()])}
        });
        let o = observe_openai(&body, true);
        assert!(o.shape_errors.is_empty(), "{:?}", o.shape_errors);
        assert_eq!(o.enum_names, None);
    }

    #[test]
    fn an_ollama_request_with_a_stringified_schema_or_a_data_uri_image_is_rejected() {
        let body = json!({
            "model": "m", "stream": false, "think": false,
            "format": "{\"type\":\"object\"}",
            "messages": [{"role": "system", "content": "s"}, {"role": "user", "content": "u", "images": ["data:image/png;base64,AAAA"]}]
        });
        let o = observe_ollama(&body, true);
        assert!(
            o.shape_errors.iter().any(|e| e.contains("not a string")),
            "{:?}",
            o.shape_errors
        );
        assert!(
            o.shape_errors.iter().any(|e| e.contains("data: URI")),
            "{:?}",
            o.shape_errors
        );
    }

    #[test]
    fn a_sequence_policy_advances_only_after_success_and_then_reports_completion() {
        let p = Policy::sequence([("walk", false), ("lift", true)]);
        let ask = |prev: Option<&str>, ok: bool| {
            let ctx = PlannerContext {
                previous_keyframe: prev.map(str::to_string),
                previous_finished: prev.is_some(),
                previous_succeeded: ok,
                ..Default::default()
            };
            let req = crate::request::PlannerRequest {
                instruction: "i".into(),
                context: ctx,
                image: None,
            };
            let mut o = blank(Protocol::Ollama, &Value::Null);
            o.user_text = crate::request::user_text(&req);
            p.decide(&o)
        };
        assert_eq!(ask(None, false), Behaviour::answer("walk", false, false));
        assert_eq!(
            ask(Some("walk"), false),
            Behaviour::answer("walk", false, false)
        );
        assert_eq!(
            ask(Some("walk"), true),
            Behaviour::answer("lift", true, false)
        );
        assert_eq!(
            ask(Some("lift"), true),
            Behaviour::answer("lift", true, true)
        );
    }
}
