#!/usr/bin/env python3
"""The paper's fusion network in PyTorch (CPU): training-step and inference speed, for a ratio
against cavenav's dfdx implementation (`cargo run --release -p cavenav_policy --example bench_policy`).

Usage: python3 tools/bench_torch.py [--config paper|fast] [--threads 2] [--steps 20] [--batch 32] [--json FILE]

`--config fast` builds cavenav's `fast` model config instead (the pipeline's: the same layers
with stride-2 convolutions, TensorFlow "same" padding 1 before and 1 after, and the previous
action's one-hot appended to the LiDAR input, 23 values; 551,675 parameters).

The network is the `paper` model config exactly: image 64x64x3 (NHWC, u8 / 255) -> Conv2D 8
4x4 "same" (TensorFlow padding: 1 before, 2 after) ReLU -> Conv2D 16 4x4 same ReLU -> flatten
in NHWC order (Keras') 65,536; LiDAR 20 -> Dense 64 ReLU -> Dense 64 ReLU; concatenate, image
features first (65,600) -> Dense 128, 64, 32, 16 ReLU -> Dense 3 logits. 8,415,803 parameters,
Glorot-uniform kernels, zero biases, plain SGD (lr 0.01), mean categorical cross-entropy.

A training step is what cavenav's `PolicyNet::train_step` does: u8 images to f32 / 255,
forward, loss, backward, SGD update. Inference is what `PolicyNet::predict` does: the same
conversion, forward and softmax, under `torch.no_grad()`. Times are medians of wall time after
warm-up calls; the CPU time of all the process's threads per call is printed beside them.

FLOPs are counted as cavenav counts them (`ModelConfig::flops_per_sample`): 2 per multiply-add
of the matrix products; forward = conv + dense products; backward = weight gradients of every
layer + input gradients of every layer except the two that read the observation (conv 0 and
LiDAR 0); element-wise work is not counted. For the paper: 36.75 MFLOP forward + 70.35 MFLOP
backward = 107.10 MFLOP per training sample (2.91x forward).

Needs PyTorch (CPU is enough), see tools/README.md. Exits 2 when torch cannot be imported,
1 on a bad argument or an unwritable --json path.
"""

import argparse
import json
import os
import platform
import statistics
import sys
import time
import warnings

# Per model config: convolution stride, whether the previous action's one-hot is an input, and
# the parameter count cavenav gives it.
CONFIGS = {
    "paper": {"stride": 1, "previous_action": False, "params": 8_415_803},
    "fast": {"stride": 2, "previous_action": True, "params": 551_675},
}
IMAGE_SHAPE = (64, 64, 3)  # height, width, channels (NHWC)
CONV_FILTERS = (8, 16)
KERNEL = 4
LIDAR_RAYS = 20
LIDAR_WIDTHS = (64, 64)
HEAD_WIDTHS = (128, 64, 32, 16)
ACTIONS = 3
LEARNING_RATE = 0.01
INSTALL_HINT = """PyTorch is not installed for this Python ({python}).
Install it in a virtual environment, e.g.:
    python3 -m venv /tmp/torchvenv
    /tmp/torchvenv/bin/pip install torch
    /tmp/torchvenv/bin/python tools/bench_torch.py
(The default wheel from PyPI also brings CUDA libraries, about 5 GB; the CPU is all it needs.)"""


def positive_int(text):
    """argparse type: an integer >= 1, with a message naming the bad value."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, found `{text}`") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, found {value}")
    return value


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors exit 1 (2 is kept for "torch is missing")."""

    def error(self, message):
        self.print_usage(sys.stderr)
        self.exit(1, f"{self.prog}: error: {message}\n")


