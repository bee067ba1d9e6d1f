#!/usr/bin/env python3
"""The sampled-distance proxy without a network: on a `clearance datagen` dataset, the smallest
distance between K points spaced evenly along each link of one arm and K along each link of the
other (ends included), computed from the FK points of the fkpoints48+sampled49 features, against
the exact axis distance. K=5 is the proxy the shipped model corrects (its features 48..96 hold the
per-pair minima). Prints the metrics of scripts/train.py as JSON.

    python3 scripts/proxy-baseline.py --data data/test [--samples 5]
"""
import argparse
import json
import os

import numpy as np

from train import metrics


def proxy(points, k, chunk=50_000):
    """points: (n, 2, 8, 3) FK points of both arms -> (n,) smallest sampled link-pair distance."""
    t = np.linspace(0.0, 1.0, k)[None, None, :, None]
    out = np.empty(len(points))
    for s in range(0, len(points), chunk):
        p = points[s:s + chunk]
        a, b = (p[:, arm, :-1, None, :] + t * (p[:, arm, 1:, None, :] - p[:, arm, :-1, None, :]) for arm in (0, 1))
        a, b = a.reshape(len(p), -1, 3), b.reshape(len(p), -1, 3)
        out[s:s + chunk] = np.sqrt(((a[:, :, None, :] - b[:, None, :, :]) ** 2).sum(-1)).min((1, 2))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--samples", type=int, default=5, help="points per link, ends included (>= 2)")
    args = ap.parse_args()
    if args.samples < 2:
        ap.error(f"--samples must be at least 2, got {args.samples}")
    features = os.path.join(args.data, "features_fkpoints48+sampled49.npy")
    if not os.path.exists(features):
        ap.error(f"{features} is missing: clearance datagen --encodings fkpoints48+sampled49")
    x = np.load(features, mmap_mode="r")
    y = np.load(os.path.join(args.data, "axis_distance.npy")).astype(np.float64)
    points = np.asarray(x[:, :48], dtype=np.float64).reshape(-1, 2, 8, 3)
    pred = proxy(points, args.samples)
    err = pred - y
    m = metrics(pred, y)
    m.update({"samples_per_link": args.samples, "rows": len(y),
              "abs99_mm": 1e3 * float(np.quantile(np.abs(err), 0.99)), "max_error_mm": 1e3 * float(err.max())})
    print(json.dumps(m, indent=1))


if __name__ == "__main__":
    main()
