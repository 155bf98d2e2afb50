#!/usr/bin/env python3
"""A seeded BOP results file of perturbed ground truth, for any BOP dataset folder.

usage: python3 scripts/perturbed_estimates.py DATASET_DIR SPLIT OUT.csv [--seed N]

For every target of DATASET_DIR/test_targets_bop19.json (read from DATASET_DIR/SPLIT/SCENE/scene_gt.json,
SPLIT being test, test_primesense, ...), one estimate per instance of the target's object, in turn:
the ground truth itself; small errors (1-8 degrees about a random axis, 1-15 mm); a turn of 0-360 degrees
about the first continuous symmetry of the object's models_eval/models_info.json (or of its first discrete
symmetry), so that MSSD and ADI see the symmetry; medium errors (10-40 degrees, 20-60 mm); a random
rotation; an estimate a diameter or more away (the toolkit's infinite-error shortcut). Every fifth
target gets no estimate. Standard library only; the same seed gives the same file. The toolkit needs
OUT named METHOD_DATASET-test.csv.
"""

import argparse
import json
import math
import os
import random


def axis_angle(axis, angle):
    """Rotation matrix (row-major, 9 values) of a turn by `angle` about `axis`."""
    n = math.sqrt(sum(a * a for a in axis))
    x, y, z = (a / n for a in axis)
    c, s, C = math.cos(angle), math.sin(angle), 1.0 - math.cos(angle)
    return [c + x * x * C, x * y * C - z * s, x * z * C + y * s,
            y * x * C + z * s, c + y * y * C, y * z * C - x * s,
            z * x * C - y * s, z * y * C + x * s, c + z * z * C]


def matmul(a, b):
    return [sum(a[3 * i + k] * b[3 * k + j] for k in range(3)) for i in range(3) for j in range(3)]


def apply(r, v):
    return [sum(r[3 * i + k] * v[k] for k in range(3)) for i in range(3)]


def random_axis(rng):
    while True:
        v = [rng.uniform(-1.0, 1.0) for _ in range(3)]
        n = math.sqrt(sum(a * a for a in v))
        if 0.1 < n <= 1.0:
            return [a / n for a in v]


def perturbed(rng, gt, info, kind):
    """The pose (R, t) of estimate `kind` (0 to 5) of ground truth `gt`."""
    r, t = gt["cam_R_m2c"], gt["cam_t_m2c"]
    if kind == 0:
        return r, t
    if kind == 2:
        cont = info.get("symmetries_continuous", [])
        if cont:
            axis, offset = cont[0]["axis"], cont[0]["offset"]
            turn = axis_angle(axis, rng.uniform(0.0, 2.0 * math.pi))
            # x -> R (T (x - o) + o) + t: the model turned about its axis through o.
            shift = [o - d for o, d in zip(offset, apply(turn, offset), strict=True)]
            return matmul(r, turn), [a + b for a, b in zip(apply(r, shift), t, strict=True)]
        disc = info.get("symmetries_discrete", [])
        if disc:
            m = disc[0]
            rs, ts = [m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]], [m[3], m[7], m[11]]
            return matmul(r, rs), [a + b for a, b in zip(apply(r, ts), t, strict=True)]
        kind = 1
    degrees, mm = {1: (8.0, 15.0), 3: (40.0, 60.0)}.get(kind, (0.0, 0.0))
    if kind == 4:
        rot = axis_angle(random_axis(rng), rng.uniform(0.0, math.pi))
        return matmul(rot, r), [a + rng.uniform(-10.0, 10.0) for a in t]
    if kind == 5:
        d = info["diameter"] * rng.uniform(1.0, 1.5)
        return r, [a + d * u for a, u in zip(t, random_axis(rng), strict=True)]
    low = 1.0 if kind == 1 else 10.0
    rot = axis_angle(random_axis(rng), math.radians(rng.uniform(low, degrees)))
    low_mm = 1.0 if kind == 1 else 20.0
    shift = [rng.uniform(low_mm, mm) * u for u in random_axis(rng)]
    return matmul(rot, r), [a + b for a, b in zip(t, shift, strict=True)]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset")
    parser.add_argument("split")
    parser.add_argument("out")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    with open(os.path.join(args.dataset, "models_eval", "models_info.json")) as f:
        infos = json.load(f)
    with open(os.path.join(args.dataset, "test_targets_bop19.json")) as f:
        targets = json.load(f)
    scenes = {}
    rows = []
    for index, target in enumerate(targets):
        if index % 5 == 4:
            continue
        scene, im, obj = target["scene_id"], target["im_id"], target["obj_id"]
        if scene not in scenes:
            with open(os.path.join(args.dataset, args.split, f"{scene:06d}", "scene_gt.json")) as f:
                scenes[scene] = json.load(f)
        for gt in scenes[scene][str(im)]:
            if gt["obj_id"] != obj:
                continue
            r, t = perturbed(rng, gt, infos[str(obj)], index % 6)
            score = round(rng.uniform(0.1, 1.0), 6)
            rows.append(f"{scene},{im},{obj},{score},{' '.join(map(repr, r))},"
                        f"{' '.join(map(repr, t))},{0.01 * (1 + im % 3)}")
    with open(args.out, "w") as f:
        f.write("scene_id,im_id,obj_id,score,R,t,time\n")
        f.write("\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
