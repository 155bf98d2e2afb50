"""Trains the paper's iterative pose refiner (DenseFusion's PoseRefineNet) on
the `.npz` of `posebench prepare-data samples` and exports it to ONNX for
run-eval's `--refine net:MODEL.onnx`.

Usage (see docs/training.md, "The learned refiner"):

    .venv/bin/python scripts/train_refiner.py --samples train.npz --val test.npz \\
        --out runs/refiner [--epochs 60] [--iterations 2] [--rotation-deg 30] ...

Writes to --out:
    refiner.pt         the weights and everything needed to rebuild the refiner
    refiner.onnx       the export, with the refiner stage's contract (checked
                       against PyTorch through onnxruntime, within 1e-4)
    training_log.csv   per epoch: loss, and on the held-out instances the
                       median rotation error (objects without symmetries)
                       and translation error and the mean ADD(-S) before
                       and after refinement, time
    training.json      settings, data, seed, time and the final figures

Training poses: the ground truth perturbed by a rotation about a random axis
(angle uniform in [0, --rotation-deg]) and a translation (each component
uniform in [-t, t], t = --translation-mm): the errors the voting and the
weighted fit leave. The loss is DenseFusion's refiner loss: the mean distance
between the model points under the refined pose and under the ground truth
(for a symmetric object, to the nearest ground-truth-posed model point:
ADD-S), summed over --iterations refinement steps, each step starting from
the previous one's pose with the gradient cut (as DenseFusion's training
does); plus, weighted by --correspondence-weight, the mean distance between
the points' predicted model coordinates and their true ones (objects without
symmetries; see scripts/pkvnet/refiner.py). Every random step is seeded by
--seed.
"""

import argparse
import json
import math
import os
import sys
import time

