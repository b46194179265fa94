//! The policy contract: what a policy file promises about its joints, gains, timing, observation and state.
//!
//! Read from a sidecar JSON beside the ONNX file (`policy.onnx` → `policy.json`), or from the ONNX
//! `metadata_props`: either one key `kino_policy` holding the same JSON, or flat BeyondMimic/mjlab-style keys
//! (`joint_names`, `joint_stiffness`, `default_joint_pos`, … as comma-separated strings). Every required key
//! must be present and consistent; errors name the key. See `weights/README.md` for the full key list.
use std::path::Path;

use serde_json::{Map, Value};

use crate::kernels::WeightPrecision;
use crate::PolicyError;

/// The 500 Hz control loop period the decimation is relative to.
pub const CONTROL_DT: f64 = 0.002;

/// One observation term kind (the vocabulary of `observation.terms[].name`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TermKind {
    /// Base linear velocity, body frame (3).
    BaseLinVel,
    /// Base angular velocity, body frame (3).
    BaseAngVel,
    /// Gravity unit vector in the body frame (3); upright = (0, 0, −1).
    ProjectedGravity,
    /// Joint positions, policy order (n).
    JointPos,
    /// Joint positions minus the default pose (n).
    JointPosRel,
    /// Joint velocities (n).
    JointVel,
    /// Current object position in the base frame (3); zero when no valid object.
    ObjectPosB,
    /// Current object orientation in the base frame, wxyz, w ≥ 0 (4); zero when no valid object.
    ObjectQuatB,
    /// Previous raw policy output (n actions).
    LastAction,
    /// Keyframe goal root position in the current base frame (3).
    GoalRootPosB,
    /// Keyframe goal root orientation relative to the current base, wxyz, w ≥ 0 (4).
    GoalRootQuatB,
    /// Keyframe goal joint angles, policy order (n).
    GoalJointPos,
    /// Keyframe goal object position in the current base frame (3); zero when the goal has no object.
    GoalObjectPosB,
    /// Keyframe goal object orientation in the current base frame (4); zero when the goal has no object.
    GoalObjectQuatB,
    /// Velocity command (vx, vy, wz) (3).
    VelocityCommand,
    /// sin, cos of 2π·((t mod period)/period) (2).
    GaitPhase { period: f64 },
    /// Commanded planar velocity (vx, vy) (2).
    CommandLinVel,
    /// Commanded yaw rate wz (1).
    CommandAngVel,
    /// sin of the two leg phases of the contract's [`LegPhase`] clock (2).
    SinPhase,
    /// cos of the two leg phases of the contract's [`LegPhase`] clock (2).
    CosPhase,
}

impl TermKind {
    pub const NAMES: &'static [&'static str] = &[
        "base_lin_vel",
        "base_ang_vel",
        "projected_gravity",
        "joint_pos",
        "joint_pos_rel",
        "joint_vel",
        "object_pos_b",
        "object_quat_b",
        "last_action",
        "goal_root_pos_b",
        "goal_root_quat_b",
        "goal_joint_pos",
        "goal_object_pos_b",
        "goal_object_quat_b",
        "velocity_command",
        "gait_phase",
        "command_lin_vel",
        "command_ang_vel",
        "sin_phase",
        "cos_phase",
    ];

    pub fn name(&self) -> &'static str {
        match self {
            TermKind::BaseLinVel => "base_lin_vel",
            TermKind::BaseAngVel => "base_ang_vel",
            TermKind::ProjectedGravity => "projected_gravity",
            TermKind::JointPos => "joint_pos",
            TermKind::JointPosRel => "joint_pos_rel",
            TermKind::JointVel => "joint_vel",
            TermKind::ObjectPosB => "object_pos_b",
            TermKind::ObjectQuatB => "object_quat_b",
            TermKind::LastAction => "last_action",
            TermKind::GoalRootPosB => "goal_root_pos_b",
            TermKind::GoalRootQuatB => "goal_root_quat_b",
            TermKind::GoalJointPos => "goal_joint_pos",
            TermKind::GoalObjectPosB => "goal_object_pos_b",
            TermKind::GoalObjectQuatB => "goal_object_quat_b",
            TermKind::VelocityCommand => "velocity_command",
            TermKind::GaitPhase { .. } => "gait_phase",
            TermKind::CommandLinVel => "command_lin_vel",
            TermKind::CommandAngVel => "command_ang_vel",
            TermKind::SinPhase => "sin_phase",
            TermKind::CosPhase => "cos_phase",
        }
    }

    /// Number of floats one sample of the term takes, for a policy driving `n` joints.
    pub fn dim(&self, n: usize) -> usize {
        match self {
            TermKind::JointPos
            | TermKind::JointPosRel
            | TermKind::JointVel
            | TermKind::LastAction
            | TermKind::GoalJointPos => n,
            TermKind::ObjectQuatB | TermKind::GoalRootQuatB | TermKind::GoalObjectQuatB => 4,
            TermKind::GaitPhase { .. }
            | TermKind::CommandLinVel
            | TermKind::SinPhase
            | TermKind::CosPhase => 2,
            TermKind::CommandAngVel => 1,
            _ => 3,
        }
    }
}

