"""Independent transcriptions of the reference evaluation loops.

Each of `densefusion`, `pvn3d` and `pvnet` is written here from its
reference's rules (docs/protocols.md), not from posebench's code, with
numpy and scipy: the ADD(-S) success count and denominator of every object.
The tests run it on posebench's run directories and require the same counts.

    python scripts/reference_protocols.py --protocol densefusion \
        --dataset DIR --estimates poses.csv --run RUN_DIR

`--run` gives the run's `summary.json` (its target set and seed are scored
here too) and `vertex_draws.csv` (the vertices posebench drew, read as they
are: the draw itself is posebench's, seeded). Prints JSON: per object id,
`{"successes": n, "counted": n, "lost": n}`.
"""

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial import cKDTree

# PVNet's diameters, cm (clean-pvnet lib/utils/linemod/linemod_config.py),
# by LINEMOD object id. Transcribed again here, not read from posebench.
PVNET_DIAMETERS_CM = {
    1: 9.74298, 2: 28.6908, 3: 17.1185, 4: 17.1593, 5: 19.3416,
    6: 15.2633, 7: 12.5961, 8: 25.9425, 9: 10.7131, 10: 17.6364,
    11: 16.4857, 12: 14.8204, 13: 30.3153, 14: 28.5155, 15: 20.8394,
}
# eval_linemod.py: sym_list = [7, 8] (indices of eggbox, glue in objlist);
# PVN3D: lm_sym_cls_ids = [10, 11]; PVNet: cls_type in ['eggbox', 'glue'].
SYMMETRIC = {10, 11}


def ply_vertices(path):
    """The vertices of an ASCII PLY, as DenseFusion's ply_vtx reads them."""
    with open(path) as f:
        lines = iter(f)
        assert next(lines).strip() == "ply", path
        count = None
        for line in lines:
            words = line.split()
            if words[:2] == ["element", "vertex"]:
                count = int(words[2])
            if line.strip() == "end_header":
                break
        return np.array(
            [[float(x) for x in next(lines).split()[:3]] for _ in range(count)]
        )


class Dataset:
    """Ground truth, models and diameters of a BOP or Linemod_preprocessed folder."""

    def __init__(self, root, target_set):
        self.root = Path(root)
        if (self.root / "models" / "models_info.json").is_file():
            self._read_bop(target_set)
        else:
            self._read_linemod_preprocessed(target_set)

    def _read_bop(self, target_set):
        info = json.loads((self.root / "models" / "models_info.json").read_text())
        self.diameters = {int(k): v["diameter"] for k, v in info.items()}
        self.model_paths = {
            i: self.root / "models" / f"obj_{i:06d}.ply" for i in self.diameters
        }
        self.gt, self.cameras = {}, {}
        for scene_dir in sorted((self.root / "test").iterdir()):
            scene = int(scene_dir.name)
            for im, camera in json.loads((scene_dir / "scene_camera.json").read_text()).items():
                self.cameras[(scene, int(im))] = np.array(camera["cam_K"]).reshape(3, 3)
            for im, records in json.loads((scene_dir / "scene_gt.json").read_text()).items():
                self.gt[(scene, int(im))] = [
                    (r["obj_id"], pose(r["cam_R_m2c"], r["cam_t_m2c"])) for r in records
                ]
        if target_set == "bop19":
            records = json.loads((self.root / "test_targets_bop19.json").read_text())
            self.targets = [
                ((t["scene_id"], t["im_id"]), t["obj_id"]) for t in records
            ]
        elif target_set == "all":
            self.targets = [
                (image, obj)
                for image, records in self.gt.items()
                for obj in sorted({o for o, _ in records})
                if obj in self.diameters
            ]
        else:
            sys.exit(f"target set {target_set} is not transcribed for the BOP layout")

    def _read_linemod_preprocessed(self, target_set):
        if target_set != "classic":
            sys.exit(f"Linemod_preprocessed holds the classic split, not {target_set}")
        info = yaml.safe_load((self.root / "models" / "models_info.yml").read_text())
        self.diameters = {int(k): v["diameter"] for k, v in info.items()}
        self.model_paths = {
            i: self.root / "models" / f"obj_{i:02d}.ply" for i in self.diameters
        }
        self.gt, self.cameras, self.targets = {}, {}, []
        for obj in sorted(self.diameters):
            folder = self.root / "data" / f"{obj:02d}"
            if not folder.is_dir():
                continue
            gt = yaml.safe_load((folder / "gt.yml").read_text())
            info = yaml.safe_load((folder / "info.yml").read_text())
            for line in (folder / "test.txt").read_text().split():
                frame = int(line)
                # The pose whose obj_id is the folder's object (DenseFusion's
                # rule for folder 02, the only folder with several poses).
                self.gt[(obj, frame)] = [
                    (r["obj_id"], pose(r["cam_R_m2c"], r["cam_t_m2c"]))
                    for r in gt[frame]
                ]
                self.cameras[(obj, frame)] = np.array(info[frame]["cam_K"]).reshape(3, 3)
                self.targets.append(((obj, frame), obj))

    def ground_truth(self, image, obj):
        poses = [p for o, p in self.gt[image] if o == obj]
        assert len(poses) == 1, f"{image} object {obj}: one instance expected"
        return poses[0]


