//! outputs stage.
