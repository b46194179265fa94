//! Tangent-aligned arc / Dubins path planner with greedy intermediate goals, as a service.
