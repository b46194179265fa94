//! One module per area; each is owned by the library it fronts.
pub mod bench;
pub mod bridge;
pub mod demo;
pub mod eval_map;
pub mod keyframes;
pub mod path;
pub mod policy;
pub mod record;
pub mod retarget;
pub mod sim;
pub mod up;
