"""Fixtures of the package's tests: ../shared beside the project (required in CI)."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared"
MEGAPOSE = "peer/bop_toolkit_lmo/cnos-fastsammegapose_lmo-test_16ab01bd-f020-4194-9750-d42fc7f875d2.csv"
GROUND_TRUTH = "peer/bop_toolkit_lmo/gt-pbrreal-rgb-mmodel_lmo-test_lmo.csv"


@pytest.fixture(scope="session")
def shared():
    """The shared folder; its absence fails in CI and skips elsewhere."""
    if (SHARED / "lmo").is_dir() and (SHARED / "peer").is_dir():
        return SHARED
    if os.environ.get("CI") == "true":
        pytest.fail(f"../shared (with lmo/ and peer/) is required in CI but was not found at {SHARED}")
    pytest.skip("../shared not found beside the project")


def read_results(path):
    """A BOP results CSV as arrays: scene_id, im_id, obj_id, score, R (B, 3, 3), t (B, 3)."""
    rows = [line.split(",") for line in Path(path).read_text().splitlines()[1:]]
    ids = np.array([[int(r[0]), int(r[1]), int(r[2])] for r in rows])
    score = np.array([float(r[3]) for r in rows])
    R = np.array([[float(v) for v in r[4].split()] for r in rows]).reshape(-1, 3, 3)
    t = np.array([[float(v) for v in r[5].split()] for r in rows])
    return ids[:, 0], ids[:, 1], ids[:, 2], score, R, t


def scene_gt(shared):
    """LM-O's ground truth of scene 2: {im_id: [(obj_id, R, t), ...]}."""
    data = json.loads((shared / "lmo/test/000002/scene_gt.json").read_text())
    return {
        int(im): [(g["obj_id"], np.array(g["cam_R_m2c"]).reshape(3, 3), np.array(g["cam_t_m2c"], dtype=float)) for g in gts]
        for im, gts in data.items()
    }


def official_errors(shared, kind):
    """The official toolkit's errors of the MegaPose file: {(im_id, obj_id, score, gt_id): error}."""
    text = (shared / f"peer/bop_toolkit_lmo/official_errors/errors_{kind}.json").read_text()
    out = {}
    for e in json.loads(text):
        for gt, values in e["errors"].items():
            out[(e["im_id"], e["obj_id"], e["score"], int(gt))] = values[0]
    return out
