//! Evaluation: the metrics (rectangle metric, mask AP50 / mean IoU, where a cascade's grasps
//! land) and the dataset layouts they are computed on.

pub mod datasets;
pub mod metrics;
