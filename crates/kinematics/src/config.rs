//! Robot model files (placeholder).
