#!/usr/bin/env bash
# tract vs onnxruntime, single-sample latency of the shipped model, both pinned to the same core,
# one after the other in one run. Usage: bench/onnx/run.sh [MODEL.onnx] [ITERATIONS] [CORE]
# Needs onnxruntime (pip install -r scripts/requirements-train.txt).
set -euo pipefail
cd "$(dirname "$0")/../.."
model=${1:-models/clearance-axis.onnx}
n=${2:-20000}
core=${3:-1}
fixture=${model%.onnx}.parity.json
cargo build --release -q -p clearance-bench-onnx
pin=(taskset -c "$core")
command -v taskset >/dev/null || pin=()
"${pin[@]}" target/release/tract-latency "$model" "$fixture" "$n"
OMP_NUM_THREADS=1 "${pin[@]}" python3 bench/onnx/ort_latency.py "$model" "$fixture" "$n"
