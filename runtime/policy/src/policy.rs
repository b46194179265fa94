//! A loaded policy: contract + compiled executor + the bindings between them (observation input, action
//! output, recurrent state pairs).
use std::path::{Path, PathBuf};

use crate::compile::{compile, CompileOptions};
use crate::contract::PolicyContract;
use crate::exec::Executor;
use crate::kernels::{Isa, WeightPrecision};
use crate::onnx::OnnxModel;
use crate::PolicyError;

/// Explicit overrides at load time (benchmarks compare precisions; production uses the contract's).
#[derive(Debug, Clone, Copy, Default)]
pub struct LoadOptions {
    /// Overrides the contract's `weight_precision` when set.
    pub precision: Option<WeightPrecision>,
    /// Forces a kernel variant (tests compare variants); detected when unset.
    pub isa: Option<Isa>,
}

/// A policy ready to run: `step` allocates nothing.
#[derive(Debug, Clone)]
pub struct Policy {
    path: PathBuf,
    contract: PolicyContract,
    exec: Executor,
    obs_in: usize,
    act_out: usize,
    /// (output index, input index) of each recurrent pair.
    recurrent: Vec<(usize, usize)>,
    precision: WeightPrecision,
}

impl Policy {
    /// Loads an ONNX policy and its contract (sidecar JSON of the same name, else ONNX metadata_props).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, PolicyError> {
        Self::load_with(path, LoadOptions::default())
    }

    pub fn load_with(path: impl AsRef<Path>, opts: LoadOptions) -> Result<Self, PolicyError> {
        let path = path.as_ref();
        let model = OnnxModel::load(path)?;
        let contract = PolicyContract::locate(path, &model.metadata)?;
        let precision = opts.precision.unwrap_or(contract.weight_precision);
        let exec = compile(
            &model,
            CompileOptions {
                precision,
                isa: opts.isa.unwrap_or_else(Isa::detect),
            },
        )?;
        Self::bind(path.to_path_buf(), contract, exec, precision)
    }

    /// Loads an ONNX file with its contract from an explicit JSON file (for policy files that live in read-only
    /// places, e.g. the released walking policy with `weights/unitree_g1_walking.json`).
    pub fn load_with_contract(
        onnx: impl AsRef<Path>,
        contract_json: impl AsRef<Path>,
        opts: LoadOptions,
    ) -> Result<Self, PolicyError> {
        let (path, cpath) = (onnx.as_ref(), contract_json.as_ref());
        let model = OnnxModel::load(path)?;
        let contract = PolicyContract::from_file(cpath)?;
        let precision = opts.precision.unwrap_or(contract.weight_precision);
        let exec = compile(
            &model,
            CompileOptions {
                precision,
                isa: opts.isa.unwrap_or_else(Isa::detect),
            },
        )?;
        Self::bind(path.to_path_buf(), contract, exec, precision)
    }

    fn bind(
        path: PathBuf,
        contract: PolicyContract,
        exec: Executor,
        precision: WeightPrecision,
    ) -> Result<Self, PolicyError> {
        let obs_in = exec.input_index(&contract.obs_input).ok_or_else(|| {
            PolicyError::Binding(format!(
                "observation_input '{}' is not a graph input",
                contract.obs_input
            ))
        })?;
        let obs_len = exec.inputs()[obs_in].len();
        if obs_len != contract.obs_dim() {
            return Err(PolicyError::Binding(format!(
                "graph input '{}' holds {obs_len} floats, the observation terms × history make {}",
                contract.obs_input,
                contract.obs_dim()
            )));
        }
        let act_out = exec.output_index(&contract.action_output).ok_or_else(|| {
            PolicyError::Binding(format!(
                "action_output '{}' is not a graph output",
                contract.action_output
            ))
        })?;
        let act_len = exec.outputs()[act_out].len();
        if act_len != contract.num_joints() {
            return Err(PolicyError::Binding(format!(
                "graph output '{}' holds {act_len} floats, joint_names lists {} joints",
                contract.action_output,
                contract.num_joints()
            )));
        }
        let mut recurrent = Vec::new();
        for (i_name, o_name) in &contract.recurrent {
            let i = exec.input_index(i_name).ok_or_else(|| {
                PolicyError::Binding(format!("recurrent input '{i_name}' is not a graph input"))
            })?;
            let o = exec.output_index(o_name).ok_or_else(|| {
                PolicyError::Binding(format!("recurrent output '{o_name}' is not a graph output"))
            })?;
            if exec.inputs()[i].len() != exec.outputs()[o].len() {
                return Err(PolicyError::Binding(format!(
                    "recurrent pair '{i_name}' ({} floats) / '{o_name}' ({} floats) differ in size",
                    exec.inputs()[i].len(),
                    exec.outputs()[o].len()
                )));
            }
            recurrent.push((o, i));
        }
        for (k, p) in exec.inputs().iter().enumerate() {
            if k != obs_in && !recurrent.iter().any(|&(_, i)| i == k) {
                return Err(PolicyError::Binding(format!(
                    "graph input '{}' is neither the observation nor a recurrent input",
                    p.name
                )));
            }
        }
        let mut p = Policy {
            path,
            contract,
            exec,
            obs_in,
            act_out,
            recurrent,
            precision,
        };
        p.reset();
        Ok(p)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
    pub fn contract(&self) -> &PolicyContract {
        &self.contract
    }

    /// Changes the gains of the held joints (those the policy does not drive) whose name contains `fragment`;
    /// returns how many were changed. For deployments whose upper body is held differently from the contract's
    /// robot (a simulated G1 needs a stiffer waist than the real one's kd 3; see runtime/sim_mujoco/scenes/).
    pub fn override_held_gains(
        &mut self,
        fragment: &str,
        kp: Option<f32>,
        kd: Option<f32>,
    ) -> usize {
        let names = kino_robot::joint_names();
        let mut n = 0;
        for h in self.contract.held.iter_mut() {
            if names.get(h.sdk).is_some_and(|name| name.contains(fragment)) {
                if let Some(kp) = kp {
                    h.kp = kp;
                }
                if let Some(kd) = kd {
                    h.kd = kd;
                }
                n += 1;
            }
        }
        n
    }
    pub fn executor(&self) -> &Executor {
        &self.exec
    }
    pub fn precision(&self) -> WeightPrecision {
        self.precision
    }
    pub fn obs_dim(&self) -> usize {
        self.contract.obs_dim()
    }
    pub fn action_dim(&self) -> usize {
        self.contract.num_joints()
    }

    /// Zeroes the recurrent state (episode start / controller entry).
    pub fn reset(&mut self) {
        for k in 0..self.recurrent.len() {
            let i = self.recurrent[k].1;
            self.exec.input_mut(i).fill(0.0);
        }
    }

    /// One policy step: observation in, raw action out, recurrent state carried. Allocation-free.
    pub fn step(&mut self, obs: &[f32], action: &mut [f32]) {
        self.exec.input_mut(self.obs_in).copy_from_slice(obs);
        self.exec.run();
        action.copy_from_slice(self.exec.output(self.act_out));
        for k in 0..self.recurrent.len() {
            let (o, i) = self.recurrent[k];
            self.exec.feed_back(o, i);
        }
    }

    /// The recurrent state the next step will read (input name, values).
    pub fn state(&self, k: usize) -> &[f32] {
        let (_, i) = self.recurrent[k];
        let r = self.exec.inputs[i].region;
        &self.exec.arena[r.off..r.off + r.len]
    }
}
