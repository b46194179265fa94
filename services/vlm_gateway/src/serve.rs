//! `vlm_gateway serve`: the bus side of the gateway.
//!
//! The executive publishes a `VlmRequest` (instruction + its planner context as JSON); this loop attaches the latest
//! camera frame, checks that the context is a [`PlannerContext`] (the model reads that JSON), asks the server through
//! [`Gateway::choose`] and publishes a `VlmReply`. Only validated choices carry `status::OK`; every failure is a typed
//! status with the error text.
//!
//! Requests are served one at a time on a tokio runtime while the bus thread keeps receiving (iceoryx2 ports stay on
//! the thread that made them): a stalled server delays the queue only until the gateway's own timeouts end the
//! request, and a request that outlives them by [`ServeOptions::watchdog_slack`] is aborted here.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ipc_schemas::{status, CameraFrame, Text, VlmReply, VlmRequest};
use kino_bus::{Bus, BusError, Publisher, Subscriber};

use crate::gateway::{AttemptError, Gateway, GatewayError, SelfTestReport, VlmTiming};
use crate::http::HttpError;
use crate::reply::Choice;
use crate::request::{PlannerContext, PlannerRequest, RgbImage};

/// Why the serve loop could not run.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("bus: {0}")]
    Bus(#[from] BusError),
    #[error("gateway: {0}")]
    Gateway(#[from] GatewayError),
    #[error("cannot start the async runtime: {0}")]
    Runtime(String),
}

/// Settings of the serve loop (the HTTP limits are the gateway's).
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// Bus polling period while idle or waiting for the server.
    pub poll: Duration,
    /// Requests held while one is in flight; more are answered `UNAVAILABLE` at once.
    pub max_queue: usize,
    /// A request still running this long after the gateway's total timeout is aborted and answered `TIMEOUT`.
    pub watchdog_slack: Duration,
    /// A camera frame older than this is not attached (a camera that stopped must not show an old scene).
    pub max_image_age: Duration,
}

impl Default for ServeOptions {
    fn default() -> Self {
        Self {
            poll: Duration::from_millis(1),
            max_queue: 8,
            watchdog_slack: Duration::from_secs(2),
            max_image_age: Duration::from_secs(5),
        }
    }
}

/// Counts of what the loop did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServeStats {
    pub requests: u64,
    pub ok: u64,
    pub failed: u64,
    pub rejected_busy: u64,
    pub with_image: u64,
}

/// The bus status of a failed request.
pub fn status_of(e: &GatewayError) -> u32 {
    match e {
        GatewayError::Failed { last, .. } => match last {
            AttemptError::Http(HttpError::Timeout { .. }) => status::TIMEOUT,
            AttemptError::Http(HttpError::TooLarge { .. }) => status::INVALID_REPLY,
            AttemptError::Http(_) | AttemptError::Status { .. } => status::UNAVAILABLE,
            AttemptError::Envelope(_) | AttemptError::Reply(_) => status::INVALID_REPLY,
        },
        GatewayError::Image(_) => status::INVALID_INPUT,
        GatewayError::SchemaNotEnforced(_) => status::INVALID_REPLY,
        GatewayError::Config(_) | GatewayError::Prompt(_) | GatewayError::Runtime(_) => {
            status::INTERNAL
        }
    }
}

/// `s` cut to at most `N` bytes on a character boundary (error texts are for people; a cut one beats none).
fn fit<const N: usize>(s: &str) -> Text<N> {
    let mut end = s.len().min(N);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    Text::new(&s[..end]).unwrap_or_default()
}

fn micros(d: Duration) -> u64 {
    d.as_micros().min(u64::MAX as u128) as u64
}

/// A failure reply.
pub fn error_reply(request_id: u64, code: u32, message: &str, latency: Duration) -> VlmReply {
    VlmReply {
        request_id,
        status: code,
        error: fit(message),
        latency_us: micros(latency),
        ..Default::default()
    }
}

