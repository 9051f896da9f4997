//! The checkpoint format now lives in [`crate::checkpoint`] (every learner writes it); this path
//! is kept so existing code keeps working.

pub use crate::checkpoint::*;
