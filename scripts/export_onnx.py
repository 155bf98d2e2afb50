"""Exports a checkpoint of scripts/train.py (`model.pt`) to ONNX with the
contract of posebench's ONNX backend, checked against PyTorch through
onnxruntime (within --tolerance, 1e-4) on instances of a samples file.

Usage:
    .venv/bin/python scripts/export_onnx.py --checkpoint runs/net/model.pt \\
        --samples held-out.npz --out model.onnx [--voting-theta 0.95 --vote-refine]

--voting-theta records the voting settings the network was tuned with on
validation data (metadata `posebench.voting`); run-eval then votes with them
unless its --theta and --vote-refine say otherwise. The paper's threshold,
0.999 (2.6 deg), suits a network whose vectors are off by about a degree; a
network with larger angular errors finds its keypoints better with a wider
one, chosen on a validation set (never on the test set).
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
    p.add_argument("--voting-theta", type=float, help="record this vote threshold (a cosine) as the network's own")
    p.add_argument("--vote-refine", action="store_true", help="record vote refinement as the network's own (with --voting-theta)")
    args = p.parse_args(argv)
    if args.vote_refine and args.voting_theta is None:
        p.error("--vote-refine needs --voting-theta")
    if args.voting_theta is not None and not -1.0 <= args.voting_theta <= 1.0:
        p.error(f"--voting-theta {args.voting_theta} is not a cosine (between -1 and 1)")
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
        metadata = checkpoint_metadata(checkpoint)
        if args.voting_theta is not None:
            metadata["posebench.voting"] = {"theta": args.voting_theta, "refine": args.vote_refine}
        difference = export(model, args.out, example, metadata, args.tolerance)
    except ExportError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"exported {args.out}: onnxruntime matches PyTorch within {difference:.2g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
