//! The paper's event-driven planning loop and the built-in task planner.
