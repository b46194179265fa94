//! One module per subcommand: parse → call → print.
pub mod bench;
pub mod chaos;
pub mod demo;
pub mod eval;
pub mod fault;
pub mod keyframes;
pub mod path;
pub mod policy;
pub mod record;
pub mod retarget;
pub mod rt;
pub mod sim;
pub mod up;
