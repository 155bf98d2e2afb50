"""Trains the paper's point-to-keypoint voting network on the `.npz` of
`posebench prepare-data samples` and exports it to ONNX for run-eval.

Usage (see docs/training.md):

    .venv/bin/python scripts/train.py --samples train.npz --out runs/net \\
        [--epochs 40] [--batch-size 16] [--points 500] [--device cpu|cuda] ...

Writes to --out:
    model.pt           the weights and everything needed to rebuild the network
    model.onnx         the export, with the ONNX backend's contract (checked
                       against PyTorch through onnxruntime, within 1e-4)
    training_log.csv   per epoch: loss, held-out loss and angular error, time
    training.json      settings, data, seed, time and the final figures

The loss is the paper's (eq. 2-4): smooth L1 on the x, y and z components of
the difference between predicted and ground-truth unit vectors, summed over
components and keypoints, averaged over points and instances. Each
iteration draws --points of each instance's stored points at random (the
paper's spatial sampling; --no-spatial-sampling keeps one fixed subset per
instance). With --fused FUSED.npz (the fused "cut and paste" images of
`synth --fused-images`, sampled with `prepare-data samples --scenes 3,4`),
every epoch takes each --samples instance once and mixes in enough fused
instances to make --fused-ratio of it: the paper's fused training data.
Every random step is seeded by --seed.
"""

import argparse
import csv
import io
import json
import math
import os
import sys
import tempfile
import time

import numpy as np
import torch
import torch.nn.functional as F
from pkvnet import data as samples_io
from pkvnet.export import ExportError, checkpoint_metadata, export
from pkvnet.model import NetworkConfig, PointKeypointVotingNet


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--samples", required=True, help="training .npz from `posebench prepare-data samples`")
    p.add_argument("--val", help="held-out .npz; default: --val-fraction of the training images")
    p.add_argument("--val-fraction", type=float, default=0.1, help="images held out when --val is not given")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--epochs", type=int, default=40)
    p.add_argument("--batch-size", type=int, default=16, help="instances per iteration")
    p.add_argument("--points", type=int, default=500, help="points per instance the network sees (N)")
    p.add_argument("--no-spatial-sampling", action="store_true", help="one fixed subset of points per instance")
    p.add_argument("--lr", type=float, default=3e-3, help="Adam learning rate (cosine decay to 1/20 of it)")
    p.add_argument("--jitter", type=float, default=0.2, help="brightness augmentation: gain and offset up to this")
    p.add_argument("--train-instances", type=int, help="use only this many training instances (seeded)")
    p.add_argument(
        "--fused",
        help="fused (cut and paste) training .npz (`synth --fused-images`, `prepare-data samples --scenes 3,4`), mixed in",
    )
    p.add_argument(
        "--fused-ratio", type=float, default=0.5, help="share of fused instances in each epoch, with --fused (0 < R < 1)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--threads", type=int, help="CPU threads (default: all)")
    p.add_argument("--max-iterations", type=int, help="stop after this many iterations (smoke runs)")
    p.add_argument(
        "--export-tolerance", type=float, default=1e-4, help="largest difference of the ONNX export from PyTorch"
    )
    # Network sizes (defaults: the small CPU model; the paper's size is
    # --width 64 --global-width 1024 --embedding 32 --cnn-width 64).
    p.add_argument("--width", type=int, default=16)
    p.add_argument("--global-width", type=int, default=128)
    p.add_argument("--embedding", type=int, default=16)
    p.add_argument("--cnn-width", type=int, default=8)
    p.add_argument("--cnn-stages", type=int, default=3)
    return p.parse_args(argv)


