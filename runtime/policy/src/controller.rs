//! The policy controller of the 500 Hz loop: builds the observation and runs the policy every `decimation`
//! ticks, holds the targets in between, and resets the recurrent state and history on entry.
use crate::action::{ActionMap, ActionOutput};
use crate::obs::{ObservationBuilder, ObservationInput};
use crate::policy::Policy;

/// Runs a [`Policy`] inside the control loop. `step` allocates nothing.
pub struct PolicyController {
    policy: Policy,
    obs: ObservationBuilder,
    map: ActionMap,
    obs_buf: Vec<f32>,
    action: Vec<f32>,
    last_action: Vec<f32>,
    held: ActionOutput,
    ticks: u64,
    policy_steps: u64,
}

impl PolicyController {
    pub fn new(policy: Policy) -> Self {
        let c = policy.contract();
        let (obs, map) = (ObservationBuilder::new(c), ActionMap::new(c));
        let n = c.num_joints();
        let held = map.default_output();
        let mut pc = PolicyController {
            obs_buf: vec![0.0; obs.dim()],
            obs,
            map,
            action: vec![0.0; n],
            last_action: vec![0.0; n],
            held,
            ticks: 0,
            policy_steps: 0,
            policy,
        };
        pc.reset();
        pc
    }

    pub fn policy(&self) -> &Policy {
        &self.policy
    }

    /// What the controller commands before its first policy step: the policy's default pose and gains for the
    /// driven joints, the contract's hold targets and gains for the rest (the pose a stand-up should end in).
    pub fn default_output(&self) -> ActionOutput {
        self.map.default_output()
    }

    /// Controller entry: zero recurrent state, history and previous action; targets back to the default pose.
    pub fn reset(&mut self) {
        self.policy.reset();
        self.obs.reset();
        self.last_action.fill(0.0);
        self.held = self.map.default_output();
        self.ticks = 0;
        self.policy_steps = 0;
    }

    /// One 500 Hz tick. Counts the tick; on every `decimation`-th tick (the deploy loop's order: the first
    /// policy step sees the state after `decimation` ticks, before that the default pose is commanded) builds
    /// the observation, runs the policy and maps the action. Between policy steps the last command is held.
    /// Returns true when the policy ran on this tick.
    pub fn step(&mut self, input: &ObservationInput, out: &mut ActionOutput) -> bool {
        self.ticks += 1;
        let ran = self
            .ticks
            .is_multiple_of(self.policy.contract().decimation as u64);
        if ran {
            self.obs.build(input, &self.last_action, &mut self.obs_buf);
            self.policy.step(&self.obs_buf, &mut self.action);
            self.last_action.copy_from_slice(&self.action);
            self.map.map(&self.action, &input.q, &mut self.held);
            self.policy_steps += 1;
        }
        *out = self.held;
        ran
    }

    /// The observation fed to the last policy step.
    pub fn last_observation(&self) -> &[f32] {
        &self.obs_buf
    }
    /// The raw action of the last policy step (policy order).
    pub fn last_action(&self) -> &[f32] {
        &self.last_action
    }
    pub fn policy_steps(&self) -> u64 {
        self.policy_steps
    }
}
