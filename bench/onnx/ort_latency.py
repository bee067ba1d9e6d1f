#!/usr/bin/env python3
"""Single-sample latency of a model in onnxruntime on one thread: ort_latency.py MODEL FIXTURE.json N.
Prints one JSON line (median and p99 in microseconds) on the same fixture rows as tract-latency."""
import json
import sys
import time

import numpy as np
import onnxruntime as ort


def main():
    model, fixture, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    sess = ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])
    name = sess.get_inputs()[0].name
    with open(fixture) as f:
        rows = [np.asarray([r], dtype=np.float32) for r in json.load(f)["features"]]
    for i in range(n // 10):
        sess.run(None, {name: rows[i % len(rows)]})
    us = []
    for i in range(n):
        t = time.perf_counter_ns()
        sess.run(None, {name: rows[i % len(rows)]})
        us.append((time.perf_counter_ns() - t) / 1e3)
    us = np.sort(np.asarray(us))
    print(json.dumps({"runtime": "onnxruntime " + ort.__version__, "iterations": n,
                      "network_median_us": float(np.percentile(us, 50)), "network_p99_us": float(np.percentile(us, 99))}))


if __name__ == "__main__":
    main()
