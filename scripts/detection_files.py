#!/usr/bin/env python3
"""Seeded BOP results files for 6D detection (BOP'24), made from LM-O's ground truth.

usage: python3 scripts/detection_files.py rules|ties|scale DATASET_DIR OUT.csv [--seed N]

  rules  about 40 images: true detections with random scores, false positives above true ones,
         duplicates, estimates of objects the image does not show, estimates of ground truths under
         10 % visible, an image with 120 estimates (20 over the limit) and an image that is no target.
  ties   every score 1.0: true and false detections of one object in varying orders, so that the
         precision-recall curve depends on how ties are ordered.
  scale  MegaPose's LM-O file (--base) plus seeded detections of the objects each image shows, near
         their ground truth or off it, until every image has 100: about 20,000 (the speed test).

Standard library only; the same seed gives the same file. The toolkit needs OUT named
METHOD_lmo-test.csv.
"""

import argparse
import json
import math
import os
import random


def rotation(axis_angle):
    """Rotation matrix (row-major, 9 values) of an axis-angle vector."""
    ax, ay, az = axis_angle
    theta = math.sqrt(ax * ax + ay * ay + az * az)
    if theta == 0.0:
        return [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    x, y, z = ax / theta, ay / theta, az / theta
    c, s, C = math.cos(theta), math.sin(theta), 1.0 - math.cos(theta)
    return [c + x * x * C, x * y * C - z * s, x * z * C + y * s,
            y * x * C + z * s, c + y * y * C, y * z * C - x * s,
            z * x * C - y * s, z * y * C + x * s, c + z * z * C]


def matmul(a, b):
    return [sum(a[3 * i + k] * b[3 * k + j] for k in range(3)) for i in range(3) for j in range(3)]


def jittered(rng, gt, degrees, mm):
    """The ground-truth pose turned by about `degrees` and moved by about `mm`."""
    angle = math.radians(degrees) * rng.uniform(0.5, 1.5)
    axis = [rng.gauss(0, 1) for _ in range(3)]
    norm = math.sqrt(sum(v * v for v in axis)) or 1.0
    r = matmul(rotation([angle * v / norm for v in axis]), gt["cam_R_m2c"])
    direction = [rng.gauss(0, 1) for _ in range(3)]
    norm = math.sqrt(sum(v * v for v in direction)) or 1.0
    t = [gt["cam_t_m2c"][i] + mm * rng.uniform(0.5, 1.5) * direction[i] / norm for i in range(3)]
    return r, t


def row(scene, im, obj, score, r, t, time=1.5):
    return "{},{},{},{},{},{},{}".format(
        scene, im, obj, repr(float(score)), " ".join(repr(float(v)) for v in r),
        " ".join(repr(float(v)) for v in t), repr(float(time)))


def load(dataset):
    scene_dir = os.path.join(dataset, "test", "000002")
    gt = json.load(open(os.path.join(scene_dir, "scene_gt.json")))
    info = json.load(open(os.path.join(scene_dir, "scene_gt_info.json")))
    targets = json.load(open(os.path.join(dataset, "test_targets_bop19.json")))
    images = sorted({t["im_id"] for t in targets if t["scene_id"] == 2})
    return gt, info, images


LMO_OBJECTS = [1, 5, 6, 8, 9, 10, 11, 12]


def rules(rng, gt, info, images):
    rows = []
    chosen = sorted(rng.sample(images, 40))
    for n, im in enumerate(chosen):
        insts = gt[str(im)]
        shown = {g["obj_id"] for g in insts}
        for gt_id, g in enumerate(insts):
            visib = info[str(im)][gt_id]["visib_fract"]
            obj = g["obj_id"]
            kind = rng.random()
            if visib < 0.1:
                # An estimate of a ground truth that is no target: neither true nor false.
                rows.append(row(2, im, obj, rng.random(), *jittered(rng, g, 2, 3)))
            elif kind < 0.5:
                rows.append(row(2, im, obj, rng.random(), *jittered(rng, g, 1, 2)))
            elif kind < 0.7:
                # A false positive above the true one.
                s = rng.random()
                rows.append(row(2, im, obj, s, *jittered(rng, g, 30, 80)))
                rows.append(row(2, im, obj, s * 0.9, *jittered(rng, g, 1, 2)))
            elif kind < 0.85:
                # A duplicate: the same estimate twice.
                line = row(2, im, obj, rng.random(), *jittered(rng, g, 1, 3))
                rows += [line, line]
            # else: no estimate (a miss).
        absent = [o for o in LMO_OBJECTS if o not in shown]
        if absent:
            # An object the image does not show: not evaluated by the toolkit.
            rows.append(row(2, im, rng.choice(absent), rng.random(), *jittered(rng, insts[0], 10, 20)))
        if n == 0:
            # 120 estimates in one image: the 20 lowest are dropped.
            for _ in range(120):
                g = rng.choice(insts)
                rows.append(row(2, im, g["obj_id"], rng.random(), *jittered(rng, g, 5, 15)))
    # An estimate of an image that is no target (no image of the dataset).
    g = gt[str(chosen[0])][0]
    rows.append(row(2, max(images) + 1000, g["obj_id"], 0.99, g["cam_R_m2c"], g["cam_t_m2c"]))
    return rows


def ties(rng, gt, info, images):
    rows = []
    for im in sorted(rng.sample(images, 30)):
        for gt_id, g in enumerate(gt[str(im)]):
            if info[str(im)][gt_id]["visib_fract"] < 0.1:
                continue
            good = row(2, im, g["obj_id"], 1.0, *jittered(rng, g, 1, 2))
            bad = row(2, im, g["obj_id"], 1.0, *jittered(rng, g, 40, 100))
            pick = rng.random()
            rows += [good, bad] if pick < 0.4 else [bad, good] if pick < 0.8 else [bad]
    return rows


def scale(rng, gt, images, base):
    with open(base) as f:
        lines = [line.rstrip("\n") for line in f][1:]
    per_image = {}
    for line in lines:
        per_image.setdefault(int(line.split(",")[1]), []).append(line)
    rows = []
    for im in images:
        have = per_image.get(im, [])
        rows += have
        # Every estimate of an image gives the image's time.
        time = float(have[0].split(",")[6]) if have else 2.0
        insts = gt[str(im)]
        for _ in range(max(0, 100 - len(have))):
            g = rng.choice(insts)
            near = rng.random() < 0.3
            r, t = jittered(rng, g, 3 if near else 25, 5 if near else 60)
            rows.append(row(2, im, g["obj_id"], rng.random() * (1.0 if near else 0.8), r, t, time))
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("kind", choices=["rules", "ties", "scale"])
    p.add_argument("dataset")
    p.add_argument("out")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--base", help="the results file that scale extends (MegaPose's)")
    a = p.parse_args()
    rng = random.Random(a.seed)
    gt, info, images = load(a.dataset)
    if a.kind == "rules":
        rows = rules(rng, gt, info, images)
    elif a.kind == "ties":
        rows = ties(rng, gt, info, images)
    else:
        if not a.base:
            p.error("scale needs --base FILE")
        rows = scale(rng, gt, images, a.base)
    with open(a.out, "w") as f:
        f.write("scene_id,im_id,obj_id,score,R,t,time\n")
        f.write("\n".join(rows) + "\n")
    print(f"{a.out}: {len(rows)} estimates")


if __name__ == "__main__":
    main()
