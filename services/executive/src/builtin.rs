//! The built-in planner: a deterministic task graph over the library's stage tags, with success conditions read
//! from the planner context. The embedded default, and the fallback when a VLM is unreachable.

use kino_keyframes::library::{Library, Task};

use crate::context::PlannerContext;
use crate::executive::{Choice, Planner, PlannerError};

/// The stage order of the pick–transport–place tasks (paper, keyframe library section). Each stage is a tag of
/// the library; `object` says whether the keyframe is realised relative to the object (whole body) or only places
/// the root.
const STAGES: [(&str, bool); 7] = [
    ("approach", false),
    ("pick", true),
    ("lift", true),
    ("carry", false),
    ("place", true),
    ("release", true),
    ("stand", false),
];

/// Retries of one stage before going back to a recovery stage.
const MAX_RETRIES: u32 = 2;

pub struct BuiltinPlanner {
    task: Task,
    /// Library names per stage, resolved at construction (refused if the library lacks a stage).
    names: Vec<(String, bool)>,
    stage: usize,
    started: bool,
}

impl BuiltinPlanner {
    pub fn new(library: &Library, task: Task) -> Result<Self, PlannerError> {
        let mut names = Vec::new();
        for (tag, object) in STAGES {
            let k = library
                .for_task(task)
                .find(|k| k.has_tag(tag))
                .or_else(|| library.for_task(Task::Any).find(|k| k.has_tag(tag)))
                .ok_or_else(|| PlannerError::Library(format!("no {} keyframe tagged {tag:?}", task.as_str())))?;
            names.push((k.name.clone(), object));
        }
        Ok(Self { task, names, stage: 0, started: false })
    }

    pub fn task(&self) -> Task {
        self.task
    }

    /// The keyframe names of the task in stage order.
    pub fn sequence(&self) -> Vec<String> {
        self.names.iter().map(|(n, _)| n.clone()).collect()
    }

    fn choice(&self, complete: bool) -> Choice {
        let (name, object) = &self.names[self.stage];
        Choice { keyframe: name.clone(), object_to_manipulate: *object, task_complete: complete }
    }
}

impl Planner for BuiltinPlanner {
    fn name(&self) -> &str {
        "builtin"
    }

    fn next(&mut self, _instruction: &str, ctx: &PlannerContext) -> Result<Choice, PlannerError> {
        if !self.started {
            self.started = true;
            self.stage = 0;
            return Ok(self.choice(false));
        }
        if ctx.previous_succeeded {
            if self.stage + 1 >= self.names.len() {
                // The last stage succeeded: complete when the object is where it should be.
                let placed = ctx.object_to_target_m.map(|d| d <= 0.3).unwrap_or(false);
                return Ok(Choice { task_complete: placed, ..self.choice(placed) });
            }
            self.stage += 1;
            return Ok(self.choice(false));
        }
        // The previous goal failed: retry it, then recover from the last stage whose precondition holds.
        if ctx.failures_in_a_row <= MAX_RETRIES {
            return Ok(self.choice(false));
        }
        self.stage = if ctx.object_held {
            3 // carry again from wherever the robot is
        } else if ctx.object_to_target_m.map(|d| d <= 0.3).unwrap_or(false) {
            6 // already placed: stand up
        } else {
            0 // approach the object again
        };
        Ok(self.choice(false))
    }

    fn reset(&mut self) {
        self.stage = 0;
        self.started = false;
    }
}
