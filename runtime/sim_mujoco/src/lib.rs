//! MuJoCo physics backend for the G1 (sim-to-sim).
