//! Shared helpers for tfa's workspace-level integration tests.