/// One observation term with its post-processing: `clip(value · scale)`, then `history` samples.
#[derive(Debug, Clone, PartialEq)]
pub struct TermSpec {
    pub kind: TermKind,
    /// Per-element scale (expanded from a scalar).
    pub scale: Vec<f32>,
    pub clip: Option<(f32, f32)>,
    pub history: usize,
    pub dim: usize,
}

/// A two-leg gait phase clock advanced once per policy step (holosoma's locomotion phase,
/// `holosoma_inference/policies/locomotion.py` `update_phase_time`): each step, before the observation is built,
/// both phases advance by 2π·policy_dt/period and wrap to [−π, π); while the command is below `stand_below`
/// (‖(vx, vy)‖ and |wz|) both are held at `stand`; on the first step with a command again they restart at `start`.
/// Reset (controller entry) puts them at `start`, not standing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegPhase {
    pub period: f64,
    pub start: [f64; 2],
    pub stand: f64,
    pub stand_below: f64,
}

/// A joint the policy does not drive, held at `q` with its own gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldJoint {
    pub sdk: usize,
    pub q: f32,
    pub kp: f32,
    pub kd: f32,
}

/// Everything the runtime needs to know about a policy besides its graph.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyContract {
    pub name: String,
    /// Where the contract was read from (sidecar path or "ONNX metadata_props").
    pub source: String,
    /// True for generated test policies with random weights.
    pub untrained: bool,
    /// Joint names in the policy's order.
    pub joint_names: Vec<String>,
    /// Policy joint i is SDK joint `joint_sdk[i]`.
    pub joint_sdk: Vec<usize>,
    pub default_q: Vec<f32>,
    pub kp: Vec<f32>,
    pub kd: Vec<f32>,
    /// Per joint (expanded from a scalar).
    pub action_scale: Vec<f32>,
    /// Raw actions are clipped to ±action_clip before mapping, when set.
    pub action_clip: Option<f32>,
    pub policy_dt: f64,
    /// Control ticks (500 Hz) per policy step.
    pub decimation: u32,
    pub obs_input: String,
    pub action_output: String,
    /// (graph input, graph output) pairs carried from step to step, zero at reset.
    pub recurrent: Vec<(String, String)>,
    pub terms: Vec<TermSpec>,
    pub held: Vec<HeldJoint>,
    pub weight_precision: WeightPrecision,
    /// The phase clock of the `sin_phase` / `cos_phase` terms (key `leg_phase`).
    pub leg_phase: Option<LegPhase>,
}

impl PolicyContract {
    /// Number of floats of one observation (all terms, all history).
    pub fn obs_dim(&self) -> usize {
        self.terms.iter().map(|t| t.dim * t.history).sum()
    }
    pub fn num_joints(&self) -> usize {
        self.joint_names.len()
    }

