//! Events and diagnostics: they read each step's state and never step it.

pub mod arch;
pub mod liftoff;
pub mod series;
pub mod snap;
