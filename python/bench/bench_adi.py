"""posebench6d.pose_error.adi against the BOP toolkit's way (numpy and scipy's cKDTree, one pose
at a time, as bop_toolkit_lib.pose_error.adi computes it) on 1000 poses of an LM-O model, in
one run: the medians of a few repeats and their ratio.

    .venv/bin/python python/bench/bench_adi.py [--model ../shared/lmo/models_eval/obj_000008.ply]
"""

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
from posebench6d import model_points, pose_error
from scipy.spatial import cKDTree


def toolkit_adi(R_e, t_e, R_g, t_g, pts):
    """bop_toolkit_lib.pose_error.adi, transcribed."""
    pts_est = (R_e @ pts.T + t_e.reshape(3, 1)).T
    pts_gt = (R_g @ pts.T + t_g.reshape(3, 1)).T
    nn_dists, _ = cKDTree(pts_est).query(pts_gt, k=1)
    return nn_dists.mean()


def poses(n, rng):
    """n ground-truth poses at LM-O distances and estimates a few degrees and mm off."""
    out = []
    for _ in range(n):
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        R_g = q * np.sign(np.diag(r))
        if np.linalg.det(R_g) < 0:
            R_g = -R_g
        w = rng.normal(scale=0.05, size=3)
        k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        u, _, vt = np.linalg.svd(R_g @ (np.eye(3) + k))
        R_e = u @ vt
        t_g = np.array([0.0, 0.0, 900.0]) + rng.normal(scale=80.0, size=3)
        out.append((R_e, t_g + rng.normal(scale=10.0, size=3), R_g, t_g))
    return [np.array(x) for x in zip(*out, strict=False)]


def median_seconds(f, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        f()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main():
    root = Path(__file__).resolve().parents[2]
    parser = argparse.ArgumentParser()
    parser.add_argument("--model", type=Path, default=root.parent / "shared/lmo/models_eval/obj_000008.ply")
    parser.add_argument("--poses", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    pts = model_points(args.model)
    R_e, t_e, R_g, t_g = poses(args.poses, np.random.default_rng(0))
    ours = pose_error.adi(R_e, t_e, R_g, t_g, pts)
    theirs = np.array([toolkit_adi(R_e[i], t_e[i], R_g[i], t_g[i], pts) for i in range(args.poses)])
    assert np.allclose(ours, theirs, rtol=1e-9), "the two disagree"
    t_ours = median_seconds(lambda: pose_error.adi(R_e, t_e, R_g, t_g, pts), args.repeats)
    t_theirs = median_seconds(
        lambda: [toolkit_adi(R_e[i], t_e[i], R_g[i], t_g[i], pts) for i in range(args.poses)], args.repeats
    )
    print(f"model {args.model.name}: {len(pts)} points, {args.poses} poses, median of {args.repeats}")
    print(f"numpy + scipy cKDTree (the toolkit's adi, one pose at a time): {t_theirs:.3f} s")
    print(f"posebench6d.pose_error.adi (one batch, every core): {t_ours:.3f} s")
    print(f"ratio: {t_theirs / t_ours:.1f}x")


if __name__ == "__main__":
    main()