    /// Finds and parses the contract of an ONNX file: the sidecar JSON if one exists, else `metadata_props`.
    pub fn locate(onnx_path: &Path, metadata: &[(String, String)]) -> Result<Self, PolicyError> {
        let sidecar = onnx_path.with_extension("json");
        if sidecar.is_file() {
            return Self::from_file_as(&sidecar, "sidecar");
        }
        if metadata.is_empty() {
            return Err(PolicyError::MissingKey {
                key: "joint_names".into(),
                source_desc: format!(
                    "no sidecar {} and no ONNX metadata_props",
                    sidecar.display()
                ),
            });
        }
        if let Some((_, json)) = metadata.iter().find(|(k, _)| k == "kino_policy") {
            let v: Value = serde_json::from_str(json)
                .map_err(|e| PolicyError::bad_key("kino_policy", format!("not valid JSON: {e}")))?;
            let Value::Object(m) = v else {
                return Err(PolicyError::bad_key(
                    "kino_policy",
                    "must hold a JSON object",
                ));
            };
            return Self::from_map(&m, "ONNX metadata_props 'kino_policy'");
        }
        Self::from_map(&flat_metadata(metadata)?, "ONNX metadata_props (flat keys)")
    }

    /// Reads a contract JSON file.
    pub fn from_file(path: &Path) -> Result<Self, PolicyError> {
        Self::from_file_as(path, "contract file")
    }

    fn from_file_as(path: &Path, what: &str) -> Result<Self, PolicyError> {
        let text = std::fs::read_to_string(path).map_err(|source| PolicyError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let v: Value = serde_json::from_str(&text).map_err(|e| {
            PolicyError::bad_key(
                "<contract file>",
                format!("{} is not valid JSON: {e}", path.display()),
            )
        })?;
        let Value::Object(m) = v else {
            return Err(PolicyError::bad_key(
                "<contract file>",
                format!("{}: top level must be a JSON object", path.display()),
            ));
        };
        let source = format!("{what} {}", path.display());
        // A bad value names its key; say which file it is in too.
        Self::from_map(&m, &source).map_err(|e| match e {
            PolicyError::BadKey { key, detail } => PolicyError::BadKey {
                key,
                detail: format!("{detail} (in {source})"),
            },
            other => other,
        })
    }

    /// Parses and validates a contract from a JSON object.
    pub fn from_map(m: &Map<String, Value>, source: &str) -> Result<Self, PolicyError> {
        let p = Parser { m, source };
        let joint_names = p.strings("joint_names")?;
        let n = joint_names.len();
        if n == 0 {
            return Err(PolicyError::bad_key("joint_names", "is empty"));
        }
        let mut joint_sdk = Vec::with_capacity(n);
        for (i, name) in joint_names.iter().enumerate() {
            if let Some(first) = joint_names[..i].iter().position(|x| x == name) {
                return Err(PolicyError::DuplicateJoint {
                    key: "joint_names".into(),
                    name: name.clone(),
                    first,
                    second: i,
                });
            }
            let sdk = kino_robot::joint_index(name).ok_or_else(|| PolicyError::UnknownJoint {
                key: "joint_names".into(),
                name: name.clone(),
                index: i,
            })?;
            joint_sdk.push(sdk);
        }
        let default_q = p.floats_n("default_joint_pos", n)?;
        let kp = p.floats_n("joint_stiffness", n)?;
        let kd = p.floats_n("joint_damping", n)?;
        for (key, v) in [("joint_stiffness", &kp), ("joint_damping", &kd)] {
            if let Some(i) = v.iter().position(|&x| x < 0.0) {
                return Err(PolicyError::bad_key(
                    key,
                    format!("negative gain {} for joint '{}'", v[i], joint_names[i]),
                ));
            }
        }
        let action_scale = p.scalar_or_n("action_scale", n)?;
        let action_clip = match p.m.get("action_clip") {
            None | Some(Value::Null) => None,
            Some(_) => {
                let c = p.float("action_clip")?;
                if c <= 0.0 {
                    return Err(PolicyError::bad_key(
                        "action_clip",
                        "must be positive or null",
                    ));
                }
                Some(c as f32)
            }
        };
        let policy_dt = p.float("policy_dt")?;
        if policy_dt <= 0.0 {
            return Err(PolicyError::bad_key("policy_dt", "must be positive"));
        }
        let decimation = p.float("decimation")?;
        if decimation < 1.0 || decimation.fract() != 0.0 {
            return Err(PolicyError::bad_key(
                "decimation",
                format!("{decimation} is not a positive integer"),
            ));
        }
        let decimation = decimation as u32;
        if (decimation as f64 * CONTROL_DT - policy_dt).abs() > 1e-9 {
            return Err(PolicyError::bad_key(
                "decimation",
                format!(
                    "{decimation} ticks of the 500 Hz loop is {} s, but policy_dt is {policy_dt} s",
                    decimation as f64 * CONTROL_DT
                ),
            ));
        }
        let obs_input = p.string("observation_input")?;
        let action_output = p.string("action_output")?;
        let recurrent = match p.m.get("recurrent") {
            Some(Value::Array(a)) => a
                .iter()
                .enumerate()
                .map(|(i, e)| {
                    let get = |k: &str| {
                        e.get(k)
                            .and_then(|v| v.as_str())
                            .map(str::to_string)
                            .ok_or_else(|| {
                                PolicyError::bad_key(
                                    &format!("recurrent[{i}].{k}"),
                                    "missing or not a string",
                                )
                            })
                    };
                    Ok((get("input")?, get("output")?))
                })
                .collect::<Result<Vec<_>, PolicyError>>()?,
            Some(_) => {
                return Err(PolicyError::bad_key(
                    "recurrent",
                    "must be a list of {input, output} (empty for feed-forward policies)",
                ))
            }
            None => return Err(p.missing("recurrent")),
        };
        let terms = parse_terms(&p, n)?;
        let leg_phase = parse_leg_phase(&p, &terms)?;
        let held = parse_held(&p, &joint_sdk)?;
        let weight_precision = match p.m.get("weight_precision") {
            None => WeightPrecision::F32,
            Some(v) => v.as_str().and_then(WeightPrecision::parse).ok_or_else(|| {
                PolicyError::bad_key(
                    "weight_precision",
                    format!("{v} is not one of \"f32\", \"bf16\", \"f16\""),
                )
            })?,
        };
        let untrained = match p.m.get("untrained") {
            None => false,
            Some(Value::Bool(b)) => *b,
            Some(_) => return Err(PolicyError::bad_key("untrained", "must be true or false")),
        };
        let name = match p.m.get("name") {
            Some(Value::String(s)) => s.clone(),
            _ => String::new(),
        };
        Ok(PolicyContract {
            name,
            source: source.to_string(),
            untrained,
            joint_names,
            joint_sdk,
            default_q,
            kp,
            kd,
            action_scale,
            action_clip,
            policy_dt,
            decimation,
            obs_input,
            action_output,
            recurrent,
            terms,
            held,
            weight_precision,
            leg_phase,
        })
    }
}

struct Parser<'a> {
    m: &'a Map<String, Value>,
    source: &'a str,
}

