//! The VLM planner as the executive sees it: a request on the bus to the `vlm_gateway` process and its reply.
//!
//! The gateway validates every answer against the library and the constrained JSON; only `status::OK` replies carry
//! a choice. The executive keeps the current goal while it waits (the goal topic holds the last value).

use std::time::Duration;

use ipc_schemas::{status, Text, VlmReply, VlmRequest};
use kino_bus::{Bus, BusError, PubSubService, Publisher, Subscriber};

use crate::executive::{Choice, Planner, PlannerError};
use ipc_schemas::PlannerContext;

/// How long no gateway may be on the bus during a request before it fails (a restart by the supervisor fits in it).
const GATEWAY_ABSENT_GRACE: Duration = Duration::from_secs(2);

/// Asks the `vlm_gateway` process over the VlmRequest / VlmReply topics.
pub struct VlmBusPlanner {
    publ: Publisher<VlmRequest>,
    sub: Subscriber<VlmReply>,
    /// To see whether any gateway is on the bus at all (a reply publisher exists).
    replies: PubSubService<VlmReply>,
    timeout: Duration,
    next_id: u64,
    /// Camera frame to attach (0: the gateway attaches the latest frame it has, if any).
    pub camera_seq: u64,
}

impl VlmBusPlanner {
    /// `timeout` bounds one request; it should exceed the gateway's own total timeout so that the gateway's typed
    /// TIMEOUT reply, not this limit, is what normally ends a stalled request.
    pub fn new(bus: &Bus, timeout: Duration) -> Result<Self, BusError> {
        Ok(Self {
            publ: bus.publisher()?,
            sub: bus.subscriber()?,
            replies: bus.pubsub_service()?,
            timeout,
            // Ids start at the monotonic clock so that a restarted executive never matches a late reply to a request
            // of its previous life.
            next_id: ipc_schemas::monotonic_ns(),
            camera_seq: 0,
        })
    }
}

/// The planner error for a reply that is not `status::OK`.
pub fn reply_error(reply: &VlmReply) -> PlannerError {
    let detail = reply.error.as_str().unwrap_or("<invalid error text>");
    let detail = format!("vlm_gateway status {}: {detail}", status_name(reply.status));
    if reply.status == status::INVALID_REPLY {
        PlannerError::InvalidReply(detail)
    } else {
        PlannerError::Unreachable(detail)
    }
}

/// A readable name of a status code.
pub fn status_name(code: u32) -> &'static str {
    ipc_schemas::Status::try_from(code).map_or("UNKNOWN", ipc_schemas::Status::name)
}

impl Planner for VlmBusPlanner {
    fn name(&self) -> &str {
        "vlm"
    }

