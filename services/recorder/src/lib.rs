//! Records every bus topic to MCAP; inspection, recovery and replay.