impl Parser<'_> {
    fn missing(&self, key: &str) -> PolicyError {
        PolicyError::MissingKey {
            key: key.into(),
            source_desc: self.source.into(),
        }
    }
    fn get(&self, key: &str) -> Result<&Value, PolicyError> {
        self.m.get(key).ok_or_else(|| self.missing(key))
    }
    fn string(&self, key: &str) -> Result<String, PolicyError> {
        self.get(key)?
            .as_str()
            .map(str::to_string)
            .ok_or_else(|| PolicyError::bad_key(key, "must be a string"))
    }
    fn strings(&self, key: &str) -> Result<Vec<String>, PolicyError> {
        match self.get(key)? {
            Value::Array(a) => a
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    v.as_str().map(str::to_string).ok_or_else(|| {
                        PolicyError::bad_key(key, format!("element {i} is not a string"))
                    })
                })
                .collect(),
            _ => Err(PolicyError::bad_key(key, "must be a list of strings")),
        }
    }
    fn float(&self, key: &str) -> Result<f64, PolicyError> {
        let v = self.get(key)?;
        let f = v
            .as_f64()
            .ok_or_else(|| PolicyError::bad_key(key, format!("{v} is not a number")))?;
        if !f.is_finite() {
            return Err(PolicyError::bad_key(key, "is not finite"));
        }
        Ok(f)
    }
    fn floats_n(&self, key: &str, n: usize) -> Result<Vec<f32>, PolicyError> {
        floats_of(key, self.get(key)?, Some(n))
    }
    fn scalar_or_n(&self, key: &str, n: usize) -> Result<Vec<f32>, PolicyError> {
        match self.get(key)? {
            Value::Number(_) => Ok(vec![self.float(key)? as f32; n]),
            v => floats_of(key, v, Some(n)),
        }
    }
}

