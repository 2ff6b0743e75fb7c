//! CSV / JSON output (todo)
