//! Multi-process tests: fault injection, isolation, end-to-end runs.