fn floats_of(key: &str, v: &Value, n: Option<usize>) -> Result<Vec<f32>, PolicyError> {
    let Value::Array(a) = v else {
        return Err(PolicyError::bad_key(key, "must be a list of numbers"));
    };
    if let Some(n) = n {
        if a.len() != n {
            return Err(PolicyError::bad_key(
                key,
                format!("has {} values, joint_names has {n}", a.len()),
            ));
        }
    }
    a.iter()
        .enumerate()
        .map(|(i, x)| match x.as_f64() {
            Some(f) if f.is_finite() => Ok(f as f32),
            _ => Err(PolicyError::bad_key(
                key,
                format!("element {i} ({x}) is not a finite number"),
            )),
        })
        .collect()
}

fn parse_terms(p: &Parser, n: usize) -> Result<Vec<TermSpec>, PolicyError> {
    let obs = p.get("observation")?;
    let Value::Object(o) = obs else {
        return Err(PolicyError::bad_key(
            "observation",
            "must be an object {history_length, terms}",
        ));
    };
    let hist = o
        .get("history_length")
        .ok_or_else(|| PolicyError::MissingKey {
            key: "observation.history_length".into(),
            source_desc: p.source.into(),
        })?
        .as_u64()
        .filter(|&h| h >= 1)
        .ok_or_else(|| {
            PolicyError::bad_key("observation.history_length", "must be an integer ≥ 1")
        })? as usize;
    let Some(Value::Array(terms)) = o.get("terms") else {
        return Err(PolicyError::MissingKey {
            key: "observation.terms".into(),
            source_desc: p.source.into(),
        });
    };
    if terms.is_empty() {
        return Err(PolicyError::bad_key("observation.terms", "is empty"));
    }
    let mut out = Vec::with_capacity(terms.len());
    for (i, t) in terms.iter().enumerate() {
        let key = |k: &str| format!("observation.terms[{i}].{k}");
        let name = t
            .get("name")
            .and_then(|v| v.as_str())
            .ok_or_else(|| PolicyError::bad_key(&key("name"), "missing or not a string"))?;
        let kind = match name {
            "base_lin_vel" => TermKind::BaseLinVel,
            "base_ang_vel" => TermKind::BaseAngVel,
            "projected_gravity" => TermKind::ProjectedGravity,
            "joint_pos" => TermKind::JointPos,
            "joint_pos_rel" => TermKind::JointPosRel,
            "joint_vel" => TermKind::JointVel,
            "object_pos_b" => TermKind::ObjectPosB,
            "object_quat_b" => TermKind::ObjectQuatB,
            "last_action" => TermKind::LastAction,
            "goal_root_pos_b" => TermKind::GoalRootPosB,
            "goal_root_quat_b" => TermKind::GoalRootQuatB,
            "goal_joint_pos" => TermKind::GoalJointPos,
            "goal_object_pos_b" => TermKind::GoalObjectPosB,
            "goal_object_quat_b" => TermKind::GoalObjectQuatB,
            "velocity_command" => TermKind::VelocityCommand,
            "command_lin_vel" => TermKind::CommandLinVel,
            "command_ang_vel" => TermKind::CommandAngVel,
            "sin_phase" => TermKind::SinPhase,
            "cos_phase" => TermKind::CosPhase,
            "gait_phase" => {
                let period = t
                    .get("period")
                    .and_then(|v| v.as_f64())
                    .filter(|&x| x > 0.0)
                    .ok_or_else(|| {
                        PolicyError::bad_key(
                            &key("period"),
                            "gait_phase needs a positive period (s)",
                        )
                    })?;
                TermKind::GaitPhase { period }
            }
            other => return Err(PolicyError::UnknownTerm(other.to_string())),
        };
        let dim = kind.dim(n);
        let scale = match t.get("scale") {
            None => vec![1.0; dim],
            Some(Value::Number(x)) => vec![x.as_f64().unwrap_or(f64::NAN) as f32; dim],
            Some(v) => floats_of(&key("scale"), v, Some(dim)).map_err(|_| {
                PolicyError::bad_key(
                    &key("scale"),
                    format!("must be a number or {dim} numbers for '{name}'"),
                )
            })?,
        };
        if scale.iter().any(|s| !s.is_finite()) {
            return Err(PolicyError::bad_key(&key("scale"), "is not finite"));
        }
        let clip = match t.get("clip") {
            None | Some(Value::Null) => None,
            Some(Value::Number(x)) => {
                let c = x.as_f64().unwrap_or(-1.0) as f32;
                if c <= 0.0 {
                    return Err(PolicyError::bad_key(&key("clip"), "must be positive"));
                }
                Some((-c, c))
            }
            Some(v) => {
                let c = floats_of(&key("clip"), v, Some(2))?;
                if c[0] >= c[1] {
                    return Err(PolicyError::bad_key(
                        &key("clip"),
                        "lower bound must be below the upper bound",
                    ));
                }
                Some((c[0], c[1]))
            }
        };
        let history = match t.get("history_length") {
            None => hist,
            Some(v) => v.as_u64().filter(|&h| h >= 1).ok_or_else(|| {
                PolicyError::bad_key(&key("history_length"), "must be an integer ≥ 1")
            })? as usize,
        };
        out.push(TermSpec {
            kind,
            scale,
            clip,
            history,
            dim,
        });
    }
    Ok(out)
}

