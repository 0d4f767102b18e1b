//! eval stage.
