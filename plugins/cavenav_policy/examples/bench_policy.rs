//! Speed of the paper's network on this machine: GEMM peak, training step, inference.
//!
//! ```text
//! cargo run --release -p cavenav_policy --example bench_policy [-- --steps 15 --config fast --json FILE]
//! ```
//!
//! `--json FILE` also writes the timings (`train` and `inference`: batch, median, min and CPU ms
//! per call, samples/s), which `tools/bench_policy_turns.py` reads.
//!
//! FLOPs are counted as 2 per multiply-add of the matrix products
//! ([`ModelConfig::flops_per_sample`]): forward = conv + dense products; backward = weight
//! gradients of every layer + input gradients of every layer except the two that read the
//! observation (conv.0 and lidar.0). Element-wise work (ReLU, bias, softmax) is not counted.
//! For the paper: 36.7 MFLOP forward + 70.4 MFLOP backward = 107.1 MFLOP per sample.
#![allow(unsafe_code)] // Only to call `gemm::gemm` for the peak measurement.

use std::time::Instant;

use cavenav_policy::{ImageData, InputBatch, ModelConfig, PolicyNet, TrainConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Median and minimum wall time of `runs` calls of `f` (after one warm-up call), in seconds,
/// and the CPU time all threads of this process spent per call (Linux only; `None` elsewhere).
fn measure(runs: usize, mut f: impl FnMut()) -> (f64, f64, Option<f64>) {
    f();
    let cpu_before = cpu_seconds();
    let mut times: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect();
    let cpu = cpu_before.zip(cpu_seconds()).map(|(a, b)| (b - a) / runs as f64);
    times.sort_by(f64::total_cmp);
    (times[runs / 2], times[0], cpu)
}

/// Seconds all threads of this process have run on a CPU so far, from
/// `/proc/self/task/*/schedstat` (the other machine's load does not count).
fn cpu_seconds() -> Option<f64> {
    let mut total_ns = 0u64;
    for task in std::fs::read_dir("/proc/self/task").ok()? {
        let stat = std::fs::read_to_string(task.ok()?.path().join("schedstat")).ok()?;
        total_ns += stat.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(total_ns as f64 * 1e-9)
}

/// `, 12.3 ms CPU` when the CPU time is known.
fn cpu_note(cpu: Option<f64>) -> String {
    cpu.map(|c| format!(", {:6.1} ms CPU", c * 1e3)).unwrap_or_default()
}

/// GFLOP/s of an `n x n x n` single-precision product with the gemm crate.
fn gemm_peak(n: usize, parallelism: gemm::Parallelism) -> f64 {
    let a = vec![1.0f32; n * n];
    let b = vec![1.0f32; n * n];
    let mut c = vec![0.0f32; n * n];
    let (_, best, _) = measure(10, || {
        let s = n as isize;
        // SAFETY: three dense row-major n x n matrices of exactly n * n elements each.
        unsafe {
            gemm::gemm(
                n,
                n,
                n,
                c.as_mut_ptr(),
                1,
                s,
                false,
                a.as_ptr(),
                1,
                s,
                b.as_ptr(),
                1,
                s,
                0.0,
                1.0,
                false,
                false,
                false,
                parallelism,
            );
        }
    });
    2.0 * (n * n * n) as f64 / best / 1e9
}

/// A random batch of `n` observations of the config's shape.
fn batch_data(config: &ModelConfig, n: usize, rng: &mut ChaCha8Rng) -> (Vec<u8>, Vec<f32>, Vec<usize>) {
    let pixels = n * config.image_height * config.image_width * config.image_channels;
    let images = (0..pixels).map(|_| rng.random()).collect();
    let lidar = (0..n * config.vector_inputs()).map(|_| rng.random_range(0.0..0.93)).collect();
    let labels = (0..n).map(|_| rng.random_range(0..config.actions)).collect();
    (images, lidar, labels)
}

/// One timing as JSON.
fn timing(batch: usize, (median, best, cpu): (f64, f64, Option<f64>)) -> serde_json::Value {
    serde_json::json!({
        "batch": batch,
        "median_ms": median * 1e3,
        "min_ms": best * 1e3,
        "cpu_ms": cpu.map(|c| c * 1e3),
        "samples_per_s": batch as f64 / median,
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut steps = 15;
    let mut json = None;
    let mut config = ModelConfig::paper();
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--steps" => steps = args.next().ok_or("--steps needs a number")?.parse()?,
            "--config" => {
                let name = args.next().ok_or("--config needs a name")?;
                config = ModelConfig::builtin(&name)
                    .ok_or_else(|| format!("no built-in config `{name}`: {:?}", ModelConfig::BUILTIN))?;
            }
            "--json" => json = Some(args.next().ok_or("--json needs a file")?),
            other => {
                return Err(format!("unknown argument `{other}` (use --steps N, --config NAME, --json FILE)").into())
            }
        }
    }
    let threads = rayon::current_num_threads();
    println!("threads: {threads} (rayon); wall times, plus CPU time of all threads per call");
    println!(
        "gemm f32 peak, 1024^3: {:.1} GFLOP/s on {threads} threads, {:.1} GFLOP/s on 1 thread",
        gemm_peak(1024, gemm::Parallelism::Rayon(threads)),
        gemm_peak(1024, gemm::Parallelism::None)
    );

    let flops = config.flops_per_sample()?;
    let mut net = PolicyNet::init(&config, 0)?;
    println!(
        "`{}` network: {} parameters, {:.1} MFLOP forward + {:.1} MFLOP backward per sample",
        config.name,
        net.num_params(),
        flops.forward as f64 / 1e6,
        flops.backward as f64 / 1e6
    );
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let train = TrainConfig::default();
    let (mut train_timings, mut inference_timings) = (Vec::new(), Vec::new());

    for batch in [32, 1] {
        let (images, lidar, labels) = batch_data(&config, batch, &mut rng);
        let input = InputBatch { images: ImageData::U8(&images), lidar: &lidar };
        let mut failure = None;
        let (median, best, cpu) = measure(steps, || {
            if let Err(e) = net.train_step(&input, &labels, &train) {
                failure = Some(e);
            }
        });
        if let Some(e) = failure {
            return Err(e.into());
        }
        train_timings.push(timing(batch, (median, best, cpu)));
        let step_flops = (flops.forward + flops.backward) as f64 * batch as f64;
        println!(
            "train step, batch {batch:>3}: median {:7.2} ms (min {:7.2}{}), {:7.1} samples/s, {:5.1} GFLOP/s",
            median * 1e3,
            best * 1e3,
            cpu_note(cpu),
            batch as f64 / median,
            step_flops / median / 1e9
        );
    }

    for (batch, runs) in [(1, 50), (64, 10), (256, 5)] {
        let (images, lidar, _) = batch_data(&config, batch, &mut rng);
        let input = InputBatch { images: ImageData::U8(&images), lidar: &lidar };
        let mut failure = None;
        let (median, best, cpu) = measure(runs, || {
            if let Err(e) = net.predict(&input) {
                failure = Some(e);
            }
        });
        if let Some(e) = failure {
            return Err(e.into());
        }
        inference_timings.push(timing(batch, (median, best, cpu)));
        println!(
            "inference,  batch {batch:>3}: median {:7.2} ms (min {:7.2}{}), {:7.1} samples/s, {:5.1} GFLOP/s",
            median * 1e3,
            best * 1e3,
            cpu_note(cpu),
            batch as f64 / median,
            flops.forward as f64 * batch as f64 / median / 1e9
        );
    }
    if let Some(path) = json {
        let results = serde_json::json!({
            "config": config.name,
            "threads": threads,
            "parameters": net.num_params(),
            "train": train_timings,
            "inference": inference_timings,
        });
        std::fs::write(&path, serde_json::to_string_pretty(&results)?).map_err(|e| format!("--json {path}: {e}"))?;
        println!("wrote {path}");
    }
    Ok(())
}
