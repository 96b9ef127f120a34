//! Deterministic generator of synthetic test shapes.