fn parse_leg_phase(p: &Parser, terms: &[TermSpec]) -> Result<Option<LegPhase>, PolicyError> {
    let used = terms
        .iter()
        .any(|t| matches!(t.kind, TermKind::SinPhase | TermKind::CosPhase));
    let v = match p.m.get("leg_phase") {
        None | Some(Value::Null) if used => return Err(p.missing("leg_phase")),
        None | Some(Value::Null) => return Ok(None),
        Some(v) => v,
    };
    let num = |k: &str| -> Result<f64, PolicyError> {
        v.get(k)
            .and_then(|x| x.as_f64())
            .filter(|x| x.is_finite())
            .ok_or_else(|| {
                PolicyError::bad_key(&format!("leg_phase.{k}"), "missing or not a finite number")
            })
    };
    let period = num("period")?;
    if period <= 0.0 {
        return Err(PolicyError::bad_key("leg_phase.period", "must be positive"));
    }
    // Read as f64 (the start phases are π and 0; π must stay f64's π).
    let start = match v.get("start").and_then(|s| s.as_array()).map(|a| {
        a.iter()
            .filter_map(|x| x.as_f64().filter(|x| x.is_finite()))
            .collect::<Vec<f64>>()
    }) {
        Some(a) if a.len() == 2 => [a[0], a[1]],
        _ => {
            return Err(PolicyError::bad_key(
                "leg_phase.start",
                "must be two finite numbers (rad)",
            ))
        }
    };
    let stand_below = num("stand_below")?;
    if stand_below < 0.0 {
        return Err(PolicyError::bad_key(
            "leg_phase.stand_below",
            "must not be negative",
        ));
    }
    Ok(Some(LegPhase {
        period,
        start,
        stand: num("stand")?,
        stand_below,
    }))
}

