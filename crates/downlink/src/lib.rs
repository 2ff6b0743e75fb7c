//! rsma-downlink (placeholder; see docs/MODEL.md).
