//! rsma-platoon (placeholder; see docs/MODEL.md).
