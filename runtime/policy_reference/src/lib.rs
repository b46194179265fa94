//! The references the policy runtime is checked and measured against, which start Python (the project's venv):
//! onnxruntime ([`reference`]), the generator of the untrained KINO-layout test policy ([`testpolicy`]) and the
//! lookup of the installed holosoma-inference package ([`holosoma`]).
//!
//! They live apart from `kino_policy` so that the crate the control loop links starts no process; tests,
//! benchmarks and tools take them from here. Errors are `kino_policy::PolicyError` (`Reference` for a failed
//! Python run, `Io` for files), as the policy runtime's callers already handle it.
pub mod holosoma;
pub mod reference;
pub mod testpolicy;