def parse_args(argv):
    """Command-line options."""
    parser = _Parser(
        description="Training step and inference speed of the paper network in PyTorch (CPU).")
    parser.add_argument("--config", choices=sorted(CONFIGS), default="paper",
                        help="cavenav model config to build (default: paper)")
    parser.add_argument("--threads", type=positive_int, default=2,
                        help="intra-op threads, torch.set_num_threads (default 2)")
    parser.add_argument("--steps", type=positive_int, default=20,
                        help="timed training steps and batched inference calls; batch-1 "
                             "inference runs 4x as many (default 20)")
    parser.add_argument("--warmup", type=positive_int, default=3,
                        help="untimed calls before each measurement (default 3)")
    parser.add_argument("--batch", type=positive_int, default=32,
                        help="training batch size (default 32)")
    parser.add_argument("--infer-batch", type=positive_int, default=64,
                        help="batched inference size (default 64; batch 1 is always measured)")
    parser.add_argument("--seed", type=int, default=0, help="seed of weights and random inputs")
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON to FILE")
    return parser.parse_args(argv)


def import_torch():
    """Imports torch, or explains how to install it and exits 2."""
    # The CUDA wheel warns when numpy is absent; this script does not need numpy.
    warnings.filterwarnings("ignore", message="Failed to initialize NumPy")
    try:
        import torch
    except ImportError as err:
        print(f"error: cannot import torch: {err}", file=sys.stderr)
        print(INSTALL_HINT.format(python=sys.executable), file=sys.stderr)
        sys.exit(2)
    return torch


def vector_inputs(config):
    """Values of the vector input: the LiDAR, then the previous action's one-hot if read."""
    return LIDAR_RAYS + (ACTIONS if CONFIGS[config]["previous_action"] else 0)


