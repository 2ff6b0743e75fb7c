//! rsma-system (placeholder; see docs/MODEL.md).