import numpy as np
import torch
from pkvnet import data as samples_io
from pkvnet.export import ExportError, export_checked
from pkvnet.refiner import (
    INPUTS,
    OUTPUTS,
    PoseRefiner,
    RefinerConfig,
    correspondence_error,
    refine_step,
    refine_step_for_training,
    to_model_frame,
)
from train import TrainingError, configure_torch, write_atomic, write_text, write_training_log


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--samples", required=True, help="training .npz from `posebench prepare-data samples`")
    p.add_argument("--val", help="held-out .npz; default: --val-fraction of the training images")
    p.add_argument("--val-fraction", type=float, default=0.1, help="images held out when --val is not given")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--epochs", type=int, default=60)
    p.add_argument("--batch-size", type=int, default=32, help="instances per iteration")
    p.add_argument("--points", type=int, default=500, help="points per instance the refiner sees (N)")
    p.add_argument("--iterations", type=int, default=2, help="refinement steps per training pose (and the recommended count)")
    p.add_argument("--rotation-deg", type=float, default=30.0, help="largest rotation of the training perturbations")
    p.add_argument("--translation-mm", type=float, default=20.0, help="largest translation per axis of the perturbations")
    p.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (cosine decay to 1/20 of it)")
    p.add_argument(
        "--correspondence-weight",
        type=float,
        default=1.0,
        help="weight of the point-wise loss (predicted against true model coordinates) beside the pose loss",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--threads", type=int, help="CPU threads (default: all)")
    p.add_argument("--max-iterations", type=int, help="stop after this many iterations (smoke runs)")
    p.add_argument("--export-tolerance", type=float, default=1e-4, help="largest allowed onnxruntime/PyTorch difference")
    p.add_argument("--width", type=int, default=32)
    p.add_argument("--global-width", type=int, default=256)
    return p.parse_args(argv)


def random_rotations(count: int, max_deg: float, generator: torch.Generator) -> torch.Tensor:
    """Rotations [count, 3, 3] about uniformly random axes by angles uniform in [0, max_deg]."""
    axis = torch.nn.functional.normalize(torch.randn(count, 3, generator=generator), dim=1)
    angle = torch.rand(count, generator=generator) * math.radians(max_deg)
    k = torch.zeros(count, 3, 3)
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - k.transpose(1, 2)
    s, c = angle.sin().view(-1, 1, 1), angle.cos().view(-1, 1, 1)
    return torch.eye(3).expand(count, 3, 3) + s * k + (1 - c) * torch.bmm(k, k)


def perturb(rotation, translation, args, generator: torch.Generator) -> tuple:
    """The ground-truth poses [B, 3, 3], [B, 3] perturbed as the module documentation says."""
    count = rotation.shape[0]
    delta = random_rotations(count, args.rotation_deg, generator)
    shift = (2 * torch.rand(count, 3, generator=generator) - 1) * args.translation_mm / 1000.0
    return torch.bmm(delta, rotation), translation + shift


def pose_distances(model_points, symmetric, rotation, translation, gt_rotation, gt_translation) -> torch.Tensor:
    """Per instance, the mean distance (m) of the model points [B, Q, 3]
    between the two poses: ADD, or ADD-S where `symmetric` [B]."""
    posed = torch.bmm(model_points, rotation.transpose(1, 2)) + translation.unsqueeze(1)
    target = torch.bmm(model_points, gt_rotation.transpose(1, 2)) + gt_translation.unsqueeze(1)
    add = (posed - target).norm(dim=2).mean(dim=1)
    if not symmetric.any():
        return add
    nearest = torch.cdist(posed[symmetric], target[symmetric]).min(dim=2).values.mean(dim=1)
    out = add.clone()
    out[symmetric] = nearest
    return out


def rotation_error_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    cos = ((torch.bmm(a, b.transpose(1, 2)).diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2).clamp(-1, 1)
    return torch.rad2deg(torch.acos(cos))


def gather_points(samples, rows, picks) -> tuple:
    def gather3(t):
        return torch.gather(t[rows], 1, picks.unsqueeze(-1).expand(-1, -1, 3))

    return gather3(samples.points), gather3(samples.colors)


def pose_errors(samples, obj, rotation, translation, gt_rotation, gt_translation) -> tuple:
    """Per instance: rotation error (deg; NaN for a symmetric object, whose
    rotation the ADD-S loss leaves free about its symmetries), translation
    error (mm), ADD(-S) (mm)."""
    rotation_error = rotation_error_deg(rotation, gt_rotation)
    rotation_error[samples.symmetric[obj]] = float("nan")
    return (
        rotation_error,
        (translation - gt_translation).norm(dim=1) * 1000,
        pose_distances(samples.model_points[obj], samples.symmetric[obj], rotation, translation, gt_rotation, gt_translation) * 1000,
    )


def evaluate(refiner, samples, fixed, args, device) -> dict:
    """Median rotation (deg, objects without symmetries) and translation (mm)
    errors and mean ADD(-S) (mm) of the held-out instances' fixed perturbed
    poses, before and after --iterations refinement steps."""
    picks, start_rotation, start_translation = fixed
    refiner.eval()
    before, after = [], []
    with torch.no_grad():
        for start in range(0, samples.count, 128):
            rows = torch.arange(start, min(start + 128, samples.count))
            points, colors = gather_points(samples, rows, picks[rows])
            obj = samples.obj_index[rows]
            gt_r, gt_t = samples.rotation[rows], samples.translation[rows]
            r, t = start_rotation[rows], start_translation[rows]
            before.append(pose_errors(samples, obj, r, t, gt_r, gt_t))
            r, t = r.to(device), t.to(device)
            for _ in range(args.iterations):
                r, t = refine_step(refiner, points.to(device), colors.to(device), obj.to(device), r, t)
            after.append(pose_errors(samples, obj, r.cpu(), t.cpu(), gt_r, gt_t))

    def joined(parts, i):
        return torch.cat([p[i] for p in parts])

    return {
        "rotation_median_deg_before": joined(before, 0).nanmedian().item(),
        "rotation_median_deg_after": joined(after, 0).nanmedian().item(),
        "translation_median_mm_before": joined(before, 1).median().item(),
        "translation_median_mm_after": joined(after, 1).median().item(),
        "add_mean_mm_before": joined(before, 2).mean().item(),
        "add_mean_mm_after": joined(after, 2).mean().item(),
    }


def fixed_perturbations(samples, args, seed: int) -> tuple:
    generator = torch.Generator().manual_seed(seed)
    picks = samples_io.random_picks(samples.count, samples.pool, args.points, generator)
    rotation, translation = perturb(samples.rotation, samples.translation, args, generator)
    return picks, rotation, translation


def train(args, refiner, train_set, val, device) -> tuple:
    generator = torch.Generator().manual_seed(args.seed)
    optimiser = torch.optim.Adam(refiner.parameters(), lr=args.lr)
    per_epoch = math.ceil(train_set.count / args.batch_size)
    total = args.epochs * per_epoch
    if args.max_iterations:
        total = min(total, args.max_iterations)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, T_max=max(total, 1), eta_min=args.lr / 20)
    fixed_val = fixed_perturbations(val, args, args.seed + 1) if val is not None else None
    log_rows, iteration, began = [], 0, time.monotonic()
    for epoch in range(1, args.epochs + 1):
        refiner.train()
        order = torch.randperm(train_set.count, generator=generator)
        losses = []
        for start in range(0, train_set.count, args.batch_size):
            if iteration >= total:
                break
            rows = order[start : start + args.batch_size]
            picks = samples_io.random_picks(len(rows), train_set.pool, args.points, generator)
            points, colors = gather_points(train_set, rows, picks)
            obj = train_set.obj_index[rows]
            gt_r, gt_t = train_set.rotation[rows], train_set.translation[rows]
            r, t = perturb(gt_r, gt_t, args, generator)
            points, colors, obj, gt_r, gt_t, r, t = (x.to(device) for x in (points, colors, obj, gt_r, gt_t, r, t))
            model_points, symmetric = train_set.model_points.to(device)[obj], train_set.symmetric.to(device)[obj]
            loss = 0.0
            for _ in range(args.iterations):
                r, t, model = refine_step_for_training(refiner, points, colors, obj, r, t)
                loss = loss + pose_distances(model_points, symmetric, r, t, gt_r, gt_t).mean()
                if args.correspondence_weight > 0:
                    loss = loss + args.correspondence_weight * correspondence_error(model, points, gt_r, gt_t, symmetric)
                r, t = r.detach(), t.detach()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            losses.append(loss.item())
            iteration += 1
        row = {"epoch": epoch, "iterations": iteration, "loss": float(np.mean(losses)) if losses else float("nan")}
        if val is not None:
            row.update(evaluate(refiner, val, fixed_val, args, device))
        row["seconds"] = time.monotonic() - began
        log_rows.append(row)
        shown = ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items())
        print(shown, flush=True)
        if iteration >= total:
            break
    return log_rows, iteration, fixed_val, time.monotonic() - began