/// The reply for a validated choice. A name that does not fit the message is refused, never cut.
pub fn choice_reply(
    request_id: u64,
    choice: &Choice,
    timing: &VlmTiming,
    latency: Duration,
) -> VlmReply {
    let Ok(keyframe) = Text::<64>::new(&choice.keyframe) else {
        return error_reply(
            request_id,
            status::INVALID_REPLY,
            &format!(
                "keyframe name {:?} is longer than the reply's 64 bytes",
                choice.keyframe
            ),
            latency,
        );
    };
    VlmReply {
        request_id,
        status: status::OK,
        keyframe_index: u32::try_from(choice.keyframe_index).unwrap_or(u32::MAX),
        keyframe,
        object_to_manipulate: choice.object_to_manipulate as u8,
        task_complete: choice.task_complete as u8,
        latency_us: micros(latency),
        model_us: timing.server.total.map(micros).unwrap_or(0),
        ..Default::default()
    }
}

/// The planner request of a bus request, or the reason it cannot be one.
pub fn planner_request(
    req: &VlmRequest,
    image: Option<RgbImage>,
) -> Result<PlannerRequest, String> {
    let instruction = req
        .instruction
        .as_str()
        .ok_or("the instruction is not valid UTF-8 text")?;
    if instruction.trim().is_empty() {
        return Err("the instruction is empty".into());
    }
    let json = req
        .context_json
        .as_str()
        .ok_or("the planner context is not valid UTF-8 text")?;
    let context: PlannerContext = serde_json::from_str(json)
        .map_err(|e| format!("the planner context is not the executive's JSON: {e}"))?;
    Ok(PlannerRequest {
        instruction: instruction.to_string(),
        context,
        image,
    })
}

/// The latest camera frame as an image (None for an empty or inconsistent frame).
pub fn frame_image(frame: &CameraFrame) -> Option<RgbImage> {
    let n = (frame.width as usize)
        .checked_mul(frame.height as usize)?
        .checked_mul(3)?;
    if n == 0 || n > frame.data.len() {
        return None;
    }
    Some(RgbImage {
        width: frame.width,
        height: frame.height,
        data: frame.pixels().to_vec(),
    })
}

type Outcome = Result<(Choice, VlmTiming), GatewayError>;

struct InFlight {
    request_id: u64,
    received: Instant,
    handle: tokio::task::JoinHandle<Outcome>,
}

/// The gateway on the bus.
pub struct Server {
    gateway: Gateway,
    runtime: tokio::runtime::Runtime,
    options: ServeOptions,
    requests: Subscriber<VlmRequest>,
    replies: Publisher<VlmReply>,
    camera: Subscriber<CameraFrame>,
    /// The newest third-person frame: the head camera shares the topic, and the planner is shown the scene view.
    scene: Option<Box<CameraFrame>>,
    stats: ServeStats,
}

impl Server {
    pub fn new(bus: &Bus, gateway: Gateway, options: ServeOptions) -> Result<Self, ServeError> {
        // One worker: requests are served one at a time; the worker only drives HTTP and timers.
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("vlm-gateway-io")
            .enable_all()
            .build()
            .map_err(|e| ServeError::Runtime(e.to_string()))?;
        Ok(Self {
            gateway,
            runtime,
            options,
            requests: bus.subscriber()?,
            replies: bus.publisher()?,
            camera: bus.subscriber()?,
            scene: None,
            stats: ServeStats::default(),
        })
    }

    /// Takes the camera frames that arrived, keeping the newest of the third-person camera.
    fn poll_camera(&mut self) {
        while let Ok(Some(f)) = self.camera.next() {
            if f.camera != ipc_schemas::camera_id::THIRD_PERSON {
                continue;
            }
            match &mut self.scene {
                Some(b) => **b = f,
                None => self.scene = Some(Box::new(f)),
            }
        }
    }

    pub fn gateway(&self) -> &Gateway {
        &self.gateway
    }

    pub fn stats(&self) -> ServeStats {
        self.stats
    }

    /// The start-up self-test (before the process reports ready).
    pub fn self_test(&self) -> Result<SelfTestReport, GatewayError> {
        self.runtime.block_on(self.gateway.self_test())
    }

