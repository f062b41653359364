#!/usr/bin/env bash
# Sensor throughput, CPU caster against GPU caster: camera + LiDAR frames per second for
# 1, 64, 1024 and 8192 agents, and where the GPU's time goes.
#
#   tools/bench_sensors.sh [--agents 1,64,1024,8192] [--seconds 2]
#
# Needs a Vulkan or GL driver for the GPU half (on Debian: apt-get install mesa-vulkan-drivers
# gives llvmpipe, a software one); without one it times the CPU only.
set -euo pipefail
cd "$(dirname "$0")/.."
exec cargo run --release --quiet -p cavenav_gpu --example bench_gpu -- "$@"
