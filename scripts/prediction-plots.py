#!/usr/bin/env python3
"""Plots of docs/prediction.md from the time series of the prediction_eval example:

    cargo run --release -p clearance --example prediction_eval -- /tmp/prediction
    python3 scripts/prediction-plots.py /tmp/prediction/fast_approach.csv docs/prediction-fast-approach.png
    cargo run --release -p clearance --example prediction_eval -- /tmp/prediction approach
    python3 scripts/prediction-plots.py /tmp/prediction/approach.csv docs/prediction-approach.png

Needs scripts/requirements-prediction.txt (numpy, matplotlib, pinned)."""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

STATES = ["SAFE", "WARNING", "FAULT"]
COLOURS = ["#4caf50", "#ff9800", "#d32f2f"]


def state_band(ax, t, state, label):
    """The alert state as coloured spans along the time axis."""
    start = 0
    for i in range(1, len(t) + 1):
        if i == len(t) or state[i] != state[start]:
            ax.axvspan(t[start], t[i - 1], color=COLOURS[int(state[start])], lw=0)
            start = i
    ax.set_yticks([])
    ax.set_ylabel(label, rotation=0, ha="right", va="center")


def main():
    src, out = sys.argv[1], sys.argv[2]
    d = np.genfromtxt(src, delimiter=",", names=True)
    t = d["t_s"]
    plain, predictive = d["state_plain"], d["state_predictive"]
    # The part of the run around the approach: from 0.5 s before the first predictive warning
    # to 0.5 s after the distance is back above 0.3 m.
    warned = np.nonzero(predictive == 1)[0]
    lo = max(0, warned[0] - 500) if len(warned) else 0
    hi = min(len(t), warned[-1] + 500) if len(warned) else len(t)
    s = slice(lo, hi)
    fig = plt.figure(figsize=(11, 7.5))
    grid = fig.add_gridspec(4, 1, height_ratios=[5, 2, 0.5, 0.5], hspace=0.15)
    ax = fig.add_subplot(grid[0])
    ax.plot(t[s], d["axis_m"][s], color="k", lw=1.5, label="axis distance d(t)")
    ax.plot(t[s], d["predicted_axis_m"][s], color="#1565c0", lw=1.2,
            label="prediction d + rate x 160 ms")
    ax.plot(t[s], d["true_future_axis_m"][s], color="#1565c0", lw=1, ls=":",
            label="true d(t + 160 ms)")
    ax.axhline(0.2, color="#d32f2f", lw=1, ls="--", label="warning threshold 0.2 m")
    ax.axhline(0.22, color="#d32f2f", lw=0.6, ls=":", label="clearing level 0.22 m")
    first_pred = t[warned[0]] if len(warned) else None
    plain_w = np.nonzero(plain == 1)[0]
    first_plain = t[plain_w[0]] if len(plain_w) else None
    if first_pred is not None and first_plain is not None:
        for x, c, name in [(first_pred, "#1565c0", "predictive WARNING"),
                           (first_plain, "k", "plain WARNING")]:
            ax.axvline(x, color=c, lw=0.8)
            ax.annotate(name, (x, ax.get_ylim()[1] * 0.92), rotation=90, ha="right",
                        va="top", fontsize=8, color=c)
        name = src.rsplit("/", 1)[-1].removesuffix(".csv").replace("_", " ")
        ax.set_title(f"{name}: the predictive warning leads the plain one by "
                     f"{(first_plain - first_pred) * 1000:.0f} ms")
    ax.set_ylabel("m")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8, loc="upper right")
    ax.tick_params(labelbottom=False)
    ax2 = fig.add_subplot(grid[1], sharex=ax)
    ax2.plot(t[s], d["axis_rate_m_s"][s], color="#6a1b9a", lw=1.2)
    ax2.axhline(0, color="grey", lw=0.5)
    ax2.set_ylabel("rate m/s")
    ax2.tick_params(labelbottom=False)
    ax3 = fig.add_subplot(grid[2], sharex=ax)
    state_band(ax3, t[s], plain[s], "plain")
    ax3.tick_params(labelbottom=False)
    ax4 = fig.add_subplot(grid[3], sharex=ax)
    state_band(ax4, t[s], predictive[s], "predictive")
    ax4.set_xlabel("time (s)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in COLOURS]
    ax4.legend(handles, STATES, ncol=3, fontsize=7, loc="lower right",
               bbox_to_anchor=(1.0, -2.2))
    fig.savefig(out, dpi=110, bbox_inches="tight")


if __name__ == "__main__":
    main()