def smooth_l1_loss(predicted: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Paper eq. 2-4: smooth L1 (beta 1) per component, summed over the
    components and keypoints, averaged over points and instances."""
    return F.smooth_l1_loss(predicted, target, reduction="none", beta=1.0).sum(dim=(-1, -2)).mean()


def angles_deg(predicted: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Angle between each predicted and ground-truth vector (degrees)."""
    cos = (predicted * target).sum(-1).clamp(-1.0, 1.0)
    return torch.rad2deg(torch.acos(cos)).flatten()


def evaluate(model, samples, picks, device, batch_size=64) -> dict:
    """Held-out loss and angular error (mean and median, degrees)."""
    model.eval()
    losses, angles = [], []
    with torch.no_grad():
        for start in range(0, samples.count, batch_size):
            rows = torch.arange(start, min(start + batch_size, samples.count))
            b = samples_io.batch(samples, rows, picks[rows]).to(device)
            predicted = model(*b.inputs())
            losses.append(smooth_l1_loss(predicted, b.directions).item() * len(rows))
            angles.append(angles_deg(predicted, b.directions).view(len(rows), -1).mean(1).cpu())
    angles = torch.cat(angles)  # mean angle per instance
    per_object = {
        str(obj): round(angles[samples.obj_index == row].mean().item(), 2)
        for row, obj in enumerate(samples.keypoint_obj_ids)
        if (samples.obj_index == row).any()
    }
    return {
        "loss": sum(losses) / samples.count,
        "angle_mean_deg": angles.mean().item(),
        "angle_median_deg": angles.median().item(),
        "angle_per_object_deg": per_object,
    }


def write_atomic(path: str, write) -> None:
    """Writes `path` through a temporary file in its folder, renamed when
    complete (readable by all, as other outputs are); `write(tmp_path)`
    fills the temporary file."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
    os.close(fd)
    write(tmp)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def write_text(path: str, text: str) -> None:
    """Writes `text` to `path` atomically."""

    def fill(tmp):
        with open(tmp, "w", newline="") as f:
            f.write(text)

    write_atomic(path, fill)


class TrainingError(Exception):
    """Bad input or settings: the message is printed and the exit code is 2."""


def configure_torch(args) -> torch.device:
    """Seeds PyTorch, makes it deterministic, and returns the device."""
    torch.manual_seed(args.seed)
    # Subnormal floats slow CPU arithmetic many times over as weights and
    # activations shrink; flushing them to zero keeps every epoch as fast.
    torch.set_flush_denormal(True)
    torch.use_deterministic_algorithms(True, warn_only=False)
    if args.device.startswith("cuda"):
        if not torch.cuda.is_available():
            raise TrainingError("--device cuda, but PyTorch sees no CUDA GPU")
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        torch.backends.cudnn.benchmark = False
    if args.threads:
        torch.set_num_threads(args.threads)
    return torch.device(args.device)


def load_samples(args):
    """The training and held-out samples (held-out may be None), checked against the settings."""
    try:
        everything = samples_io.load(args.samples)
        if args.val:
            train, val = everything, samples_io.load(args.val)
        else:
            train, val = samples_io.split_by_image(everything, args.val_fraction, args.seed)
    except samples_io.SamplesError as e:
        raise TrainingError(str(e)) from e
    if args.train_instances:
        rows = np.sort(np.random.default_rng(args.seed).permutation(train.count)[: args.train_instances])
        train = train.subset(rows)
    fused = None
    if args.fused:
        if not 0 < args.fused_ratio < 1:
            raise TrainingError(f"--fused-ratio {args.fused_ratio} must be between 0 and 1 (exclusive)")
        try:
            fused = samples_io.load(args.fused)
        except samples_io.SamplesError as e:
            raise TrainingError(str(e)) from e
        if (fused.keypoint_obj_ids, fused.keypoints, fused.crop_size, fused.pool) != (
            train.keypoint_obj_ids,
            train.keypoints,
            train.crop_size,
            train.pool,
        ):
            raise TrainingError(f"{fused.path}: its objects, keypoints, crop size or points differ from {train.path}'s")
    for name, s in (("training", train), ("held-out", val)):
        if s is not None and s.pool < args.points:
            raise TrainingError(f"{s.path}: {name} instances hold {s.pool} points, fewer than --points {args.points}")
    if val is not None and (val.keypoint_obj_ids != train.keypoint_obj_ids or val.keypoints != train.keypoints):
        raise TrainingError(f"{val.path}: its objects or keypoints differ from {train.path}'s")
    return train, val, fused


def network_config(args, train) -> NetworkConfig:
    """The network's sizes: the data's objects, keypoints and crop, the settings' widths."""
    return NetworkConfig(
        objects=len(train.keypoint_obj_ids),
        keypoints=train.keypoints,
        crop_size=train.crop_size,
        embedding=args.embedding,
        cnn_width=args.cnn_width,
        cnn_stages=args.cnn_stages,
        width=args.width,
        global_width=args.global_width,
    )


def brightness_jitter(args, count: int, generator: torch.Generator):
    """Per-instance (gain, offset) of the brightness augmentation, or None without it."""
    if args.jitter <= 0:
        return None
    return torch.stack(
        [
            1.0 + args.jitter * (2 * torch.rand(count, generator=generator) - 1),
            args.jitter / 2 * (2 * torch.rand(count, generator=generator) - 1),
        ],
        dim=1,
    )


def epoch_rows(plain: int, fused: int, ratio: float, generator: torch.Generator) -> torch.Tensor:
    """One epoch's instance order over `plain` plain rows followed by `fused`
    fused rows: every plain row once and round(plain * ratio / (1 - ratio))
    fused rows (each once per pass over them, passes reshuffled), shuffled."""
    wanted = round(plain * ratio / (1 - ratio)) if fused else 0
    passes = [torch.randperm(fused, generator=generator) for _ in range(math.ceil(wanted / fused))] if wanted else []
    picked = torch.cat(passes)[:wanted] + plain if passes else torch.zeros(0, dtype=torch.int64)
    rows = torch.cat([torch.arange(plain), picked])
    return rows[torch.randperm(len(rows), generator=generator)]


def train_network(args, model, train, val, device, fused=None):
    """The training loop: returns the per-epoch log rows, the iterations run, the picks
    of the fixed subsets (training, held-out) and the seconds taken. With `fused`,
    each epoch mixes its instances in at --fused-ratio."""
    plain_count = train.count
    if fused is not None:
        train = samples_io.concat(train, fused)
    fused_count = train.count - plain_count
    ratio = args.fused_ratio if fused is not None else 0.0
    optimiser = torch.optim.Adam(model.parameters(), lr=args.lr)
    epoch_size = plain_count + (round(plain_count * ratio / (1 - ratio)) if fused_count else 0)
    per_epoch = math.ceil(epoch_size / args.batch_size)
    total = args.epochs * per_epoch
    if args.max_iterations:
        total = min(total, args.max_iterations)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, T_max=max(total, 1), eta_min=args.lr / 20)

    generator = torch.Generator().manual_seed(args.seed)
    fixed_train = samples_io.random_picks(train.count, train.pool, args.points, torch.Generator().manual_seed(args.seed + 1))
    fixed_val = (
        samples_io.random_picks(val.count, val.pool, args.points, torch.Generator().manual_seed(args.seed + 2)) if val else None
    )
    os.makedirs(args.out, exist_ok=True)
    parameters = sum(p.numel() for p in model.parameters())
    config = model.config
    print(
        f"training on {plain_count} instances ({train.path})"
        + (f" and {fused_count} fused ({fused.path}, {ratio:g} of each epoch)" if fused is not None else "")
        + f", {val.count if val else 0} held out; "
        f"{config.objects} objects, {config.keypoints} keypoints, crop {config.crop_size}; {parameters} parameters; "
        f"{per_epoch} iterations per epoch; spatial sampling {'off' if args.no_spatial_sampling else 'on'}; device {device}",
        flush=True,
    )
    log_rows = []
    started = time.monotonic()
    iteration = 0
    for epoch in range(1, args.epochs + 1):
        model.train()
        order = epoch_rows(plain_count, fused_count, ratio, generator)
        running, seen = 0.0, 0
        for start in range(0, len(order), args.batch_size):
            if iteration >= total:
                break
            rows = order[start : start + args.batch_size]
            picks = (
                fixed_train[rows]
                if args.no_spatial_sampling
                else samples_io.random_picks(len(rows), train.pool, args.points, generator)
            )
            jitter = brightness_jitter(args, len(rows), generator)
            b = samples_io.batch(train, rows, picks, jitter).to(device)
            loss = smooth_l1_loss(model(*b.inputs()), b.directions)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            schedule.step()
            iteration += 1
            running += loss.item() * len(rows)
            seen += len(rows)
        if seen == 0:
            break
        held = evaluate(model, val, fixed_val, device) if val else {}
        row = {
            "epoch": epoch,
            "iterations": iteration,
            "lr": optimiser.param_groups[0]["lr"],
            "train_loss": running / seen,
            "val_loss": held.get("loss", float("nan")),
            "val_angle_mean_deg": held.get("angle_mean_deg", float("nan")),
            "val_angle_median_deg": held.get("angle_median_deg", float("nan")),
            "val_angle_per_object_deg": json.dumps(held.get("angle_per_object_deg", {})),
            "seconds": time.monotonic() - started,
        }
        log_rows.append(row)
        print(
            f"epoch {epoch}/{args.epochs}  loss {row['train_loss']:.4f}  held-out loss {row['val_loss']:.4f}  "
            f"angle mean {row['val_angle_mean_deg']:.2f} deg, median {row['val_angle_median_deg']:.2f} deg  "
            f"(per object {row['val_angle_per_object_deg']}; {row['seconds']:.0f} s)",
            flush=True,
        )
    return log_rows, iteration, (fixed_train, fixed_val), time.monotonic() - started


