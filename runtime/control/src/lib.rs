//! The 500 Hz control process: controllers, safety layer, statistics.
