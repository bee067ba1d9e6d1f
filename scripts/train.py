#!/usr/bin/env python3
"""Train the neural clearance estimate on a `clearance datagen` dataset and export it to ONNX.

The features are read from the dataset (features_<encoding>.npy), written by the Rust encoding of
clearance-neural: this script never re-implements them. Normalisation and the output stage live
inside the exported network; the model card records the output scaling and the thresholds.

    python3 scripts/train.py --train DIR --val DIR --encoding fkpoints48+sampled49 \
        --output proxy-residual --width 128 --blocks 4 --minutes 20 --out models --id clearance-axis
    python3 scripts/train.py ... --arch paper --encoding sincos8        # the paper's network exactly
"""
import argparse
import json
import math
import os
import time

import numpy as np
import torch
from torch import nn

PAPER_THRESHOLD_M = 0.2
# Output range of the scaled sigmoid, extended beyond the data (the paper's revision) so that
# distances near 0 do not sit in the sigmoid's flat tail.
OUTPUT_OFFSET_M = -0.1
OUTPUT_SCALE_M = 1.6
# The proxy-residual output: the sampled link-pair distances of fkpoints48+sampled49 and the largest
# correction the network may apply to their minimum.
PROXY_FEATURES = slice(48, 97)
PROXY_ENCODING = "fkpoints48+sampled49"
CORRECTION_M = 0.1


class Block(nn.Module):
    """Residual block: two linear layers with BatchNorm and a skip connection."""

    def __init__(self, width):
        super().__init__()
        self.body = nn.Sequential(
            nn.Linear(width, width), nn.BatchNorm1d(width), nn.GELU(),
            nn.Linear(width, width), nn.BatchNorm1d(width))
        self.act = nn.GELU()

    def forward(self, x):
        return self.act(x + self.body(x))


class ClearanceNet(nn.Module):
    """Normalise -> linear stem + BatchNorm + GELU -> residual blocks -> 64 head -> output.

    Output "sigmoid": a sigmoid, scaled to metres by OUTPUT_OFFSET_M + OUTPUT_SCALE_M * output.
    Output "proxy-residual": metres directly, the smallest of the encoding's 49 sampled link-pair
    distances (inputs 48..96, fkpoints48+sampled49) plus a learned correction of at most
    +-CORRECTION_M; the network learns where the sampling overestimates (crossing links near contact).
    """

    def __init__(self, features, width, blocks, mean, std, output="sigmoid"):
        super().__init__()
        self.output = output
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("inv_std", torch.as_tensor(1.0 / std, dtype=torch.float32))
        self.stem = nn.Sequential(nn.Linear(features, width), nn.BatchNorm1d(width), nn.GELU())
        self.blocks = nn.Sequential(*[Block(width) for _ in range(blocks)])
        self.head = nn.Sequential(nn.Linear(width, 64), nn.GELU(), nn.Linear(64, 1))

    def forward(self, x):
        h = self.head(self.blocks(self.stem((x - self.mean) * self.inv_std)))
        if self.output == "proxy-residual":
            proxy = torch.amin(x[:, PROXY_FEATURES], dim=1, keepdim=True)
            return proxy + CORRECTION_M * torch.tanh(h)
        return torch.sigmoid(h)

    def scaling(self):
        """(offset_m, scale_m) of the model card: distance = offset_m + scale_m * output."""
        return (0.0, 1.0) if self.output == "proxy-residual" else (OUTPUT_OFFSET_M, OUTPUT_SCALE_M)


def to_metres(model, raw):
    offset, scale = model.scaling()
    return offset + scale * raw


def charbonnier(pred, target, weight, eps=1e-3):
    return (weight * torch.sqrt((pred - target) ** 2 + eps * eps)).mean()


def near_weight(y, factor, band):
    """Emphasise distances near and below the threshold (the paper's proposed weighting)."""
    return 1.0 + factor * (y < band).float()


def load(dir_, encoding, limit=None):
    x = np.load(os.path.join(dir_, f"features_{encoding}.npy"), mmap_mode="r")
    y = np.load(os.path.join(dir_, "axis_distance.npy"), mmap_mode="r")
    if limit:
        x, y = x[:limit], y[:limit]
    # Copies: the memory maps are read-only, torch wants writable arrays.
    return np.array(x, dtype=np.float32), np.array(y, dtype=np.float32)


@torch.no_grad()
def predict(model, x, batch=8192):
    model.eval()
    out = [to_metres(model, model(torch.from_numpy(x[i:i + batch])))[:, 0] for i in range(0, len(x), batch)]
    return torch.cat(out).numpy().astype(np.float64)


