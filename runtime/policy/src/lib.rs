//! Policy contract, ONNX loader, allocation-free executor, observation builder, action mapping.
pub mod compile;
pub mod error;
pub mod exec;
pub mod kernels;
pub mod onnx;
pub use compile::{compile, CompileOptions};
pub use error::PolicyError;
pub use exec::Executor;
pub use kernels::{Isa, WeightPrecision};
