//! For tests that need a GPU, in this crate and others: open one, or skip loudly.

use crate::{GpuError, GpuSensors};

/// The environment variable that turns a missing GPU from a skip into a failure.
pub const REQUIRE_GPU_VAR: &str = "CAVENAV_REQUIRE_GPU";

/// Opens the GPU for the test named `test`, or returns `None` after printing a loud
/// `SKIPPED: no GPU adapter (...)` line to stderr when there is none (the line bypasses the test
/// harness's capture, so it shows in a plain `cargo test`).
///
/// Panics (failing the test) when `CAVENAV_REQUIRE_GPU=1` is set and no adapter opens, and when
/// an adapter exists but fails to start (a broken driver is not "no GPU").
pub fn gpu_or_skip(test: &str) -> Option<GpuSensors> {
    match GpuSensors::new() {
        Ok(gpu) => {
            eprintln!("{test}: running on {}", gpu.adapter());
            Some(gpu)
        }
        Err(e) => {
            let required = std::env::var(REQUIRE_GPU_VAR).is_ok_and(|v| v == "1");
            assert!(!required, "{test}: {REQUIRE_GPU_VAR}=1 but the GPU cannot be used: {e}");
            assert!(
                matches!(e, GpuError::NoAdapter { .. } | GpuError::Unsuitable { .. }),
                "{test}: an adapter exists but failed: {e}"
            );
            let detail = match &e {
                GpuError::NoAdapter { backends, reason } => format!("{backends}: {reason}"),
                other => other.to_string(),
            };
            let line = format!(
                "SKIPPED: no GPU adapter ({detail}) -- {test} did not run; set {REQUIRE_GPU_VAR}=1 to fail instead\n"
            );
            // Straight to the stderr handle: `eprintln!` would be captured by the test harness.
            let _ = std::io::Write::write_all(&mut std::io::stderr(), line.as_bytes());
            None
        }
    }
}