def metrics(pred, true, threshold=PAPER_THRESHOLD_M, warn_below=None):
    warn_below = threshold if warn_below is None else warn_below
    err = pred - true
    ss_res = float(np.sum(err ** 2))
    ss_tot = float(np.sum((true - true.mean()) ** 2))
    pos, warn = true < threshold, pred < warn_below
    tp, fp = int(np.sum(pos & warn)), int(np.sum(~pos & warn))
    fn, tn = int(np.sum(pos & ~warn)), int(np.sum(~pos & ~warn))
    near = true < 0.2
    return {
        "r2": 1 - ss_res / ss_tot, "rmse_mm": 1e3 * math.sqrt(ss_res / len(true)),
        "mae_mm": 1e3 * float(np.mean(np.abs(err))), "bias_mm": 1e3 * float(np.mean(err)),
        "abs95_mm": 1e3 * float(np.quantile(np.abs(err), 0.95)),
        "bias_below_0_2m_mm": 1e3 * float(np.mean(err[near])) if near.any() else float("nan"),
        "tp": tp, "fp": fp, "fn": fn, "tn": tn,
        "recall": tp / max(tp + fn, 1), "precision": tp / max(tp + fp, 1),
    }


def safety_threshold(pred, true, recall):
    """Smallest warning threshold on the prediction whose recall of true < 0.2 m is `recall`."""
    positives = np.sort(pred[true < PAPER_THRESHOLD_M])
    k = int(math.ceil(recall * len(positives))) - 1
    return float(positives[min(k, len(positives) - 1)]) + 1e-6


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--train", required=True)
    ap.add_argument("--val", required=True, help="uniform-protocol validation set (>= 200k rows for the threshold)")
    ap.add_argument("--encoding", default="fkpoints48+sampled49")
    ap.add_argument("--arch", choices=["paper", "mlp"], default="mlp",
                    help="paper: 512 wide, 8 blocks; mlp: --width/--blocks")
    ap.add_argument("--output", choices=["sigmoid", "proxy-residual"], default="sigmoid",
                    help="proxy-residual: the minimum of the sampled link-pair distances plus a learned "
                         f"correction (needs --encoding {PROXY_ENCODING})")
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--blocks", type=int, default=4)
    ap.add_argument("--epochs", type=int, default=2500)
    ap.add_argument("--minutes", type=float, default=30.0, help="wall-clock budget; the cosine schedule spans it")
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--weight-decay", type=float, default=1e-4)
    ap.add_argument("--patience", type=int, default=60)
    ap.add_argument("--near-weight", type=float, default=2.0, help="extra loss weight below --near-band")
    ap.add_argument("--near-band", type=float, default=0.3)
    ap.add_argument("--train-rows", type=int, default=None)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--safety-recall", type=float, default=0.999)
    ap.add_argument("--out", default="models")
    ap.add_argument("--id", default="clearance-axis")
    args = ap.parse_args()
    if args.arch == "paper":
        args.width, args.blocks = 512, 8
    if args.output == "proxy-residual" and args.encoding != PROXY_ENCODING:
        ap.error(f"--output proxy-residual needs --encoding {PROXY_ENCODING}, got {args.encoding}")

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    x, y = load(args.train, args.encoding, args.train_rows)
    xv, yv = load(args.val, args.encoding)
    mean, std = x.mean(axis=0), x.std(axis=0)
    std[std < 1e-6] = 1.0  # constant features (robot 1's base point)
    model = ClearanceNet(x.shape[1], args.width, args.blocks, mean, std, args.output)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    xt, yt = torch.from_numpy(x), torch.from_numpy(y)
    # Validation during training on a fixed subset; the full set picks the threshold at the end.
    vsub = slice(0, min(len(xv), 50_000))
    budget = args.minutes * 60
    start = time.time()
    history, best, best_state, stale = [], float("inf"), None, 0
    for epoch in range(args.epochs):
        # Cosine annealing over the time budget (epochs are cut by it on CPU).
        model.train()
        perm = torch.randperm(len(xt))
        total, batches = 0.0, 0
        for i in range(0, len(xt) - args.batch + 1, args.batch):
            frac = min((time.time() - start) / budget, 1.0)
            for g in opt.param_groups:
                g["lr"] = args.lr * 0.5 * (1 + math.cos(math.pi * frac))
            idx = perm[i:i + args.batch]
            target = yt[idx]
            pred = to_metres(model, model(xt[idx]))[:, 0]
            loss = charbonnier(pred, target, near_weight(target, args.near_weight, args.near_band))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total, batches = total + loss.item(), batches + 1
        val = metrics(predict(model, xv[vsub]), yv[vsub].astype(np.float64))
        elapsed = time.time() - start
        history.append({"epoch": epoch, "seconds": elapsed, "train_loss": total / max(batches, 1), **val})
        print(f"epoch {epoch:4d} {elapsed:7.0f}s loss {total / max(batches, 1):.5f} val rmse {val['rmse_mm']:.2f} mm "
              f"r2 {val['r2']:.5f} recall {val['recall']:.4f} precision {val['precision']:.4f}", flush=True)
        if val["rmse_mm"] < best:
            best, stale = val["rmse_mm"], 0
            best_state = {k: v.clone() for k, v in model.state_dict().items()}
        else:
            stale += 1
        if stale >= args.patience or elapsed >= budget:
            break
    model.load_state_dict(best_state)
    train_seconds = time.time() - start

    pred_v = predict(model, xv)
    yv64 = yv.astype(np.float64)
    threshold = safety_threshold(pred_v, yv64, args.safety_recall)
    summary = {
        "args": vars(args), "train_rows": len(x), "val_rows": len(xv), "train_seconds": train_seconds,
        "epochs": len(history), "threads": args.threads, "torch": torch.__version__,
        "val_at_0_2m": metrics(pred_v, yv64), "safety_threshold_m": threshold,
        "val_at_safety": metrics(pred_v, yv64, warn_below=threshold), "history": history,
    }
    os.makedirs(args.out, exist_ok=True)
    stem = os.path.join(args.out, args.id)
    torch.save(model.state_dict(), stem + ".pt")
    with open(stem + ".train.json", "w") as f:
        json.dump(summary, f, indent=1)
    export(model, args, stem, x.shape[1], threshold, summary)
    plots(history, pred_v, yv64, stem)
    print(json.dumps({k: summary[k] for k in ["val_at_0_2m", "safety_threshold_m", "val_at_safety"]}, indent=1))


