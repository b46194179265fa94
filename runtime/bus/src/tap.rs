//! The off-loop readers' view of the bus: every topic the recorder and the live view take, through one set of
//! readers opened in one place. History readers on the latest-value topics (every value in order, not only the
//! latest at each poll), so a reader descheduled for a while (a busy core, a host stall) loses nothing within
//! [`crate::HISTORY`].

use ipc_schemas::{
    CameraFrame, ControlStatus, Goal, Header, JointCommand, Message, ObjectState, PlannerLog,
    RobotState, SafetyOverride, VlmReply, VlmRequest,
};

use crate::{Bus, BusError, Subscriber};

/// One sample taken off the bus. Large messages travel boxed so that queues of samples keep small slots.
#[derive(Debug, Clone)]
pub enum Sample {
    RobotState(RobotState),
    ObjectState(ObjectState),
    JointCommand(JointCommand),
    Goal(Goal),
    ControlStatus(ControlStatus),
    Camera(Box<CameraFrame>),
    PlannerLog(Box<PlannerLog>),
    SafetyOverride(SafetyOverride),
    VlmRequest(Box<VlmRequest>),
    VlmReply(Box<VlmReply>),
    /// The simulator's object truth while perception publishes the object state (evaluation only).
    ObjectTruth(ObjectState),
}

/// How many topics a [`Tap`] reads; [`Sample::index`] numbers them in this order.
pub const TAPPED: usize = 11;

impl Sample {
    /// The topic's place in the tap's order (robot state 0 … VLM reply 9, object truth 10).
    pub fn index(&self) -> usize {
        match self {
            Sample::RobotState(_) => 0,
            Sample::ObjectState(_) => 1,
            Sample::JointCommand(_) => 2,
            Sample::Goal(_) => 3,
            Sample::ControlStatus(_) => 4,
            Sample::Camera(_) => 5,
            Sample::PlannerLog(_) => 6,
            Sample::SafetyOverride(_) => 7,
            Sample::VlmRequest(_) => 8,
            Sample::VlmReply(_) => 9,
            Sample::ObjectTruth(_) => 10,
        }
    }

    pub fn header(&self) -> &Header {
        match self {
            Sample::RobotState(m) => m.header(),
            Sample::ObjectState(m) => m.header(),
            Sample::JointCommand(m) => m.header(),
            Sample::Goal(m) => m.header(),
            Sample::ControlStatus(m) => m.header(),
            Sample::Camera(m) => &m.header,
            Sample::PlannerLog(m) => m.header(),
            Sample::SafetyOverride(m) => m.header(),
            Sample::VlmRequest(m) => m.header(),
            Sample::VlmReply(m) => m.header(),
            Sample::ObjectTruth(m) => m.header(),
        }
    }
}

/// A node and its readers of every tapped topic. iceoryx2 ports are single-threaded: open and drain a tap in
/// one thread.
pub struct Tap {
    robot: Subscriber<RobotState>,
    object: Subscriber<ObjectState>,
    command: Subscriber<JointCommand>,
    goal: Subscriber<Goal>,
    status: Subscriber<ControlStatus>,
    camera: Subscriber<CameraFrame>,
    log: Subscriber<PlannerLog>,
    safety: Subscriber<SafetyOverride>,
    request: Subscriber<VlmRequest>,
    reply: Subscriber<VlmReply>,
    truth: Subscriber<ObjectState>,
    /// Last: fields drop in order, and the node's root is removed only once its ports are gone (a port keeps the
    /// node alive; declared first, the bus found its node still alive and left the root's files behind).
    _bus: Bus,
}

impl Tap {
    /// Opens the readers as node `node_name` on `root`.
    pub fn open(root: &str, node_name: &str) -> Result<Tap, BusError> {
        let bus = Bus::new(root, node_name, ipc_schemas::source::UNKNOWN)?;
        Ok(Tap {
            robot: bus.history_subscriber()?,
            object: bus.history_subscriber()?,
            command: bus.history_subscriber()?,
            goal: bus.history_subscriber()?,
            status: bus.history_subscriber()?,
            camera: bus.pubsub_service::<CameraFrame>()?.subscriber()?,
            log: bus.subscriber()?,
            safety: bus.history_subscriber()?,
            request: bus.subscriber()?,
            reply: bus.subscriber()?,
            truth: bus
                .pubsub_service_for::<ObjectState>(ipc_schemas::Topic::ObjectTruth)?
                .subscriber()?,
            _bus: bus,
        })
    }

    /// Hands every waiting sample to `f`, topic by topic in [`Sample::index`] order. A receive error (a
    /// publisher's connection torn down) ends that topic's round; the next call retries.
    pub fn drain(&mut self, mut f: impl FnMut(Sample)) {
        fn each<T: Message>(
            s: &mut Subscriber<T>,
            f: &mut impl FnMut(Sample),
            wrap: fn(T) -> Sample,
        ) {
            while let Ok(Some(m)) = s.next() {
                f(wrap(m));
            }
        }
        each(&mut self.robot, &mut f, Sample::RobotState);
        each(&mut self.object, &mut f, Sample::ObjectState);
        each(&mut self.command, &mut f, Sample::JointCommand);
        each(&mut self.goal, &mut f, Sample::Goal);
        each(&mut self.status, &mut f, Sample::ControlStatus);
        each(&mut self.camera, &mut f, |m| Sample::Camera(Box::new(m)));
        each(&mut self.log, &mut f, |m| Sample::PlannerLog(Box::new(m)));
        each(&mut self.safety, &mut f, Sample::SafetyOverride);
        each(&mut self.request, &mut f, |m| {
            Sample::VlmRequest(Box::new(m))
        });
        each(&mut self.reply, &mut f, |m| Sample::VlmReply(Box::new(m)));
        each(&mut self.truth, &mut f, Sample::ObjectTruth);
    }
}
