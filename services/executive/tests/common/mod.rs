//! Shared pieces of the executive's tests: a small keyframe library (independent of the shipped data), scripted
//! planners, a fake realiser, and a recorded world that the tests move through time.

#![allow(dead_code)]

use std::cell::RefCell;
use std::rc::Rc;

use ipc_schemas::{ControlStatus, Goal, KeyframePose, ObjectFrame, ObjectState, RobotState};
use kino_executive::{
    Choice, Executive, ExecutiveConfig, Inputs, Planner, PlannerContext, PlannerError,
    RealizeError, Realizer,
};
use kino_keyframes::library::{Keyframe, Library};

/// The stage keyframes of the box task: (name, tags, held).
pub const BOX_STAGES: [(&str, &str, bool); 7] = [
    ("walk_to_box", "\"approach\", \"locomotion\"", false),
    ("crouch_to_pick_box", "\"pick\"", false),
    ("lift_box", "\"lift\"", true),
    ("carry_box", "\"carry\", \"locomotion\"", true),
    ("place_box", "\"place\"", true),
    ("release_box", "\"release\"", false),
    ("stand", "\"stand\"", false),
];

fn entry(name: &str, tags: &str, held: bool) -> String {
    let task = if name == "stand" { "any" } else { "box" };
    let q = vec!["0.0"; 29].join(", ");
    let hands = if held { "[\"left\", \"right\"]" } else { "[]" };
    let object = if task == "box" {
        "\n[keyframe.object]\npos = [0.6, 0.0, 0.2]\nquat = [1.0, 0.0, 0.0, 0.0]\nhalf_extents = [0.2, 0.2, 0.2]\n"
    } else {
        ""
    };
    format!(
        "[[keyframe]]\nname = \"{name}\"\ndescription = \"The {name} stage.\"\ntask = \"{task}\"\ntags = [{tags}]\n\
         object_held = {held}\nhands = {hands}\n\n[keyframe.pose]\nroot_pos = [0.0, 0.0, 0.75]\n\
         root_quat = [1.0, 0.0, 0.0, 0.0]\nq = [{q}]\n{object}\n[keyframe.provenance]\nsource = \"joint_space\"\n\
         constraints = [\"test\"]\n\n"
    )
}

/// A box-task library with one keyframe per stage.
pub fn box_library() -> Library {
    let text: String = BOX_STAGES.iter().map(|(n, t, h)| entry(n, t, *h)).collect();
    Library::parse_files([("test/box.toml", text.as_str())]).expect("the test library parses")
}

pub fn choice(name: &str, object: bool) -> Choice {
    Choice {
        keyframe: name.into(),
        object_to_manipulate: object,
        task_complete: false,
    }
}

/// What a scripted planner saw.
#[derive(Default)]
pub struct PlannerLog {
    pub contexts: Vec<PlannerContext>,
}

type Script = Box<dyn FnMut(usize, &PlannerContext) -> Result<Choice, PlannerError>>;

/// A planner that answers from a script (call index, context) and records every context.
pub struct Scripted {
    pub name: &'static str,
    pub script: Script,
    pub log: Rc<RefCell<PlannerLog>>,
}

impl Scripted {
    pub fn new(
        script: impl FnMut(usize, &PlannerContext) -> Result<Choice, PlannerError> + 'static,
    ) -> (Self, Rc<RefCell<PlannerLog>>) {
        let log = Rc::new(RefCell::new(PlannerLog::default()));
        (
            Self {
                name: "scripted",
                script: Box::new(script),
                log: log.clone(),
            },
            log,
        )
    }
}

impl Planner for Scripted {
    fn name(&self) -> &str {
        self.name
    }

    fn next(&mut self, _instruction: &str, ctx: &PlannerContext) -> Result<Choice, PlannerError> {
        let i = self.log.borrow().contexts.len();
        self.log.borrow_mut().contexts.push(ctx.clone());
        (self.script)(i, ctx)
    }
}

/// One retarget call as the fake realiser saw it.
#[derive(Debug, Clone)]
pub struct RetargetCall {
    pub keyframe: String,
    pub target: Option<ObjectFrame>,
    pub use_object: bool,
}

#[derive(Default)]
pub struct RealizerLog {
    pub retargets: Vec<RetargetCall>,
    pub plans: Vec<([f32; 3], [f32; 3])>,
}

/// Places the root 0.5 m in front of the target frame (or keeps the keyframe's root without one) and plans straight
/// paths of `waypoints` goals.
pub struct FakeRealizer {
    pub waypoints: usize,
    pub fail_retarget: Rc<RefCell<bool>>,
    pub log: Rc<RefCell<RealizerLog>>,
}

