//! The plant-in-the-loop backend and the offline simulator built on it.

pub mod batch;
pub mod metrics;
pub mod outputs;
pub mod plant;
pub mod robustness;
pub mod runner;
pub mod scenario;
