//! Helpers shared by the integration tests (process spawning, run-directory checks).
