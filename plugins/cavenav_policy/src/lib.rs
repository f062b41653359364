#![doc = include_str!("../README.md")]

mod checkpoint;
mod config;
mod conv;
mod dense;
mod driver;
mod error;
mod grad;
mod input;
mod model;
mod param;
mod pool;
mod sgemm;
mod train;

pub use checkpoint::{CHECKPOINT_FORMAT, Checkpoint, CheckpointError};
pub use config::{FlopCount, InputNormalization, InputShape, ModelConfig, PAPER_INPUTS, ParamSpec};
pub use conv::{Activation, Conv2dSpec, ConvGeometry, Padding, Shape4, conv2d};
pub use dense::{DenseSpec, Shape2, dense};
pub use driver::{
    NUDGE_WINDOW, POLICY, PolicyDriven, PolicyDriverError, PolicyDriverPlugin, PolicyDriverSettings, PolicyModel,
    PolicyScratch, PolicySystems, alternates_turns, check_features, check_fits, decide_policy,
};
pub use error::PolicyError;
pub use input::{ImageData, InputBatch, InputLayout, InputRows, Predictions, push_previous_action};
pub use model::{ImageTensor, LidarTensor, LogitsTensor, PolicyNet};
pub use param::Param;
pub use train::{check_class_weights, StepStats, TrainConfig};

/// The usual imports for running and training a policy.
pub mod prelude {
    pub use crate::{
        Checkpoint, ImageData, InputBatch, InputNormalization, ModelConfig, PolicyDriverPlugin,
        PolicyDriverSettings, PolicyError, PolicyModel, PolicyNet, Predictions, TrainConfig,
    };
}