    fn publish(&mut self, reply: &VlmReply) {
        if reply.status == status::OK {
            self.stats.ok += 1;
        } else {
            self.stats.failed += 1;
            tracing::warn!(
                request_id = reply.request_id,
                status = reply.status,
                error = reply.error.as_str().unwrap_or(""),
                "planner request failed"
            );
        }
        if let Err(e) = self.replies.publish(reply) {
            tracing::error!(error = %e, "cannot publish the VLM reply");
        }
    }

    /// Drains arrived requests into the queue; answers those beyond its bound at once.
    fn receive(&mut self, queue: &mut VecDeque<(VlmRequest, Instant)>) {
        loop {
            match self.requests.next() {
                Ok(Some(req)) => {
                    self.stats.requests += 1;
                    if queue.len() >= self.options.max_queue {
                        self.stats.rejected_busy += 1;
                        let r = error_reply(
                            req.request_id,
                            status::UNAVAILABLE,
                            &format!("gateway busy: {} requests already waiting", queue.len()),
                            Duration::ZERO,
                        );
                        self.publish(&r);
                    } else {
                        queue.push_back((req, Instant::now()));
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    // A peer's connection being torn down; the next poll receives again.
                    tracing::warn!(error = %e, "receiving VLM requests");
                    break;
                }
            }
        }
    }

    /// Starts the next request, or answers it at once when it cannot be sent.
    fn start(&mut self, req: VlmRequest, received: Instant) -> Option<InFlight> {
        self.poll_camera();
        let now = ipc_schemas::monotonic_ns();
        let image = self
            .scene
            .as_deref()
            .filter(|f| {
                u128::from(now.saturating_sub(f.header.stamp_ns))
                    <= self.options.max_image_age.as_nanos()
            })
            .and_then(frame_image);
        match planner_request(&req, image) {
            Ok(pr) => {
                if pr.image.is_some() {
                    self.stats.with_image += 1;
                }
                let gw = self.gateway.clone();
                let handle = self.runtime.spawn(async move { gw.choose(&pr).await });
                Some(InFlight {
                    request_id: req.request_id,
                    received,
                    handle,
                })
            }
            Err(msg) => {
                let r = error_reply(
                    req.request_id,
                    status::INVALID_INPUT,
                    &msg,
                    received.elapsed(),
                );
                self.publish(&r);
                None
            }
        }
    }

    /// Serves until `stop` is set.
    pub fn run(&mut self, stop: &AtomicBool) -> ServeStats {
        let mut queue: VecDeque<(VlmRequest, Instant)> = VecDeque::new();
        let mut inflight: Option<InFlight> = None;
        let watchdog = self.gateway.config().total_timeout + self.options.watchdog_slack;
        while !stop.load(Ordering::Relaxed) {
            self.poll_camera();
            self.receive(&mut queue);
            if let Some(f) = inflight.take() {
                if f.handle.is_finished() {
                    let reply = match self.runtime.block_on(f.handle) {
                        Ok(Ok((choice, timing))) => {
                            choice_reply(f.request_id, &choice, &timing, f.received.elapsed())
                        }
                        Ok(Err(e)) => error_reply(
                            f.request_id,
                            status_of(&e),
                            &e.to_string(),
                            f.received.elapsed(),
                        ),
                        Err(e) => error_reply(
                            f.request_id,
                            status::INTERNAL,
                            &format!("the request task failed: {e}"),
                            f.received.elapsed(),
                        ),
                    };
                    self.publish(&reply);
                } else if f.received.elapsed() > watchdog {
                    f.handle.abort();
                    let r = error_reply(
                        f.request_id,
                        status::TIMEOUT,
                        &format!("no decision within {watchdog:?} (aborted by the serve loop)"),
                        f.received.elapsed(),
                    );
                    self.publish(&r);
                } else {
                    inflight = Some(f);
                }
            }
            while inflight.is_none() {
                let Some((req, received)) = queue.pop_front() else {
                    break;
                };
                inflight = self.start(req, received);
            }
            std::thread::sleep(self.options.poll);
        }
        if let Some(f) = inflight {
            f.handle.abort();
        }
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reply::ReplyError;

    #[test]
    fn the_executive_context_reaches_the_model_unchanged() {
        let ctx = PlannerContext {
            previous_keyframe: Some("walk_to_box".into()),
            previous_finished: true,
            robot_root: ipc_schemas::Pose2::new(1.0, 2.0, 0.5),
            robot_root_z: 0.78,
            robot_root_quat: [0.9689, 0.0, 0.0, 0.2474],
            object: Some([3.0, 1.0, 0.2, std::f64::consts::PI]),
            target_object: Some([2.5, 1.0, 0.2, 0.0]),
            goal_errors: Some(ipc_schemas::GoalErrors {
                root_m: 0.4,
                joint_rmse_rad: 0.1,
                object_m: None,
            }),
            ..Default::default()
        };
        let mut req = VlmRequest::default();
        req.instruction.set("pick up the box").unwrap();
        req.context_json
            .set(&serde_json::to_string(&ctx).unwrap())
            .unwrap();
        assert_eq!(planner_request(&req, None).unwrap().context, ctx);
    }

    #[test]
    fn a_request_with_a_foreign_context_or_no_instruction_is_refused_with_the_reason() {
        let mut req = VlmRequest::default();
        req.instruction.set("pick up the box").unwrap();
        req.context_json.set("{\"previous_keyframe\": 3}").unwrap();
        let e = planner_request(&req, None).unwrap_err();
        assert!(e.contains("not the executive's JSON"), "{e}");
        let ok = serde_json::to_string(&PlannerContext::default()).unwrap();
        req.context_json.set(&ok).unwrap();
        let pr = planner_request(&req, None).unwrap();
        assert_eq!(pr.instruction, "pick up the box");
        req.instruction.set("  ").unwrap();
        assert!(planner_request(&req, None).unwrap_err().contains("empty"));
    }

    #[test]
    fn timeouts_transport_failures_and_invalid_answers_get_distinct_statuses() {
        let failed = |last: AttemptError| GatewayError::Failed { attempts: 1, last };
        assert_eq!(
            status_of(&failed(
                HttpError::Timeout {
                    phase: crate::http::Phase::Body
                }
                .into()
            )),
            status::TIMEOUT
        );
        assert_eq!(
            status_of(&failed(
                HttpError::Connect {
                    addr: "a".into(),
                    message: "refused".into()
                }
                .into()
            )),
            status::UNAVAILABLE
        );
        assert_eq!(
            status_of(&failed(AttemptError::Status {
                status: 503,
                message: String::new()
            })),
            status::UNAVAILABLE
        );
        assert_eq!(
            status_of(&failed(ReplyError::Empty.into())),
            status::INVALID_REPLY
        );
        assert_eq!(
            status_of(&failed(
                HttpError::TooLarge {
                    limit: 1,
                    declared: None
                }
                .into()
            )),
            status::INVALID_REPLY
        );
    }

    #[test]
    fn a_long_error_text_is_cut_on_a_character_boundary_and_a_long_name_is_refused() {
        let msg = "é".repeat(200); // 400 bytes
        let r = error_reply(7, status::TIMEOUT, &msg, Duration::from_millis(3));
        let text = r.error.as_str().unwrap();
        assert!(text.len() <= 256 && text.chars().all(|c| c == 'é'));
        assert_eq!(
            (r.request_id, r.status, r.latency_us),
            (7, status::TIMEOUT, 3000)
        );
        let long = Choice {
            keyframe: "k".repeat(65),
            keyframe_index: 0,
            object_to_manipulate: false,
            task_complete: false,
        };
        let r = choice_reply(8, &long, &VlmTiming::default(), Duration::ZERO);
        assert_eq!(r.status, status::INVALID_REPLY);
        assert_eq!(r.keyframe.as_str(), Some(""));
    }

    #[test]
    fn an_empty_or_oversized_camera_frame_gives_no_image() {
        let mut f = CameraFrame::default();
        assert!(frame_image(&f).is_none());
        f.width = 4;
        f.height = 2;
        let img = frame_image(&f).unwrap();
        assert_eq!((img.width, img.height, img.data.len()), (4, 2, 24));
        f.width = 10_000;
        f.height = 10_000;
        assert!(frame_image(&f).is_none());
    }
}