def export(model, args, stem, features, threshold, summary):
    model.eval()
    example = torch.zeros(1, features)
    torch.onnx.export(model, (example,), stem + ".onnx", input_names=["features"], output_names=["raw"],
                      dynamic_axes={"features": {0: "batch"}, "raw": {0: "batch"}}, dynamo=False,
                      opset_version=17)
    write_card(stem, args, model, features, threshold, summary)
    write_parity_fixture(model, args, stem)


def write_card(stem, args, model, features, threshold, s):
    v, vs = s["val_at_0_2m"], s["val_at_safety"]
    with open(os.path.join(args.val, "metadata.json")) as f:
        val_meta = json.load(f)
    with open(os.path.join(args.train, "metadata.json")) as f:
        train_meta = json.load(f)
    lines = [
        "# Model card of the neural clearance estimate (read by clearance-neural: [model], [input],",
        "# [output], [threshold]; the rest is for people). Written by scripts/train.py.",
        "[model]", f'id = "{args.id}"', 'quantity = "axis_distance_m"',
        f'description = "{args.arch} residual MLP {args.width}x{args.blocks} on {args.encoding}, {args.output} output, '
        f'{s["train_seconds"] / 60:.1f} min on {args.threads} CPU threads"', "",
        "[input]", f'encoding = "{args.encoding}"', f"shape = [1, {features}]", "",
        "[output]", "# distance (m) = offset_m + scale_m * network output",
        f'# output "{args.output}": ' + ("the minimum of the 49 sampled link-pair distances of the input plus a "
                                        f"learned correction within +-{CORRECTION_M} m"
                                        if args.output == "proxy-residual" else "a sigmoid"),
        "shape = [1, 1]", f"scale_m = {model.scaling()[1]}", f"offset_m = {model.scaling()[0]}", "",
        "[threshold]", f"paper_m = {PAPER_THRESHOLD_M}", f"safety_operating_m = {threshold:.6f}",
        f"safety_recall_target = {args.safety_recall}",
        f'chosen_on = "validation set, {s["val_rows"]} rows, protocol {val_meta["protocol"]["name"]}, seed {val_meta["seed"]}"', "",
        "[data]", f'train_protocol = "{train_meta["protocol"]["name"]}"',
        f'train_near_share = {train_meta["protocol"]["near_share"]}',
        f'train_near_below_m = {train_meta["protocol"]["near_below_m"]}',
        f'train_seed = {train_meta["seed"]}', f'train_rows = {s["train_rows"]}',
        f'val_seed = {val_meta["seed"]}', f'val_rows = {s["val_rows"]}', "",
        "[training]", f'torch = "{s["torch"]}"', f'hardware = "CPU, {args.threads} threads"',
        f'seconds = {s["train_seconds"]:.0f}', f'epochs = {s["epochs"]}', f"batch = {args.batch}",
        f"lr = {args.lr}", f"weight_decay = {args.weight_decay}", f"near_weight = {args.near_weight}",
        f"near_band_m = {args.near_band}", f"patience = {args.patience}", f"seed = {args.seed}",
        'loss = "Charbonnier (eps 1 mm), weighted near and below the threshold"',
        'optimiser = "AdamW, cosine annealing over the time budget"', "",
        "[metrics.validation]  # PyTorch on the validation set; clearance eval gives the held-out figures",
        f'r2 = {v["r2"]:.6f}', f'rmse_mm = {v["rmse_mm"]:.3f}', f'mae_mm = {v["mae_mm"]:.3f}',
        f'bias_mm = {v["bias_mm"]:.3f}', f'abs95_mm = {v["abs95_mm"]:.3f}',
        f'bias_below_0_2m_mm = {v["bias_below_0_2m_mm"]:.3f}',
        f'recall_0_2m = {v["recall"]:.5f}', f'precision_0_2m = {v["precision"]:.5f}',
        f'recall_safety = {vs["recall"]:.5f}', f'precision_safety = {vs["precision"]:.5f}', "",
    ]
    with open(stem + ".toml", "w") as f:
        f.write("\n".join(lines))