def write_training_log(path: str, log_rows) -> None:
    """training_log.csv: one row per epoch, floats to 6 significant digits."""
    log = io.StringIO(newline="")
    writer = csv.DictWriter(log, fieldnames=list(log_rows[0]) if log_rows else ["epoch"])
    writer.writeheader()
    for row in log_rows:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    write_text(path, log.getvalue())


def save_and_export(args, model, train, val, fixed_picks):
    """Writes model.pt and model.onnx (checked against PyTorch); returns the checkpoint and
    the export's largest difference from PyTorch. Raises ExportError when the check fails."""
    model = model.cpu().eval()
    checkpoint = {
        "config": model.config.to_dict(),
        "state_dict": model.state_dict(),
        "keypoint_obj_ids": train.keypoint_obj_ids,
        "points": args.points,
        "samples": os.path.basename(args.samples),
        "seed": args.seed,
    }
    write_atomic(os.path.join(args.out, "model.pt"), lambda tmp: torch.save(checkpoint, tmp))
    fixed_train, fixed_val = fixed_picks
    example_source = val if val is not None else train
    example_rows = torch.arange(min(4, example_source.count))
    example_picks = (fixed_val if val is not None else fixed_train)[example_rows]
    example = samples_io.batch(example_source, example_rows, example_picks).inputs()
    difference = export(model, os.path.join(args.out, "model.onnx"), example, checkpoint_metadata(checkpoint), args.export_tolerance)
    return checkpoint, difference


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        device = configure_torch(args)
        train, val, fused = load_samples(args)
    except TrainingError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    config = network_config(args, train)
    model = PointKeypointVotingNet(config).to(device)
    log_rows, iterations, fixed_picks, seconds = train_network(args, model, train, val, device, fused)
    write_training_log(os.path.join(args.out, "training_log.csv"), log_rows)
    try:
        _, difference = save_and_export(args, model, train, val, fixed_picks)
    except ExportError as e:
        print(f"error: {e}; model.pt is kept (scripts/export_onnx.py exports it again)", file=sys.stderr)
        return 1
    print(f"exported {os.path.join(args.out, 'model.onnx')}: onnxruntime matches PyTorch within {difference:.2g}")

    summary = {
        "samples": args.samples,
        "val": args.val or f"{args.val_fraction} of the training images",
        "training_instances": train.count,
        "fused": args.fused,
        "fused_instances": fused.count if fused is not None else 0,
        "held_out_instances": val.count if val else 0,
        "settings": {k: v for k, v in vars(args).items() if k not in ("samples", "out", "val")},
        "network": config.to_dict(),
        "parameters": sum(p.numel() for p in model.parameters()),
        "iterations": iterations,
        "seconds": round(seconds, 1),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "final": log_rows[-1] if log_rows else None,
        "onnx_max_difference": difference,
    }
    write_text(os.path.join(args.out, "training.json"), json.dumps(summary, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
