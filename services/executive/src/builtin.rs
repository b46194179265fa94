//! The built-in planner: a deterministic task graph over the library's stage tags, with success conditions read
//! from the planner context. The embedded default, and the fallback when a VLM is unreachable.

use kino_keyframes::library::{Library, Task};

use crate::executive::{Choice, Planner, PlannerError};
use ipc_schemas::PlannerContext;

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
    /// Failed attempts of the current stage.
    retries: u32,
    success_radius_m: f64,
}

/// Stage indices used by the recovery rules.
const APPROACH: usize = 0;
const CARRY: usize = 3;
const STAND: usize = 6;

impl BuiltinPlanner {
    pub fn new(library: &Library, task: Task) -> Result<Self, PlannerError> {
        let mut names = Vec::new();
        for (tag, object) in STAGES {
            let k = library
                .for_task(task)
                .find(|k| k.has_tag(tag))
                .ok_or_else(|| {
                    PlannerError::Library(format!("no {} keyframe tagged {tag:?}", task.as_str()))
                })?;
            names.push((k.name.clone(), object));
        }
        Ok(Self {
            task,
            names,
            stage: 0,
            started: false,
            retries: 0,
            success_radius_m: 0.3,
        })
    }

    pub fn task(&self) -> Task {
        self.task
    }

    /// The keyframe names of the task in stage order.
    pub fn sequence(&self) -> Vec<String> {
        self.names.iter().map(|(n, _)| n.clone()).collect()
    }

    /// The task's stages in order: keyframe name and whether it manipulates the object (what a planner answers).
    pub fn steps(&self) -> &[(String, bool)] {
        &self.names
    }

    fn choice(&self, complete: bool) -> Choice {
        let (name, object) = &self.names[self.stage];
        Choice {
            keyframe: name.clone(),
            object_to_manipulate: *object,
            task_complete: complete,
        }
    }

    fn placed(&self, ctx: &PlannerContext) -> bool {
        !ctx.object_held
            && ctx
                .object_to_target_m
                .is_some_and(|d| d <= self.success_radius_m)
    }

    /// Where the task stands when nothing better is known: the stage whose precondition the context shows.
    fn recovery_stage(&self, ctx: &PlannerContext) -> usize {
        if ctx.object_held {
            CARRY // carry again from wherever the robot is
        } else if self.placed(ctx) {
            STAND // already placed: stand up
        } else {
            APPROACH // approach the object again
        }
    }

    /// The first decision: continue from the context (the fallback may take over a task a VLM started).
    fn resume_stage(&self, ctx: &PlannerContext) -> usize {
        if let Some(prev) = ctx.previous_keyframe.as_deref() {
            if let Some(i) = self.names.iter().position(|(n, _)| n == prev) {
                return match (ctx.previous_finished, ctx.previous_succeeded) {
                    (true, true) => (i + 1).min(self.names.len() - 1),
                    _ => i,
                };
            }
        }
        self.recovery_stage(ctx)
    }

    fn set_stage(&mut self, stage: usize) {
        if stage != self.stage {
            self.retries = 0;
        }
        self.stage = stage;
    }
}

impl Planner for BuiltinPlanner {
    fn name(&self) -> &str {
        "builtin"
    }

    fn next(&mut self, _instruction: &str, ctx: &PlannerContext) -> Result<Choice, PlannerError> {
        if !self.started {
            self.started = true;
            self.retries = 0;
            self.stage = self.resume_stage(ctx);
            return Ok(self.choice(false));
        }
        if ctx.previous_succeeded {
            if self.stage + 1 >= self.names.len() {
                // The last stage succeeded: complete when the object is where it should be, else start over from
                // the stage the scene calls for.
                if self.placed(ctx) {
                    return Ok(self.choice(true));
                }
                let s = self.recovery_stage(ctx);
                self.set_stage(if s == STAND { APPROACH } else { s });
                return Ok(self.choice(false));
            }
            self.set_stage(self.stage + 1);
            return Ok(self.choice(false));
        }
        // The previous goal failed: retry it, then recover from the stage whose precondition holds.
        self.retries += 1;
        if self.retries <= MAX_RETRIES {
            return Ok(self.choice(false));
        }
        let s = self.recovery_stage(ctx);
        // Recovering into the stage that just failed would only retry it again: the retry budget starts over so
        // the executive's goal-failure limit ends a task that cannot make progress.
        self.retries = 0;
        self.stage = s;
        Ok(self.choice(false))
    }

    fn reset(&mut self) {
        self.stage = 0;
        self.started = false;
        self.retries = 0;
    }
}