def write_parity_fixture(model, args, stem, rows=64):
    """Raw inputs, their Rust-encoded features and the PyTorch outputs, for the tract parity test."""
    raw = np.load(os.path.join(args.val, "inputs.npy"), mmap_mode="r")[:rows]
    x = np.load(os.path.join(args.val, f"features_{args.encoding}.npy"), mmap_mode="r")[:rows]
    x = np.ascontiguousarray(x, dtype=np.float32)
    pred = predict(model, x)
    with open(stem + ".parity.json", "w") as f:
        json.dump({"encoding": args.encoding, "inputs": np.asarray(raw).tolist(), "features": x.tolist(),
                   "pytorch_m": pred.tolist()}, f)


def plots(history, pred, true, stem):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ep = [h["epoch"] for h in history]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].semilogy(ep, [h["train_loss"] for h in history], label="train loss (weighted Charbonnier)")
    ax[0].semilogy(ep, [h["rmse_mm"] / 1e3 for h in history], label="validation RMSE (m)")
    ax[0].set_xlabel("epoch"); ax[0].legend()
    ax[1].plot(ep, [h["recall"] for h in history], label="recall at 0.2 m")
    ax[1].plot(ep, [h["precision"] for h in history], label="precision at 0.2 m")
    ax[1].set_xlabel("epoch"); ax[1].legend()
    fig.tight_layout(); fig.savefig(stem + ".training.png", dpi=90); plt.close(fig)

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    k = np.random.default_rng(0).choice(len(true), min(20000, len(true)), replace=False)
    ax[0].scatter(true[k], pred[k], s=1, alpha=0.3)
    ax[0].plot([0, 1.3], [0, 1.3], "k--", lw=0.8)
    ax[0].axvline(0.2, color="r", lw=0.5); ax[0].axhline(0.2, color="r", lw=0.5)
    ax[0].set_xlabel("true axis distance (m)"); ax[0].set_ylabel("predicted (m)")
    bands = np.arange(0, 1.3, 0.1)
    idx = np.digitize(true, bands)
    err = (pred - true) * 1e3
    centers = [bands[i - 1] + 0.05 for i in range(1, len(bands) + 1) if np.any(idx == i)]
    ax[1].plot(centers, [np.mean(err[idx == i]) for i in range(1, len(bands) + 1) if np.any(idx == i)], "o-", label="mean error")
    ax[1].plot(centers, [np.mean(np.abs(err[idx == i])) for i in range(1, len(bands) + 1) if np.any(idx == i)], "s-", label="MAE")
    ax[1].axhline(0, color="k", lw=0.5)
    ax[1].set_xlabel("true axis distance band (m)"); ax[1].set_ylabel("error (mm)"); ax[1].legend()
    fig.tight_layout(); fig.savefig(stem + ".evaluation.png", dpi=90); plt.close(fig)


if __name__ == "__main__":
    main()