impl FakeRealizer {
    pub fn new(waypoints: usize) -> (Self, Rc<RefCell<RealizerLog>>, Rc<RefCell<bool>>) {
        let log = Rc::new(RefCell::new(RealizerLog::default()));
        let fail = Rc::new(RefCell::new(false));
        (
            Self {
                waypoints,
                fail_retarget: fail.clone(),
                log: log.clone(),
            },
            log,
            fail,
        )
    }
}

impl Realizer for FakeRealizer {
    fn retarget(
        &mut self,
        kf: &Keyframe,
        target: Option<ObjectFrame>,
        use_object: bool,
        _current_root: ([f32; 3], [f32; 4]),
    ) -> Result<KeyframePose, RealizeError> {
        self.log.borrow_mut().retargets.push(RetargetCall {
            keyframe: kf.name.clone(),
            target,
            use_object,
        });
        if *self.fail_retarget.borrow() {
            return Err(RealizeError::Retarget {
                keyframe: kf.name.clone(),
                status: ipc_schemas::status::LIMITS_OUT_OF_RANGE,
                detail: "IK did not converge".into(),
            });
        }
        let mut p = kino_executive::realize::library_pose(kf);
        if let Some(t) = target {
            p.root_pos = [t.pos[0] - 0.5, t.pos[1], 0.75];
        }
        Ok(p)
    }

    fn plan(&mut self, start: [f32; 3], goal: [f32; 3]) -> Result<Vec<[f32; 3]>, RealizeError> {
        self.log.borrow_mut().plans.push((start, goal));
        let n = self.waypoints.max(1);
        Ok((1..=n)
            .map(|i| {
                let a = i as f32 / n as f32;
                [
                    start[0] + a * (goal[0] - start[0]),
                    start[1] + a * (goal[1] - start[1]),
                    goal[2],
                ]
            })
            .collect())
    }
}

/// The recorded world: robot state, control status and object state at time `t`.
pub struct World {
    pub t: f64,
    pub state: RobotState,
    pub status: ControlStatus,
    pub object: ObjectState,
    /// Every goal the executive published, in order.
    pub goals: Vec<Goal>,
}

pub const DT: f64 = 0.02;

impl World {
    /// Robot at the origin standing still; the box 2 m ahead on the floor.
    pub fn new() -> Self {
        let state = RobotState {
            root_pos: [0.0, 0.0, 0.75],
            root_quat: [1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        let status = ControlStatus {
            stationary: 1,
            mode: ipc_schemas::ControlMode::HoldPose as u32,
            ..Default::default()
        };
        let object = ObjectState {
            pos: [2.0, 0.0, 0.2],
            quat: [1.0, 0.0, 0.0, 0.0],
            half_extents: [0.2, 0.15, 0.2],
            valid: 1,
            ..Default::default()
        };
        Self {
            t: 0.0,
            state,
            status,
            object,
            goals: Vec::new(),
        }
    }

    pub fn inputs(&self) -> Inputs<'_> {
        Inputs {
            now_s: self.t,
            state: Some(&self.state),
            status: Some(&self.status),
            object: Some(&self.object),
        }
    }

    /// One executive step at the current time; control picks up a published goal at once. Then time advances.
    pub fn step<R: Realizer>(&mut self, ex: &mut Executive<R>) -> Option<Goal> {
        let g = ex.step(&self.inputs());
        if let Some(g) = g {
            self.status.goal_id = g.goal_id;
            self.goals.push(g);
        }
        self.t += DT;
        g
    }

    /// Steps until `t` reaches `until` (exclusive); `each` may change the world before every step.
    pub fn run_until<R: Realizer>(
        &mut self,
        ex: &mut Executive<R>,
        until: f64,
        mut each: impl FnMut(&mut World),
    ) -> Vec<Goal> {
        let mut out = Vec::new();
        while self.t < until - 1e-9 && !ex.is_done() {
            each(self);
            if let Some(g) = self.step(ex) {
                out.push(g);
            }
        }
        out
    }

    /// Control reports the goal reached with these errors (root m, joints rad, object m).
    pub fn report(&mut self, root: f32, joints: f32, object: f32) {
        self.status.root_err_m = root;
        self.status.joint_rmse_rad = joints;
        self.status.object_err_m = object;
    }
}

/// An executive on the box library whose planner always answers `first` (manipulating the object or not), with a
/// fake realiser planning `waypoints` goals per walk, towards `target`; and the realiser's log.
pub fn scripted_executive(
    cfg: ExecutiveConfig,
    first: &'static str,
    object: bool,
    waypoints: usize,
    target: [f64; 4],
) -> (Executive<FakeRealizer>, Rc<RefCell<RealizerLog>>) {
    let (p, _) = Scripted::new(move |_, _| Ok(choice(first, object)));
    let (realizer, log, _) = FakeRealizer::new(waypoints);
    let ex = Executive::new(
        cfg,
        box_library(),
        Box::new(p),
        None,
        realizer,
        "Put the box on the target.",
        target,
    );
    (ex, log)
}
