//! Policy runtime of KINO-RT: the policy contract, the ONNX loader, an allocation-free f32 executor, the
//! observation builder, the action mapping with its safety layer, and the 500 Hz policy controller.
//!
//! # Using a policy in the control loop
//! ```no_run
//! use kino_policy::{ActionOutput, ObservationInput, Policy, PolicyController};
//! # fn main() -> Result<(), kino_policy::PolicyError> {
//! // Outside the RT loop: load (reads the sidecar JSON or metadata_props), compile, preallocate.
//! let policy = Policy::load("weights/my_policy.onnx")?;
//! let c = policy.contract();
//! println!("{} joints, every {} ticks", c.num_joints(), c.decimation);
//! let mut ctl = PolicyController::new(policy);
//! ctl.reset(); // on controller entry: recurrent state, history and previous action cleared
//! // Inside the loop, every 2 ms: fill the input from the latest state/goal, get SDK-order targets and gains.
//! let input = ObservationInput::default();
//! let mut out = ActionOutput::default();
//! let ran_policy = ctl.step(&input, &mut out); // no allocation, no locks, no syscalls
//! # let _ = ran_policy; Ok(()) }
//! ```
//! `PolicyController::step` runs the policy every `decimation` ticks (the contract's policy period over the
//! 500 Hz loop) and holds the targets between policy steps. `ActionOutput` carries `q_target`, `kp`, `kd` for
//! all 29 joints in SDK order plus a [`SafetyStatus`]: a non-finite policy output yields damping, targets
//! beyond the joint limits are clamped. Joints the policy does not drive are held with the contract's
//! `held_joints` targets and gains.
//!
//! # Pieces
//! - [`contract`]: the metadata keys and their validation (see `weights/README.md`).
//! - [`onnx`] + [`compile`] + [`exec`]: ONNX → IR → preallocated program (dense layers, fused LSTM cell,
//!   elementwise ops, slices, concats); unsupported ops are refused by name and node.
//! - [`kernels`]: matrix-vector products over f32 / f16 / bf16 weights, portable with an AVX2+FMA variant
//!   selected at run time on x86-64; vectorisable exp/tanh/sigmoid.
//! - [`obs`], [`action`], [`controller`]: observation terms with history, action mapping, the controller.
//! - [`holosoma`]: where the holosoma-inference G1 29-DoF locomotion ONNX files are installed.
//! - [`runner`], [`reference`], [`testpolicy`]: CSV evaluation, onnxruntime reference, the untrained
//!   KINO-layout test policy (`kino bench policy` lives in `kino_benchmarks`).
pub mod action;
pub mod compile;
pub mod contract;
pub mod controller;
pub mod error;
pub mod exec;
pub mod holosoma;
pub mod kernels;
pub mod obs;
pub mod onnx;
pub mod policy;
pub mod reference;
pub mod runner;
pub mod testpolicy;

pub use action::{ActionMap, ActionOutput, SafetyStatus, DAMPING_KD};
pub use compile::{compile, CompileOptions};
pub use contract::{LegPhase, PolicyContract, TermKind, CONTROL_DT};
pub use controller::PolicyController;
pub use error::PolicyError;
pub use exec::Executor;
pub use kernels::{Isa, WeightPrecision};
pub use obs::{projected_gravity, GoalInput, ObservationBuilder, ObservationInput};
pub use policy::{LoadOptions, Policy};
