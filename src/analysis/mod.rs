//! Motion analysis, pure: motion type (walk / run / jump) and perturbation detection with
//! estimated force features. Everything takes a [`crate::mocap::Clip`] in metres and a
//! [`crate::physics::body::BodyModel`] and returns values.

pub mod cyclic;
pub mod gait;
pub mod jump;
pub mod motion;
pub mod perturbation;
pub mod signal;
pub mod support;
pub mod trace;
pub mod window;

pub use motion::{
    MotionFeatures, Thresholds, classify, classify_features, classify_features_with,
    classify_window, features,
};
pub use perturbation::{
    Detection, DetectorConfig, NoiseLevel, Statistic, detect, detect_window, detect_with,
};
