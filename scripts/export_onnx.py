"""Exports a checkpoint of scripts/train.py (`model.pt`) to ONNX with the
contract of posebench's ONNX backend, checked against PyTorch through
onnxruntime (within --tolerance, 1e-4) on instances of a samples file.

Usage:
    .venv/bin/python scripts/export_onnx.py --checkpoint runs/net/model.pt \\
        --samples held-out.npz --out model.onnx
"""

import argparse
import sys

import torch
from pkvnet import data as samples_io
from pkvnet.export import ExportError, checkpoint_metadata, export, load_checkpoint


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True, help="model.pt from scripts/train.py")
    p.add_argument("--samples", required=True, help=".npz of `prepare-data samples`: the check's inputs")
    p.add_argument("--out", required=True, help="the .onnx file to write")
    p.add_argument("--tolerance", type=float, default=1e-4, help="largest difference from PyTorch")
    args = p.parse_args(argv)
    try:
        model, checkpoint = load_checkpoint(args.checkpoint)
        samples = samples_io.load(args.samples)
    except (OSError, KeyError, RuntimeError) as e:
        print(f"error: {args.checkpoint}: not a checkpoint of scripts/train.py: {e}", file=sys.stderr)
        return 2
    except samples_io.SamplesError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    points = checkpoint["points"]
    crop = checkpoint["config"]["crop_size"]
    if samples.pool < points or samples.keypoint_obj_ids != checkpoint["keypoint_obj_ids"] or samples.crop_size != crop:
        print(
            f"error: {args.samples}: the check needs {points} points per instance, crops of {crop} px "
            f"and objects {checkpoint['keypoint_obj_ids']}",
            file=sys.stderr,
        )
        return 2
    rows = torch.arange(min(4, samples.count))
    picks = samples_io.random_picks(len(rows), samples.pool, points, torch.Generator().manual_seed(0))
    example = samples_io.batch(samples, rows, picks).inputs()
    try:
        difference = export(model, args.out, example, checkpoint_metadata(checkpoint), args.tolerance)
    except ExportError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"exported {args.out}: onnxruntime matches PyTorch within {difference:.2g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