    fn next(&mut self, instruction: &str, ctx: &PlannerContext) -> Result<Choice, PlannerError> {
        self.next_id += 1;
        let id = self.next_id;
        let mut req = VlmRequest {
            request_id: id,
            camera_seq: self.camera_seq,
            ..Default::default()
        };
        // Too long an instruction or context is the executive's own problem, not the planner's: it still counts as a
        // failed request so that the fallback takes over.
        req.instruction = Text::new(instruction).map_err(|e| {
            PlannerError::Unreachable(format!("instruction does not fit the request: {e}"))
        })?;
        let ctx_json = serde_json::to_string(ctx)
            .map_err(|e| PlannerError::Unreachable(format!("planner context as JSON: {e}")))?;
        req.context_json = Text::new(&ctx_json).map_err(|e| {
            PlannerError::Unreachable(format!("planner context does not fit the request: {e}"))
        })?;
        // Replies to earlier requests that timed out here are still queued: drop them before asking.
        while let Ok(Some(_)) = self.sub.next() {}
        self.publ
            .publish(&req)
            .map_err(|e| PlannerError::Unreachable(e.to_string()))?;
        // Wait in slices: a gateway that is not on the bus at all (crashed, refused to start, not launched) fails
        // the request within a grace period instead of the full timeout, so that the fallback takes over quickly.
        // A gateway that went away with the request (killed, swept by the supervisor) and is back within the grace
        // gets the request again: its predecessor's answer will never come.
        let started = std::time::Instant::now();
        let mut absent_since: Option<std::time::Instant> = None;
        let mut lost = false;
        let reply = loop {
            let left = self.timeout.saturating_sub(started.elapsed());
            if left.is_zero() {
                return Err(PlannerError::Unreachable(format!(
                    "no reply from vlm_gateway within {:?}",
                    self.timeout
                )));
            }
            let slice = left.min(Duration::from_millis(50));
            if let Some(r) = self
                .sub
                .wait_for(slice, Duration::from_millis(2), |r| r.request_id == id)
            {
                break r;
            }
            if self.replies.number_of_publishers() == 0 {
                lost = true;
                let since = *absent_since.get_or_insert_with(std::time::Instant::now);
                if since.elapsed() >= GATEWAY_ABSENT_GRACE {
                    return Err(PlannerError::Unreachable(
                        "no vlm_gateway on the bus (no process publishes VLM replies)".into(),
                    ));
                }
            } else {
                absent_since = None;
                // The gateway opens its request subscriber before its reply publisher (vlm_gateway's serve.rs):
                // once it publishes replies, it hears requests.
                if lost {
                    lost = false;
                    eprintln!("executive: vlm_gateway is back; request {id} sent again");
                    self.publ
                        .publish(&req)
                        .map_err(|e| PlannerError::Unreachable(e.to_string()))?;
                }
            }
        };
        if reply.status != status::OK {
            return Err(reply_error(&reply));
        }
        let keyframe = reply
            .keyframe
            .as_str()
            .ok_or_else(|| PlannerError::InvalidReply("keyframe name is not valid UTF-8".into()))?
            .to_string();
        if keyframe.is_empty() {
            return Err(PlannerError::InvalidReply(
                "an OK reply without a keyframe".into(),
            ));
        }
        Ok(Choice {
            keyframe,
            object_to_manipulate: reply.object_to_manipulate != 0,
            task_complete: reply.task_complete != 0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_an_invalid_reply_status_reads_as_an_invalid_answer_and_every_error_names_its_status() {
        let mut r = VlmReply {
            status: status::INVALID_REPLY,
            ..Default::default()
        };
        r.error.set("answer is prose").unwrap();
        match reply_error(&r) {
            PlannerError::InvalidReply(m) => {
                assert!(m.contains("INVALID_REPLY") && m.contains("prose"), "{m}")
            }
            e => panic!("{e:?}"),
        }
        for code in [
            status::TIMEOUT,
            status::UNAVAILABLE,
            status::INVALID_INPUT,
            status::INTERNAL,
        ] {
            r.status = code;
            match reply_error(&r) {
                PlannerError::Unreachable(m) => assert!(m.contains(status_name(code)), "{m}"),
                e => panic!("{e:?}"),
            }
        }
    }

    /// A stand-in gateway on its own node: takes one request; answers it (`answer`) or goes away with it.
    fn fake_gateway(root: &str, name: &str, answer: bool) {
        let bus = Bus::new(root, name, ipc_schemas::source::TEST).unwrap();
        let mut requests = bus.subscriber::<VlmRequest>().unwrap();
        let mut replies = bus.publisher::<VlmReply>().unwrap();
        let t0 = std::time::Instant::now();
        while t0.elapsed() < Duration::from_secs(20) {
            if let Ok(Some(r)) = requests.next() {
                if answer {
                    let mut reply = VlmReply {
                        request_id: r.request_id,
                        status: status::OK,
                        ..Default::default()
                    };
                    reply.keyframe.set("stand").unwrap();
                    replies.publish(&reply).unwrap();
                }
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        panic!("{name}: no request");
    }

    #[test]
    fn a_request_lost_with_its_gateway_is_sent_again_to_the_gateway_that_replaces_it() {
        let root = format!("t-exec-regw-{}", std::process::id());
        let bus = Bus::new(&root, "executive-test", ipc_schemas::source::TEST).unwrap();
        let mut p = VlmBusPlanner::new(&bus, Duration::from_secs(30)).unwrap();
        let r = root.clone();
        let gateways = std::thread::spawn(move || {
            // The first takes the request and goes; the next one starts 0.5 s later (a supervisor's restart).
            fake_gateway(&r, "gw-1", false);
            std::thread::sleep(Duration::from_millis(500));
            fake_gateway(&r, "gw-2", true);
        });
        // The first gateway is on the bus before the request goes out.
        while p.replies.number_of_publishers() == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
        let t0 = std::time::Instant::now();
        let c = p
            .next("pick up the box", &PlannerContext::default())
            .unwrap();
        assert_eq!(c.keyframe, "stand");
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "answered by the second gateway after {:?}, not at the 30 s timeout",
            t0.elapsed()
        );
        gateways.join().unwrap();
    }

    #[test]
    fn a_request_with_no_gateway_on_the_bus_fails_within_the_grace_period_not_the_timeout() {
        let root = format!("t-exec-nogw-{}", std::process::id());
        let bus = Bus::new(&root, "executive-test", ipc_schemas::source::TEST).unwrap();
        let mut p = VlmBusPlanner::new(&bus, Duration::from_secs(30)).unwrap();
        let t0 = std::time::Instant::now();
        match p.next("pick up the box", &PlannerContext::default()) {
            Err(PlannerError::Unreachable(m)) => assert!(m.contains("no vlm_gateway"), "{m}"),
            other => panic!("{other:?}"),
        }
        let waited = t0.elapsed();
        assert!(
            waited >= GATEWAY_ABSENT_GRACE && waited < Duration::from_secs(10),
            "{waited:?}"
        );
    }
}