def export_refiner(refiner, path: str, example: tuple, metadata: dict, tolerance: float) -> float:
    """Writes the refiner's ONNX file (batch and point dimensions dynamic)."""
    batch = torch.export.Dim("batch", min=1, max=4096)
    points = torch.export.Dim("points", min=4, max=65536)
    dynamic = {"points": {0: batch, 1: points}, "colors": {0: batch, 1: points}, "obj_index": {0: batch}}
    return export_checked(refiner, path, example, (INPUTS, OUTPUTS), dynamic, metadata, tolerance)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        device = configure_torch(args)
        try:
            everything = samples_io.load_refiner_samples(args.samples)
            if args.val:
                train_set, val = everything, samples_io.load_refiner_samples(args.val)
            else:
                train_set, val = samples_io.split_by_image(everything, args.val_fraction, args.seed)
        except samples_io.SamplesError as e:
            raise TrainingError(str(e)) from e
        for name, s in (("training", train_set), ("held-out", val)):
            if s is not None and s.pool < args.points:
                raise TrainingError(f"{s.path}: {name} instances hold {s.pool} points, fewer than --points {args.points}")
        if val is not None and val.keypoint_obj_ids != train_set.keypoint_obj_ids:
            raise TrainingError(f"{val.path}: its objects differ from {train_set.path}'s")
        if args.iterations < 1:
            raise TrainingError("--iterations must be at least 1")
    except TrainingError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    config = RefinerConfig(objects=len(train_set.keypoint_obj_ids), width=args.width, global_width=args.global_width)
    refiner = PoseRefiner(config).to(device)
    log_rows, iterations, fixed_val, seconds = train(args, refiner, train_set, val, device)
    write_training_log(os.path.join(args.out, "training_log.csv"), log_rows)

    refiner = refiner.cpu().eval()
    checkpoint = {
        "config": config.to_dict(),
        "state_dict": refiner.state_dict(),
        "refiner_obj_ids": train_set.keypoint_obj_ids,
        "points": args.points,
        "iterations": args.iterations,
        "samples": os.path.basename(args.samples),
        "seed": args.seed,
    }
    write_atomic(os.path.join(args.out, "refiner.pt"), lambda tmp: torch.save(checkpoint, tmp))
    source = val if val is not None else train_set
    rows = torch.arange(min(4, source.count))
    generator = torch.Generator().manual_seed(args.seed + 2)
    points, colors = gather_points(source, rows, samples_io.random_picks(len(rows), source.pool, args.points, generator))
    r, t = perturb(source.rotation[rows], source.translation[rows], args, generator)
    example = (to_model_frame(points, r, t), colors, source.obj_index[rows])
    metadata = {
        "posebench.network": "iterative pose refiner (DenseFusion's PoseRefineNet, the paper's refinement), scripts/pkvnet",
        "posebench.refiner_obj_ids": train_set.keypoint_obj_ids,
        "posebench.iterations": args.iterations,
        "posebench.points": args.points,
        "posebench.config": config.to_dict(),
        "posebench.samples": os.path.basename(args.samples),
        "posebench.seed": args.seed,
    }
    try:
        difference = export_refiner(refiner, os.path.join(args.out, "refiner.onnx"), example, metadata, args.export_tolerance)
    except ExportError as e:
        print(f"error: {e}; refiner.pt is kept", file=sys.stderr)
        return 1
    print(f"exported {os.path.join(args.out, 'refiner.onnx')}: onnxruntime matches PyTorch within {difference:.2g}")
    summary = {
        "samples": args.samples,
        "val": args.val or f"{args.val_fraction} of the training images",
        "training_instances": train_set.count,
        "held_out_instances": val.count if val is not None else 0,
        "settings": {k: v for k, v in vars(args).items() if k not in ("samples", "out", "val")},
        "network": config.to_dict(),
        "parameters": sum(p.numel() for p in refiner.parameters()),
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
