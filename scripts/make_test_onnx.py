"""Writes small ONNX models that follow posebench's ONNX backend contract,
and reference outputs computed by onnxruntime, for the Rust tests.

The contract (docs/method.md, "The ONNX backend"): inputs `points` [B,N,3] f32
(metres), `colors` [B,N,3] f32, `choose` [B,N] i64 (cells of the crop),
`rgb` [B,3,H,W] f32, `obj_index` [B] i64; output `directions` [B,N,K+1,3].

The network is a seeded random two-layer point-wise MLP over the point,
its colour, the crop pixel it falls in and an object embedding, with
unit-vector outputs: not trained, but it reads every input, so a wrong
input layout changes its output.

Files written into --out:
  tiny.onnx           the contract, B and N dynamic, H = W = 32, K + 1 = 9
  wrong_names.onnx    input `points` renamed `xyz`
  wrong_shape.onnx    `points` is [B, N, 4]
  wrong_keypoints.onnx  output [B, N, 5, 3]
  tuned.onnx          tiny.onnx with voting settings in its metadata
                      (`posebench.voting`: theta 0.9, vote refinement)
  bad_voting.onnx     tiny.onnx whose `posebench.voting` has theta 2
  reference.json      inputs (B = 3, N = 50) and onnxruntime's output of tiny.onnx

and models of the refiner stage's contract (docs/training.md, "The learned refiner"):
inputs `points` [B,N,3] f32, `colors` [B,N,3] f32, `obj_index` [B] i64;
outputs `rotation` [B,4] (w, x, y, z) and `translation` [B,3]. The test
refiner's residual is known in closed form: the rotation is the constant
quaternion REFINER_ROTATION (not normalised: the stage normalises it) and
the translation the mean of the input points, so after any iteration the
pose's translation is the centroid of the observed points and its rotation
the start's times the constant's power (colours and obj_index are read,
times zero).
  refiner.onnx                 the contract, objects REFINER_OBJECTS in its metadata
  refiner_no_objects.onnx      no `posebench.refiner_obj_ids` metadata
  refiner_wrong_output.onnx    `translation` is [B, 4]
  refiner_other_objects.onnx   trained on objects [1, 2] only
"""

import argparse
import json
import pathlib

import numpy as np
import onnx
import onnxruntime as ort
from onnx import TensorProto, helper, numpy_helper

CROP = 32
OBJECTS = 6
HIDDEN = 32


#: The voting settings of tuned.onnx (posebench.voting).
TUNED_VOTING = {"theta": 0.9, "refine": True}


def build(point_dims=3, keypoints=9, points_name="points", seed=0, metadata=None):
    rng = np.random.default_rng(seed)
    features = point_dims + 6
    init = [
        numpy_helper.from_array(
            rng.normal(0, 1, (OBJECTS, features)).astype(np.float32), "embedding"
        ),
        numpy_helper.from_array(
            rng.normal(0, 1, (features, HIDDEN)).astype(np.float32), "w1"
        ),
        numpy_helper.from_array(rng.normal(0, 0.1, HIDDEN).astype(np.float32), "b1"),
        numpy_helper.from_array(
            rng.normal(0, 1, (HIDDEN, keypoints * 3)).astype(np.float32), "w2"
        ),
        numpy_helper.from_array(
            rng.normal(0, 0.1, keypoints * 3).astype(np.float32), "b2"
        ),
        numpy_helper.from_array(np.array([0, 3, -1], dtype=np.int64), "flat_shape"),
        numpy_helper.from_array(
            np.array([0, 0, keypoints, 3], dtype=np.int64), "out_shape"
        ),
        numpy_helper.from_array(np.array([1], dtype=np.int64), "axis1"),
        numpy_helper.from_array(np.array([1e-12], dtype=np.float32), "eps"),
    ]
    nodes = [
        helper.make_node("Reshape", ["rgb", "flat_shape"], ["rgb_flat"]),
        helper.make_node("Unsqueeze", ["choose", "axis1"], ["choose1"]),
        helper.make_node("Concat", ["choose1"] * 3, ["choose3"], axis=1),
        helper.make_node("GatherElements", ["rgb_flat", "choose3"], ["pix_cn"], axis=2),
        helper.make_node("Transpose", ["pix_cn"], ["pix"], perm=[0, 2, 1]),
        helper.make_node("Gather", ["embedding", "obj_index"], ["emb"], axis=0),
        helper.make_node("Unsqueeze", ["emb", "axis1"], ["emb1"]),
        helper.make_node("Concat", [points_name, "colors", "pix"], ["feat0"], axis=2),
        helper.make_node("Add", ["feat0", "emb1"], ["feat"]),
        helper.make_node("MatMul", ["feat", "w1"], ["h0"]),
        helper.make_node("Add", ["h0", "b1"], ["h1"]),
        helper.make_node("Relu", ["h1"], ["h"]),
        helper.make_node("MatMul", ["h", "w2"], ["o0"]),
        helper.make_node("Add", ["o0", "b2"], ["o1"]),
        helper.make_node("Reshape", ["o1", "out_shape"], ["o"]),
        helper.make_node("ReduceSumSquare", ["o"], ["sq"], axes=[3], keepdims=1),
        helper.make_node("Add", ["sq", "eps"], ["sq_eps"]),
        helper.make_node("Sqrt", ["sq_eps"], ["norm"]),
        helper.make_node("Div", ["o", "norm"], ["directions"]),
    ]
    inputs = [
        helper.make_tensor_value_info(points_name, TensorProto.FLOAT, ["B", "N", point_dims]),
        helper.make_tensor_value_info("colors", TensorProto.FLOAT, ["B", "N", 3]),
        helper.make_tensor_value_info("choose", TensorProto.INT64, ["B", "N"]),
        helper.make_tensor_value_info("rgb", TensorProto.FLOAT, ["B", 3, CROP, CROP]),
        helper.make_tensor_value_info("obj_index", TensorProto.INT64, ["B"]),
    ]
    outputs = [
        helper.make_tensor_value_info(
            "directions", TensorProto.FLOAT, ["B", "N", keypoints, 3]
        )
    ]
    return finish(helper.make_graph(nodes, "posebench_test_mlp", inputs, outputs, init), metadata)


