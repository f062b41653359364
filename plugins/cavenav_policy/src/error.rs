//! Errors of building, running and training the network.

use dfdx::tensor::CpuError;

/// What went wrong in the network, its inputs or a training step.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// The model configuration cannot describe a network.
    #[error("invalid model config `{name}`: {why}")]
    Config {
        /// The config's name.
        name: String,
        /// What is wrong with it.
        why: String,
    },
    /// A convolution's input, kernel, stride or padding do not fit together.
    #[error("convolution shape: {0}")]
    ConvShape(String),
    /// An input buffer or tensor has the wrong size.
    #[error("{what}: expected {expected}, got {found}")]
    Input {
        /// Which input.
        what: &'static str,
        /// What was expected.
        expected: String,
        /// What was given.
        found: String,
    },
    /// The loss of a training step was NaN or infinite; the weights were left unchanged.
    #[error("non-finite loss {loss} in a training step; the update was not applied")]
    NonFiniteLoss {
        /// The offending loss value.
        loss: f32,
    },
    /// A parameter had no gradient after the backward pass (a bug in the model's wiring).
    #[error("parameter `{0}` received no gradient")]
    MissingGradient(String),
    /// The dfdx CPU device failed (out of memory, or a tensor of the wrong length).
    #[error("dfdx CPU device: {0}")]
    Device(#[from] CpuError),
}