def same_padding(size, stride):
    """TensorFlow "same": (output size, padding before, padding after) along one axis."""
    out = -(-size // stride)
    total = max((out - 1) * stride + KERNEL - size, 0)
    return out, total // 2, total - total // 2


def flops_per_sample(config):
    """(forward, backward) FLOPs of one sample, counted as cavenav's `flops_per_sample`."""
    height, width, channels = IMAGE_SHAPE
    stride = CONFIGS[config]["stride"]
    forward_macs = 0
    input_grad_macs = 0
    in_c = channels
    for i, out_c in enumerate(CONV_FILTERS):
        height, width = same_padding(height, stride)[0], same_padding(width, stride)[0]
        macs = height * width * out_c * KERNEL * KERNEL * in_c
        forward_macs += macs
        input_grad_macs += macs if i > 0 else 0
        in_c = out_c
    dense = []
    width_in = vector_inputs(config)
    for w in LIDAR_WIDTHS:
        dense.append(("lidar", width_in, w))
        width_in = w
    width_in = height * width * in_c + width_in
    for w in (*HEAD_WIDTHS, ACTIONS):
        dense.append(("head", width_in, w))
        width_in = w
    for i, (_, fan_in, fan_out) in enumerate(dense):
        forward_macs += fan_in * fan_out
        input_grad_macs += 0 if i == 0 else fan_in * fan_out  # i == 0: lidar.0 reads the input
    return 2 * forward_macs, 2 * (forward_macs + input_grad_macs)


def build_network(torch, config):
    """The config's network as an `nn.Module` (built here so torch is imported lazily)."""
    nn = torch.nn
    functional = torch.nn.functional

    class PaperNet(nn.Module):
        """Image CNN + LiDAR MLP, concatenated (image first), then the dense head (logits)."""

        def __init__(self):
            super().__init__()
            height, width, in_c = IMAGE_SHAPE
            stride = CONFIGS[config]["stride"]
            self.convs = nn.ModuleList()
            self.pads = []
            for out_c in CONV_FILTERS:
                self.convs.append(nn.Conv2d(in_c, out_c, KERNEL, stride=stride, padding=0))
                height, top, bottom = same_padding(height, stride)
                width, left, right = same_padding(width, stride)
                self.pads.append((left, right, top, bottom))
                in_c = out_c
            self.lidar = nn.ModuleList()
            features = vector_inputs(config)
            for w in LIDAR_WIDTHS:
                self.lidar.append(nn.Linear(features, w))
                features = w
            features += height * width * in_c
            self.head = nn.ModuleList()
            for w in (*HEAD_WIDTHS, ACTIONS):
                self.head.append(nn.Linear(features, w))
                features = w
            for module in self.modules():
                if isinstance(module, (nn.Conv2d, nn.Linear)):
                    # Keras' fans: conv in*k*k / out*k*k, dense in / out; torch computes the same.
                    nn.init.xavier_uniform_(module.weight)
                    nn.init.zeros_(module.bias)

        def forward(self, images_nhwc_u8, lidar):
            """Logits [B, 3] of u8 images [B, H, W, C] and normalised LiDAR [B, rays]."""
            # A permuted NHWC tensor is NCHW in channels-last memory: no copy.
            x = images_nhwc_u8.permute(0, 3, 1, 2).float().div_(255.0)
            for conv, pad in zip(self.convs, self.pads):
                x = functional.relu(conv(functional.pad(x, pad)))
            image_features = x.permute(0, 2, 3, 1).flatten(1)  # NHWC order, as Keras flattens
            y = lidar
            for layer in self.lidar:
                y = functional.relu(layer(y))
            z = torch.cat((image_features, y), dim=1)
            for layer in self.head[:-1]:
                z = functional.relu(layer(z))
            return self.head[-1](z)

    return PaperNet()


def cpu_seconds():
    """CPU time of all threads of this process so far."""
    return time.process_time()


def measure(fn, runs, warmup):
    """Median and minimum wall seconds of `runs` calls (after `warmup`), and CPU s per call."""
    for _ in range(warmup):
        fn()
    times = []
    cpu_before = cpu_seconds()
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    cpu = (cpu_seconds() - cpu_before) / runs
    return statistics.median(times), min(times), cpu


def random_batch(torch, config, n, generator):
    """u8 images [n, 64, 64, 3], vector inputs in [0, 0.93) (as bench_policy's) and labels 0..2."""
    images = torch.randint(0, 256, (n, *IMAGE_SHAPE), dtype=torch.uint8, generator=generator)
    lidar = torch.rand((n, vector_inputs(config)), generator=generator) * 0.93
    labels = torch.randint(0, ACTIONS, (n,), generator=generator)
    return images, lidar, labels


def matmul_peak(torch, n=1024, runs=10):
    """Best GFLOP/s of an n x n x n float32 torch.mm on the current thread setting."""
    a = torch.ones((n, n))
    b = torch.ones((n, n))
    _, best, _ = measure(lambda: torch.mm(a, b), runs, 2)
    return 2.0 * n ** 3 / best / 1e9


def run(args, torch):
    """Measures everything; returns the results as a JSON-ready dict."""
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    generator = torch.Generator().manual_seed(args.seed + 1)
    net = build_network(torch, args.config)
    params = sum(p.numel() for p in net.parameters())
    if params != CONFIGS[args.config]["params"]:
        raise RuntimeError(f"the network has {params} parameters, cavenav's `{args.config}` has "
                           f"{CONFIGS[args.config]['params']}")
    forward_flops, backward_flops = flops_per_sample(args.config)
    train_flops = forward_flops + backward_flops
    optimizer = torch.optim.SGD(net.parameters(), lr=LEARNING_RATE, momentum=0.0)
    functional = torch.nn.functional

    results = {
        "config": args.config,
        "torch_version": torch.__version__,
        "threads": torch.get_num_threads(),
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpu": cpu_model(),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "parameters": params,
        "flops_per_sample": {"forward": forward_flops, "backward": backward_flops,
                             "train": train_flops},
        "matmul_peak_gflops_1024": matmul_peak(torch),
        "train": [],
        "inference": [],
    }

    images, lidar, labels = random_batch(torch, args.config, args.batch, generator)
    net.train()

    def train_step():
        optimizer.zero_grad(set_to_none=True)
        loss = functional.cross_entropy(net(images, lidar), labels)
        loss.backward()
        optimizer.step()
        if not torch.isfinite(loss):
            raise RuntimeError(f"non-finite training loss {loss.item()}")

    median, best, cpu = measure(train_step, args.steps, args.warmup)
    results["train"].append(timing(args.batch, median, best, cpu, train_flops))

    net.eval()
    for batch, runs in ((1, 4 * args.steps), (args.infer_batch, args.steps)):
        images, lidar, _ = random_batch(torch, args.config, batch, generator)

        def predict(images=images, lidar=lidar):
            with torch.no_grad():
                torch.softmax(net(images, lidar), dim=1)

        median, best, cpu = measure(predict, runs, args.warmup)
        results["inference"].append(timing(batch, median, best, cpu, forward_flops))
    return results


def timing(batch, median, best, cpu, flops_per_sample_):
    """One measurement as a dict: ms per call and per sample, samples/s, GFLOP/s."""
    return {
        "batch": batch,
        "median_ms": median * 1e3,
        "min_ms": best * 1e3,
        "cpu_ms": cpu * 1e3,
        "ms_per_sample": median * 1e3 / batch,
        "samples_per_s": batch / median,
        "gflops": flops_per_sample_ * batch / median / 1e9,
    }


def cpu_model():
    """The CPU's model name from /proc/cpuinfo, or platform.processor()."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def print_table(results):
    """Human-readable summary."""
    flops = results["flops_per_sample"]
    peak = results["matmul_peak_gflops_1024"]
    print(f"torch {results['torch_version']} ({results['cpu_capability']}), "
          f"{results['threads']} threads, {results['cpu']}")
    print(f"`{results['config']}` network: {results['parameters']:,} parameters; FLOPs per sample (cavenav's count): "
          f"{flops['forward'] / 1e6:.2f} M forward + {flops['backward'] / 1e6:.2f} M backward = "
          f"{flops['train'] / 1e6:.2f} M per training sample")
    print(f"torch.mm f32 1024^3 peak: {peak:.1f} GFLOP/s")
    header = f"{'what':<18}{'median ms':>11}{'min ms':>9}{'CPU ms':>9}{'ms/sample':>11}" \
             f"{'samples/s':>11}{'GFLOP/s':>9}{'% peak':>8}"
    print(header)
    rows = [("train step", r) for r in results["train"]] + \
           [("inference", r) for r in results["inference"]]
    for name, r in rows:
        print(f"{name + ', batch ' + str(r['batch']):<18}{r['median_ms']:>11.2f}{r['min_ms']:>9.2f}"
              f"{r['cpu_ms']:>9.1f}{r['ms_per_sample']:>11.3f}{r['samples_per_s']:>11.1f}"
              f"{r['gflops']:>9.1f}{100 * r['gflops'] / peak:>7.1f}%")


def main(argv=None):
    """Entry point; returns the exit code."""
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if args.json and not json_writable(args.json):
        return 1
    torch = import_torch()
    results = run(args, torch)
    print_table(results)
    return write_json(args.json, results) if args.json else 0


def json_writable(path):
    """Whether the `--json` file's folder exists and is writable, saying so when not (checked
    before measuring, so that no run is lost to a bad path)."""
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory) or not os.access(directory, os.W_OK):
        print(f"error: --json {path}: directory {directory} is missing or not writable", file=sys.stderr)
        return False
    return True


def write_json(path, data):
    """Writes `data` as indented, key-sorted JSON to `path` (the `--json` option); returns the
    exit code: 0, or 1 with a message when the file cannot be written."""
    try:
        with open(path, "w", encoding="utf-8") as out:
            json.dump(data, out, indent=2, sort_keys=True)
            out.write("\n")
    except OSError as err:
        print(f"error: cannot write --json {path}: {err}", file=sys.stderr)
        return 1
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
