#!/usr/bin/env python3
"""Plots of docs/geometry.md from the CSVs of the geometry_rules example:

    cargo run --release -p clearance --example geometry_rules -- /tmp/georules 200000
    python3 scripts/geometry-plots.py /tmp/georules docs

Needs scripts/requirements-geometry.txt (numpy, matplotlib)."""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def load(path):
    d = np.genfromtxt(path, delimiter=",", names=True)
    return d["axis_distance_m"], d["surface_distance_m"], d["mesh_distance_m"]


def main():
    src, out = Path(sys.argv[1]), Path(sys.argv[2])
    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    for row, name in enumerate(["uniform", "scenarios"]):
        axis, capsule, mesh = load(src / f"{name}.csv")
        near = axis < 0.5
        ax = axes[row][0]
        ax.scatter(axis[near], mesh[near], s=1, alpha=0.3, label="mesh (convex hulls)")
        ax.scatter(axis[near], capsule[near], s=1, alpha=0.3, label="capsule (gen3 radii)")
        ax.axvline(0.2, color="k", lw=1, ls="--", label="paper: axis 0.2 m")
        ax.axhline(0.05, color="r", lw=1, ls=":", label="surface 0.05 m")
        ax.axhline(0.0, color="grey", lw=0.5)
        ax.set_xlabel("axis-to-axis distance (m)")
        ax.set_ylabel("surface clearance (m)")
        ax.set_title(f"{name}: surface clearance against the axis distance")
        ax.legend(markerscale=8, fontsize=8)
        ax = axes[row][1]
        fired = axis < 0.2
        bins = np.linspace(-0.13, 0.16, 59)
        ax.hist(mesh[fired], bins=bins, alpha=0.6, label="mesh")
        ax.hist(capsule[fired], bins=bins, alpha=0.6, label="capsule")
        ax.axvline(0.0, color="k", lw=1)
        ax.set_xlabel("surface clearance where the axis rule fires (m)")
        ax.set_ylabel("configurations")
        ax.set_title(f"{name}: {fired.sum()} configurations with axis < 0.2 m")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "geometry-rules.png", dpi=110)
    print("wrote", out / "geometry-rules.png")


if __name__ == "__main__":
    main()