fn parse_held(p: &Parser, driven: &[usize]) -> Result<Vec<HeldJoint>, PolicyError> {
    let undriven: Vec<usize> = (0..kino_robot::NUM_JOINTS)
        .filter(|j| !driven.contains(j))
        .collect();
    let list = match p.m.get("held_joints") {
        Some(Value::Array(a)) => a.as_slice(),
        Some(_) => {
            return Err(PolicyError::bad_key(
                "held_joints",
                "must be a list of {name, q, kp, kd}",
            ))
        }
        None if undriven.is_empty() => &[],
        None => return Err(p.missing("held_joints")),
    };
    let mut held = Vec::with_capacity(list.len());
    for (i, e) in list.iter().enumerate() {
        let key = |k: &str| format!("held_joints[{i}].{k}");
        let name = e
            .get("name")
            .and_then(|v| v.as_str())
            .ok_or_else(|| PolicyError::bad_key(&key("name"), "missing or not a string"))?;
        let sdk = kino_robot::joint_index(name).ok_or_else(|| PolicyError::UnknownJoint {
            key: "held_joints".into(),
            name: name.into(),
            index: i,
        })?;
        if driven.contains(&sdk) {
            return Err(PolicyError::bad_key(
                &key("name"),
                format!("'{name}' is driven by the policy and cannot also be held"),
            ));
        }
        if let Some(first) = held.iter().position(|h: &HeldJoint| h.sdk == sdk) {
            return Err(PolicyError::DuplicateJoint {
                key: "held_joints".into(),
                name: name.into(),
                first,
                second: i,
            });
        }
        let num = |k: &str| -> Result<f32, PolicyError> {
            e.get(k)
                .and_then(|v| v.as_f64())
                .filter(|x| x.is_finite())
                .map(|x| x as f32)
                .ok_or_else(|| PolicyError::bad_key(&key(k), "missing or not a finite number"))
        };
        let h = HeldJoint {
            sdk,
            q: num("q")?,
            kp: num("kp")?,
            kd: num("kd")?,
        };
        if h.kp < 0.0 || h.kd < 0.0 {
            return Err(PolicyError::bad_key(
                &key("kp"),
                "gains must be non-negative",
            ));
        }
        held.push(h);
    }
    if let Some(&j) = undriven.iter().find(|j| !held.iter().any(|h| h.sdk == **j)) {
        return Err(PolicyError::bad_key(
            "held_joints",
            format!(
                "joint '{}' is neither driven by the policy nor held",
                kino_robot::JOINTS[j].name
            ),
        ));
    }
    Ok(held)
}

/// Flat `metadata_props` (BeyondMimic / mjlab style) → the JSON contract. Values that parse as JSON are used as
/// JSON; otherwise comma-separated lists become lists of numbers (when every item is one) or strings.
/// Key aliases: `kp`/`joint_stiffness`, `kd`/`joint_damping`, `dof_names`/`joint_names`; observation terms from
/// `observation_names` with `observation_history_lengths` / `observation_terms_scale` / `observation_terms_clip`.
/// Integral values become JSON integers so that counts (history lengths) read as integers.
fn number(f: f64) -> Value {
    if f.fract() == 0.0 && f.abs() < 1e15 {
        Value::from(f as i64)
    } else {
        Value::from(f)
    }
}