def finish(graph, metadata=None):
    """The checked model of `graph` (opset 17, IR 9), with `metadata` entries."""
    model = helper.make_model(
        graph,
        opset_imports=[helper.make_opsetid("", 17)],
        producer_name="posebench scripts/make_test_onnx.py",
    )
    model.ir_version = 9
    for key, value in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key = key
        entry.value = value
    onnx.checker.check_model(model)
    return model


#: The test refiner's constant rotation residual (w, x, y, z), not normalised.
REFINER_ROTATION = (2.0, 0.1, -0.05, 0.02)
#: The objects of the synthetic dataset, in obj_index order.
REFINER_OBJECTS = [1, 5, 6, 8, 10, 11]


def build_refiner(translation_width=3, objects=REFINER_OBJECTS):
    """A refiner of the contract whose residual is known (see the module documentation)."""
    init = [
        numpy_helper.from_array(np.array(REFINER_ROTATION, dtype=np.float32), "q0"),
        numpy_helper.from_array(np.array([1], dtype=np.int64), "axis1"),
        numpy_helper.from_array(np.array([0.0], dtype=np.float32), "zero"),
    ]
    nodes = [
        helper.make_node("ReduceMean", ["points"], ["centroid"], axes=[1], keepdims=0),
        helper.make_node("ReduceMean", ["colors"], ["colour_mean"], axes=[1, 2], keepdims=1),
        helper.make_node("Squeeze", ["colour_mean", "axis1"], ["colour_b1"]),
        helper.make_node("Cast", ["obj_index"], ["obj_float"], to=TensorProto.FLOAT),
        helper.make_node("Unsqueeze", ["obj_float", "axis1"], ["obj_b1"]),
        helper.make_node("Add", ["colour_b1", "obj_b1"], ["read"]),
        helper.make_node("Mul", ["read", "zero"], ["nothing"]),
        helper.make_node("Add", ["q0", "nothing"], ["rotation"]),
    ]
    if translation_width == 3:
        nodes.append(helper.make_node("Add", ["centroid", "nothing"], ["translation"]))
    else:
        nodes.append(helper.make_node("Concat", ["centroid", "nothing"], ["translation"], axis=1))
    inputs = [
        helper.make_tensor_value_info("points", TensorProto.FLOAT, ["B", "N", 3]),
        helper.make_tensor_value_info("colors", TensorProto.FLOAT, ["B", "N", 3]),
        helper.make_tensor_value_info("obj_index", TensorProto.INT64, ["B"]),
    ]
    outputs = [
        helper.make_tensor_value_info("rotation", TensorProto.FLOAT, ["B", 4]),
        helper.make_tensor_value_info("translation", TensorProto.FLOAT, ["B", translation_width]),
    ]
    graph = helper.make_graph(nodes, "posebench_test_refiner", inputs, outputs, init)
    return finish(graph, None if objects is None else {"posebench.refiner_obj_ids": json.dumps(objects)})


def reference_inputs(batch=3, points=50, seed=1):
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-0.1, 0.1, (batch, points, 3)) + np.array([0.0, 0.0, 0.7])
    return {
        "points": xyz.astype(np.float32),
        "colors": rng.uniform(0, 1, (batch, points, 3)).astype(np.float32),
        "choose": rng.integers(0, CROP * CROP, (batch, points)).astype(np.int64),
        "rgb": rng.uniform(0, 1, (batch, 3, CROP, CROP)).astype(np.float32),
        "obj_index": rng.integers(0, OBJECTS, batch).astype(np.int64),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=pathlib.Path)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    onnx.save(build(), args.out / "tiny.onnx")
    onnx.save(build(points_name="xyz"), args.out / "wrong_names.onnx")
    onnx.save(build(point_dims=4), args.out / "wrong_shape.onnx")
    onnx.save(build(keypoints=5), args.out / "wrong_keypoints.onnx")
    onnx.save(build(metadata={"posebench.voting": json.dumps(TUNED_VOTING)}), args.out / "tuned.onnx")
    onnx.save(build(metadata={"posebench.voting": json.dumps({"theta": 2.0, "refine": False})}), args.out / "bad_voting.onnx")
    onnx.save(build_refiner(), args.out / "refiner.onnx")
    onnx.save(build_refiner(objects=None), args.out / "refiner_no_objects.onnx")
    onnx.save(build_refiner(translation_width=4), args.out / "refiner_wrong_output.onnx")
    onnx.save(build_refiner(objects=[1, 2]), args.out / "refiner_other_objects.onnx")

    inputs = reference_inputs()
    session = ort.InferenceSession(
        str(args.out / "tiny.onnx"), providers=["CPUExecutionProvider"]
    )
    (directions,) = session.run(["directions"], inputs)
    reference = {
        "inputs": {
            name: {"shape": list(a.shape), "values": a.ravel().tolist()}
            for name, a in inputs.items()
        },
        "directions": {
            "shape": list(directions.shape),
            "values": directions.ravel().tolist(),
        },
    }
    (args.out / "reference.json").write_text(json.dumps(reference))
    print(f"wrote {args.out}: 4 models and 4 refiners, reference output {directions.shape}")


if __name__ == "__main__":
    main()
