#![doc = include_str!("../README.md")]

mod checkpoint;
mod config;
mod conv;
mod dense;
mod driver;
mod error;
mod grad;
mod input;
mod lock;
mod model;
mod param;
mod pool;
mod sgemm;
mod train;

pub use checkpoint::{Checkpoint, CheckpointError, CHECKPOINT_FORMAT, MAX_CHECKPOINT_BYTES};
pub use config::{
    FlopCount, InputNormalization, InputShape, ModelConfig, ParamSpec, ACTIONS, MAX_IMAGE_CHANNELS, MAX_IMAGE_SIDE,
    MAX_INPUT_VALUES, MAX_KERNEL, MAX_LAYERS, MAX_LAYER_WIDTH, MAX_LIDAR_RAYS, MAX_PARAMS, PAPER_INPUTS,
};
pub use conv::{conv2d, Activation, Conv2dSpec, ConvGeometry, Padding, Shape4};
pub use dense::{dense, DenseSpec, Shape2};
pub use driver::{
    alternates_turns, check_features, check_fits, decide_policy, PolicyDriven, PolicyDriverError, PolicyDriverPlugin,
    PolicyDriverSettings, PolicyModel, PolicyScratch, PolicySystems, NUDGE_WINDOW, POLICY,
};
pub use error::PolicyError;
pub use input::{push_previous_action, ImageData, InputBatch, InputLayout, InputRows, Predictions};
pub use lock::CheckpointLock;
pub use model::{ImageTensor, LidarTensor, LogitsTensor, PolicyNet};
pub use param::Param;
pub use train::{check_class_weights, StepStats, TrainConfig};

/// The usual imports for running and training a policy.
pub mod prelude {
    pub use crate::{
        Checkpoint, ImageData, InputBatch, InputNormalization, ModelConfig, PolicyDriverPlugin, PolicyDriverSettings,
        PolicyError, PolicyModel, PolicyNet, Predictions, TrainConfig,
    };
}
