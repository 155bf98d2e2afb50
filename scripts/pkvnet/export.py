"""Export to ONNX with the contracts of posebench's ONNX backend and refiner
stage, checked against PyTorch through onnxruntime."""

import copy
import json
import logging
import os
import tempfile
import warnings

import numpy as np
import onnx
import onnxruntime
import torch

from .model import NetworkConfig, PointKeypointVotingNet

INPUTS = ("points", "colors", "choose", "rgb", "obj_index")
OUTPUT = "directions"
# The exporter warns at length about optional torchvision operators.
logging.getLogger("torch.onnx").setLevel(logging.ERROR)

#: Largest difference allowed between onnxruntime's and PyTorch's outputs.
TOLERANCE = 1e-4


class ExportError(Exception):
    """The export does not match PyTorch, or cannot be written."""


def load_checkpoint(path: str, device="cpu") -> tuple:
    """(model in eval mode, checkpoint dict) of a `model.pt` from train.py."""
    checkpoint = torch.load(path, map_location=device, weights_only=True)
    model = PointKeypointVotingNet(NetworkConfig(**checkpoint["config"]))
    model.load_state_dict(checkpoint["state_dict"])
    return model.to(device).eval(), checkpoint


def checkpoint_metadata(checkpoint: dict) -> dict:
    """The ONNX metadata of a checkpoint of train.py: what run-eval checks
    (`posebench.keypoint_obj_ids`) and what a reader needs to know."""
    return {
        "posebench.network": "point-to-keypoint voting network (paper section III-A/B), scripts/pkvnet",
        "posebench.keypoint_obj_ids": checkpoint["keypoint_obj_ids"],
        "posebench.keypoints": checkpoint["config"]["keypoints"],
        "posebench.points": checkpoint["points"],
        "posebench.config": checkpoint["config"],
        "posebench.samples": checkpoint["samples"],
        "posebench.seed": checkpoint["seed"],
    }


def export(
    model: PointKeypointVotingNet, path: str, example: tuple, metadata: dict, tolerance: float = TOLERANCE
) -> float:
    """Writes `path` (atomically) and returns the largest difference from
    PyTorch over `example` (the five inputs, CPU tensors), at its batch size
    and at batch 1. The batch (B) and point (N) dimensions are dynamic; the
    crop is fixed at the model's crop size."""
    batch = torch.export.Dim("batch", min=1, max=4096)
    points = torch.export.Dim("points", min=4, max=65536)
    dynamic = {
        "points": {0: batch, 1: points},
        "colors": {0: batch, 1: points},
        "choose": {0: batch, 1: points},
        "rgb": {0: batch},
        "obj_index": {0: batch},
    }
    return export_checked(model, path, example, (INPUTS, (OUTPUT,)), dynamic, metadata, tolerance)


def export_checked(model, path: str, example: tuple, names: tuple, dynamic: dict, metadata: dict, tolerance: float) -> float:
    """Exports `model` with the input and output `names` ((inputs, outputs))
    and `dynamic` shapes, adds `metadata`, checks onnxruntime against PyTorch
    on `example` (at its batch size and at batch 1) within `tolerance`, and
    writes `path` atomically; returns the largest difference."""
    model = model.cpu().eval()
    inputs, outputs = names
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        raw = os.path.join(tmp, "raw.onnx")
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            program = torch.onnx.export(
                model,
                example,
                input_names=list(inputs),
                output_names=list(outputs),
                dynamic_shapes=dynamic,
                dynamo=True,
                external_data=False,
                verbose=False,
            )
        program.save(raw, external_data=False)
        graph = onnx.load(raw)
        strip_provenance(graph)
        for key, value in metadata.items():
            entry = graph.metadata_props.add()
            entry.key = key
            entry.value = value if isinstance(value, str) else json.dumps(value)
        checked = os.path.join(tmp, "model.onnx")
        onnx.save(graph, checked)
        onnx.checker.check_model(checked)
        difference = max(compare(model, checked, example, names), compare(model, checked, tuple(t[:1] for t in example), names))
        if not difference <= tolerance:
            raise ExportError(
                f"{path}: onnxruntime differs from PyTorch by {difference:.3g} (> {tolerance:g}); PyTorch itself "
                f"differs from its float64 result by {float64_difference(model, example):.3g} on these inputs, "
                "so this much comes from float32 rounding in the network"
            )
        os.replace(checked, path)
    return difference


def strip_provenance(graph: onnx.ModelProto) -> None:
    """Removes what the exporter records of the exporting machine: the
    per-node stack traces (with absolute source paths) and doc strings."""
    for node in graph.graph.node:
        del node.metadata_props[:]
        node.doc_string = ""
    for info in list(graph.graph.value_info) + list(graph.graph.input) + list(graph.graph.output):
        del info.metadata_props[:]
        info.doc_string = ""
    graph.graph.doc_string = ""
    graph.doc_string = ""


def compare(model, onnx_path: str, inputs: tuple, names: tuple = (INPUTS, (OUTPUT,))) -> float:
    """Largest absolute difference between onnxruntime and PyTorch on
    `inputs`, over every output; `names` are the (inputs, outputs) of the contract."""
    input_names, output_names = names
    session = onnxruntime.InferenceSession(onnx_path, providers=["CPUExecutionProvider"])
    found = [i.name for i in session.get_inputs()]
    if found != list(input_names):
        raise ExportError(f"{onnx_path}: inputs are {found}, the contract needs {list(input_names)}")
    feed = {name: t.numpy() for name, t in zip(input_names, inputs, strict=True)}
    ours = session.run(list(output_names), feed)
    with torch.no_grad():
        reference = _as_tuple(model(*inputs))
    difference = 0.0
    for name, got, want in zip(output_names, ours, reference, strict=True):
        want = want.numpy()
        if got.shape != want.shape:
            raise ExportError(f"{onnx_path}: output '{name}' has shape {got.shape}, PyTorch gives {want.shape}")
        difference = max(difference, float(np.abs(got - want).max()))
    return difference


def _as_tuple(outputs) -> tuple:
    return outputs if isinstance(outputs, tuple) else (outputs,)


def float64_difference(model, inputs: tuple) -> float:
    """Largest difference between the model in float32 and in float64 on
    `inputs`: how sensitive the network is to float32 rounding."""
    wide = copy.deepcopy(model).double()
    wide_inputs = tuple(t.double() if t.is_floating_point() else t for t in inputs)
    with torch.no_grad():
        narrow_out, wide_out = _as_tuple(model(*inputs)), _as_tuple(wide(*wide_inputs))
        return max(float((a.double() - b).abs().max()) for a, b in zip(narrow_out, wide_out, strict=True))
