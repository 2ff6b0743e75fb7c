//! rsma-learning (placeholder; see docs/MODEL.md).