fn flat_metadata(md: &[(String, String)]) -> Result<Map<String, Value>, PolicyError> {
    let parse = |s: &str| -> Value {
        if let Ok(v) = serde_json::from_str::<Value>(s) {
            return v;
        }
        let items: Vec<&str> = s
            .split(',')
            .map(str::trim)
            .filter(|x| !x.is_empty())
            .collect();
        if items.iter().all(|x| x.parse::<f64>().is_ok()) {
            Value::Array(
                items
                    .iter()
                    .map(|x| number(x.parse::<f64>().expect("checked")))
                    .collect(),
            )
        } else {
            Value::Array(items.iter().map(|x| Value::String(x.to_string())).collect())
        }
    };
    let mut m = Map::new();
    for (k, v) in md {
        let key = match k.as_str() {
            "kp" => "joint_stiffness",
            "kd" => "joint_damping",
            "dof_names" => "joint_names",
            other => other,
        };
        let val = match key {
            "observation_input" | "action_output" | "name" | "weight_precision" => {
                Value::String(v.clone())
            }
            _ => parse(v),
        };
        m.insert(key.to_string(), val);
    }
    if let Some(Value::Array(names)) = m.get("observation_names").cloned() {
        let at = |key: &str, i: usize| {
            m.get(key)
                .and_then(|v| v.as_array())
                .and_then(|a| a.get(i))
                .cloned()
        };
        // The group length is only implied when every term carries its own; otherwise it must be given.
        let per_term = m
            .get("observation_history_lengths")
            .and_then(|v| v.as_array())
            .map(|a| a.len())
            == Some(names.len());
        let hist = match m.get("observation_history_length") {
            Some(h) => Some(h.clone()),
            None if per_term => Some(serde_json::json!(1)),
            None => None,
        };
        let terms: Vec<Value> = names
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let mut t = Map::new();
                t.insert("name".into(), name.clone());
                for (src, dst) in [
                    ("observation_history_lengths", "history_length"),
                    ("observation_terms_scale", "scale"),
                    ("observation_terms_clip", "clip"),
                ] {
                    if let Some(v) = at(src, i) {
                        t.insert(dst.into(), v);
                    }
                }
                Value::Object(t)
            })
            .collect();
        let mut obs = serde_json::json!({ "terms": terms });
        if let Some(h) = hist {
            obs["history_length"] = h;
        }
        m.insert("observation".into(), obs);
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(extra: &[(&str, &str)]) -> Vec<(String, String)> {
        let base = [
            ("joint_names", "right_hip_pitch_joint,left_hip_pitch_joint"),
            ("joint_stiffness", "40.179,40.179"),
            ("kd", "2.558,2.558"),
            ("default_joint_pos", "-0.312,-0.312"),
            ("action_scale", "0.548"),
            ("policy_dt", "0.02"),
            ("decimation", "10"),
            ("observation_input", "obs"),
            ("action_output", "actions"),
            ("recurrent", "[]"),
            (
                "observation_names",
                "base_ang_vel,joint_pos_rel,last_action",
            ),
            ("observation_history_lengths", "5,5,1"),
            ("observation_terms_scale", "0.25,1.0,1.0"),
        ];
        base.iter()
            .chain(extra)
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    #[test]
    fn flat_beyondmimic_style_metadata_props_become_the_same_contract() {
        let held: Vec<String> = kino_robot::JOINTS
            .iter()
            .filter(|j| j.name != "left_hip_pitch_joint" && j.name != "right_hip_pitch_joint")
            .map(|j| format!(r#"{{"name":"{}","q":0,"kp":50,"kd":1}}"#, j.name))
            .collect();
        let held = format!("[{}]", held.join(","));
        let c = PolicyContract::locate(
            Path::new("/nonexistent/p.onnx"),
            &flat(&[("held_joints", &held)]),
        )
        .unwrap();
        assert_eq!(c.joint_sdk, vec![6, 0]);
        assert_eq!(c.action_scale, vec![0.548, 0.548]);
        assert_eq!(c.kd, vec![2.558, 2.558]);
        assert_eq!(c.terms.len(), 3);
        assert_eq!((c.terms[0].history, c.terms[0].scale[0]), (5, 0.25));
        assert_eq!(c.obs_dim(), 3 * 5 + 2 * 5 + 2);
        assert_eq!(c.held.len(), 27);
        assert!(c.source.contains("flat"));
    }

    #[test]
    fn a_policy_driving_only_some_joints_must_say_how_the_others_are_held() {
        let err = PolicyContract::locate(Path::new("/nonexistent/p.onnx"), &flat(&[])).unwrap_err();
        assert!(
            matches!(err, PolicyError::MissingKey { ref key, .. } if key == "held_joints"),
            "{err}"
        );
    }

    #[test]
    fn an_unknown_observation_term_is_refused_by_name() {
        let mut md = flat(&[]);
        md.retain(|(k, _)| k != "observation_names");
        md.push((
            "observation_names".into(),
            "command,joint_pos_rel,last_action".into(),
        ));
        let err = PolicyContract::locate(Path::new("/nonexistent/p.onnx"), &md).unwrap_err();
        assert!(
            matches!(err, PolicyError::UnknownTerm(ref t) if t == "command"),
            "{err}"
        );
    }

    #[test]
    fn phase_terms_without_a_leg_phase_clock_are_refused_naming_the_key() {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../weights/holosoma_g1_29dof_loco.json"
        ))
        .unwrap();
        let Value::Object(mut m) = serde_json::from_str::<Value>(&text).unwrap() else {
            panic!("contract is an object")
        };
        let c = PolicyContract::from_map(&m, "test").unwrap();
        let lp = c
            .leg_phase
            .expect("the holosoma contract declares its clock");
        assert_eq!(lp.start, [0.0, std::f64::consts::PI]);
        assert_eq!(
            (lp.period, lp.stand, lp.stand_below),
            (1.0, std::f64::consts::PI, 0.01)
        );
        m.remove("leg_phase");
        let err = PolicyContract::from_map(&m, "test").unwrap_err();
        assert!(
            matches!(err, PolicyError::MissingKey { ref key, .. } if key == "leg_phase"),
            "{err}"
        );
    }
}
