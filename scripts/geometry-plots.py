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


def load_pairs(path):
    d = np.genfromtxt(path, delimiter=",", names=True)
    return d["mesh_body_lo"].astype(int), d["mesh_body_hi"].astype(int)


def leaves(src, out):
    """What the 0.2 m axis rule leaves: the mesh clearance of the configurations at its threshold
    (axis in [0.195, 0.205) m) per closest body pair, and the mesh rule's threshold against it."""
    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    for row, name in enumerate(["uniform", "scenarios"]):
        axis, _, mesh = load(src / f"{name}.csv")
        lo, hi = load_pairs(src / f"{name}.csv")
        edge = np.abs(axis - 0.2) < 0.005
        pairs = {}
        for a, b, m in zip(lo[edge], hi[edge], mesh[edge]):
            pairs.setdefault(f"{a}-{b}", []).append(m * 1e3)
        top = sorted(pairs.items(), key=lambda kv: -len(kv[1]))[:14]
        ax = axes[row][0]
        if top:
            ax.boxplot([v for _, v in top], whis=(0, 100))
            ax.set_xticks(range(1, len(top) + 1), [f"{k}\n({len(v)})" for k, v in top], fontsize=7)
        ax.axhline(50, color="r", lw=1, ls=":", label="warn_mesh_m 0.05 m")
        ax.set_ylabel("mesh surface clearance (mm)")
        ax.set_xlabel("closest bodies (configurations)")
        ax.set_title(f"{name}: mesh clearance at the axis threshold (axis 0.195-0.205 m, {edge.sum()} configurations)")
        ax.legend(fontsize=8)
        ax = axes[row][1]
        t = np.linspace(0.0, 0.15, 61)
        silent = axis >= 0.2
        added = [np.count_nonzero(silent & (mesh < x)) for x in t]
        spared = [np.count_nonzero(~silent & (mesh >= x)) for x in t]
        n = len(axis)
        ax.plot(t * 1e3, 100 * np.array(added) / n, label="mesh warns, axis rule silent")
        ax.plot(t * 1e3, 100 * np.array(spared) / n, label="axis warns, mesh rule silent")
        ax.axvline(50, color="r", lw=1, ls=":")
        ax.set_yscale("symlog", linthresh=0.01)
        ax.set_xlabel("warn_mesh_m (mm)")
        ax.set_ylabel("configurations (%)")
        ax.set_title(f"{name}: the mesh rule's threshold against the paper's axis rule")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "geometry-leaves.png", dpi=110)
    print("wrote", out / "geometry-leaves.png")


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
    leaves(src, out)


if __name__ == "__main__":
    main()
