//! Cross-crate integration tests for lightmesh; see `tests/`.