def pose(rotation, translation):
    return np.array(rotation, dtype=float).reshape(3, 3), np.array(translation, dtype=float)


def best_estimates(path):
    """The highest-scoring estimate of each (scene, image, object); the first on ties."""
    best = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            key = (int(row["scene_id"]), int(row["im_id"]), int(row["obj_id"]))
            score = float(row["score"])
            if key not in best or score > best[key][0]:
                rotation = [float(x) for x in row["R"].split()]
                translation = [float(x) for x in row["t"].split()]
                best[key] = (score, pose(rotation, translation))
    return {k: v[1] for k, v in best.items()}


def read_draws(run):
    draws = {}
    with open(Path(run) / "vertex_draws.csv", newline="") as f:
        for row in csv.DictReader(f):
            image = (int(row["scene_id"]), int(row["im_id"])) if row["im_id"] else None
            draws[(image, int(row["obj_id"]))] = np.array(
                [int(v) for v in row["vertices"].split()]
            )
    return draws


def transform(points, p):
    rotation, translation = p
    return points @ rotation.T + translation


def add(points, est, gt):
    return np.mean(np.linalg.norm(transform(points, est) - transform(points, gt), axis=1))


def adds_est_to_gt(points, est, gt):
    """DenseFusion: for each estimated point, the nearest ground-truth point."""
    pred, target = transform(points, est), transform(points, gt)
    distances, _ = cKDTree(target).query(pred)
    return np.mean(distances)


def adds_gt_to_est(points, est, gt):
    """PVN3D and PVNet: for each ground-truth point, the nearest estimated point."""
    pred, target = transform(points, est), transform(points, gt)
    distances, _ = cKDTree(pred).query(target)
    return np.mean(distances)


def projection_error(points, k, est, gt):
    """PVNet's projection_2d: the mean pixel distance of the projected points."""
    def project(p):
        xyz = transform(points, p) @ k.T
        return xyz[:, :2] / xyz[:, 2:]
    return np.mean(np.linalg.norm(project(est) - project(gt), axis=1))


def cm_degree_5(est, gt):
    """PVNet's cm_degree_5_metric: translation below 5 cm and rotation below 5 degrees."""
    translation_cm = np.linalg.norm(est[1] - gt[1]) / 10.0
    trace = min(np.trace(est[0] @ gt[0].T), 3.0)
    with np.errstate(invalid="ignore"):
        angle = np.rad2deg(np.arccos((trace - 1.0) / 2.0))
    return bool(translation_cm < 5 and angle < 5)


def score(protocol, dataset, estimates, draws):
    counts = {}
    models = {}
    for image, obj in dataset.targets:
        c = counts.setdefault(obj, {"successes": 0, "counted": 0, "lost": 0})
        if protocol == "pvnet":
            c.setdefault("proj_successes", 0)
            c.setdefault("rete_successes", 0)
        if obj not in models:
            models[obj] = ply_vertices(dataset.model_paths[obj])
        vertices = models[obj]
        gt = dataset.ground_truth(image, obj)
        est = estimates.get((image[0], image[1], obj))
        if protocol == "densefusion":
            # eval_linemod.py: a lost detection is skipped (`continue`)
            # before num_count is incremented.
            if est is None:
                c["lost"] += 1
                continue
            points = vertices[draws[((image[0], image[1]), obj)]]
            distance = (adds_est_to_gt if obj in SYMMETRIC else add)(points, est, gt)
            threshold = 0.1 * dataset.diameters[obj]
        elif protocol == "pvn3d":
            # cal_frame_poses_lm: no mask pixels gives np.identity(4)[:3, :].
            if est is None:
                c["lost"] += 1
                est = (np.eye(3), np.zeros(3))
            points = vertices[draws[(None, obj)]]
            distance = (adds_gt_to_est if obj in SYMMETRIC else add)(points, est, gt)
            threshold = 0.1 * dataset.diameters[obj]
        elif protocol == "pvnet":
            # PVNet estimates every frame; a missing one is wrong here.
            if est is None:
                c["lost"] += 1
                c["counted"] += 1
                continue
            distance = (adds_gt_to_est if obj in SYMMETRIC else add)(vertices, est, gt)
            threshold = 0.1 * 10.0 * PVNET_DIAMETERS_CM[obj]
            k = dataset.cameras[image]
            c["proj_successes"] += int(projection_error(vertices, k, est, gt) < 5)
            c["rete_successes"] += int(cm_degree_5(est, gt))
        else:
            sys.exit(f"unknown protocol {protocol}")
        c["counted"] += 1
        c["successes"] += int(distance < threshold)
    return counts


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--protocol", required=True, choices=["densefusion", "pvn3d", "pvnet"])
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--estimates", required=True, help="a BOP results CSV")
    parser.add_argument("--run", required=True, help="posebench's run directory")
    args = parser.parse_args()
    summary = json.loads((Path(args.run) / "summary.json").read_text())
    target_set = summary["protocol_settings"]["targets"]
    dataset = Dataset(args.dataset, target_set)
    draws = read_draws(args.run) if args.protocol != "pvnet" else {}
    counts = score(args.protocol, dataset, best_estimates(args.estimates), draws)
    json.dump({str(k): v for k, v in sorted(counts.items())}, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
