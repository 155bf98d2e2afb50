"""posebench6d.pose_error against a numpy transcription of the BOP toolkit's formulas, and
against the official toolkit's errors and posebench's own (Rust) run on ../shared."""

import json

import numpy as np
import posebench6d
import pytest
from conftest import MEGAPOSE, official_errors, read_results, scene_gt
from posebench6d import pose_error
from scipy.spatial import cKDTree

# The BOP toolkit's formulas, transcribed with numpy (bop_toolkit_lib/pose_error.py).


def transform(R, t, pts):
    return (R @ pts.T + t.reshape(3, 1)).T


def project(K, R, t, pts):
    p = K @ transform(R, t, pts).T
    return (p[:2] / p[2]).T


def np_add(R_e, t_e, R_g, t_g, pts):
    return np.linalg.norm(transform(R_e, t_e, pts) - transform(R_g, t_g, pts), axis=1).mean()


def np_adi(R_e, t_e, R_g, t_g, pts):
    dists, _ = cKDTree(transform(R_e, t_e, pts)).query(transform(R_g, t_g, pts), k=1)
    return dists.mean()


def np_mssd(R_e, t_e, R_g, t_g, pts, syms):
    est = transform(R_e, t_e, pts)
    return min(
        np.linalg.norm(est - transform(R_g @ s["R"], R_g @ s["t"].reshape(3) + t_g, pts), axis=1).max() for s in syms
    )


def np_mspd(R_e, t_e, R_g, t_g, K, pts, syms):
    est = project(K, R_e, t_e, pts)
    return min(
        np.linalg.norm(est - project(K, R_g @ s["R"], R_g @ s["t"].reshape(3) + t_g, pts), axis=1).max() for s in syms
    )


def np_proj(R_e, t_e, R_g, t_g, K, pts):
    return np.linalg.norm(project(K, R_e, t_e, pts) - project(K, R_g, t_g, pts), axis=1).mean()


def np_re(R_e, R_g):
    cos = np.clip(0.5 * (np.trace(R_e @ np.linalg.inv(R_g)) - 1.0), -1.0, 1.0)
    return np.rad2deg(np.arccos(cos))


def np_te(t_e, t_g):
    return np.linalg.norm(t_g.reshape(3) - t_e.reshape(3))


def small_rotation(rng, deg=5.0):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    a = np.deg2rad(deg) * rng.random()
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


K = np.array([[572.4114, 0.0, 325.2611], [0.0, 573.57043, 242.04899], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def model(shared):
    return posebench6d.model_points(shared / "lmo/models_eval/obj_000001.ply")


@pytest.fixture(scope="module")
def poses():
    rng = np.random.default_rng(7)
    out = []
    for _ in range(20):
        R_g = random_rotation(rng)
        t_g = np.array([rng.uniform(-100, 100), rng.uniform(-100, 100), rng.uniform(600, 1200)])
        # A third far off, a sixth exact, the rest a few degrees off.
        u = rng.random()
        R_e = random_rotation(rng) if u < 0.33 else R_g if u < 0.5 else R_g @ small_rotation(rng)
        t_e = t_g + rng.normal(scale=20.0, size=3)
        out.append((R_e, t_e, R_g, t_g))
    return out


def syms_of(angle_steps):
    out = []
    for k in range(angle_steps):
        a = 2 * np.pi * k / angle_steps
        R = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
        out.append({"R": R, "t": np.array([[0.0], [0.0], [3.0 * k]])})
    return out


def close(a, b):
    assert np.allclose(a, b, rtol=1e-10, atol=1e-9), (a, b)


def test_every_function_equals_the_numpy_transcription(model, poses):
    syms = syms_of(4)
    for R_e, t_e, R_g, t_g in poses:
        close(pose_error.add(R_e, t_e, R_g, t_g, model), np_add(R_e, t_e, R_g, t_g, model))
        close(pose_error.adi(R_e, t_e, R_g, t_g, model), np_adi(R_e, t_e, R_g, t_g, model))
        close(pose_error.mssd(R_e, t_e, R_g, t_g, model, syms), np_mssd(R_e, t_e, R_g, t_g, model, syms))
        close(pose_error.mspd(R_e, t_e, R_g, t_g, K, model, syms), np_mspd(R_e, t_e, R_g, t_g, K, model, syms))
        close(pose_error.proj(R_e, t_e, R_g, t_g, K, model), np_proj(R_e, t_e, R_g, t_g, K, model))
        close(pose_error.re(R_e, R_g), np_re(R_e, R_g))
        close(pose_error.te(t_e, t_g), np_te(t_e, t_g))
        # The toolkit's (3, 1) translations.
        close(pose_error.add(R_e, t_e.reshape(3, 1), R_g, t_g.reshape(3, 1), model), np_add(R_e, t_e, R_g, t_g, model))


def test_a_batch_gives_each_poses_error(model, poses):
    R_e, t_e, R_g, t_g = (np.array(x) for x in zip(*poses, strict=False))
    syms = syms_of(2)
    for name, f, args in [
        ("add", np_add, (model,)),
        ("adi", np_adi, (model,)),
        ("mssd", np_mssd, (model, syms)),
        ("proj", np_proj, (K, model)),
        ("mspd", np_mspd, (K, model, syms)),
    ]:
        batch = getattr(pose_error, name)(R_e, t_e, R_g, t_g, *args)
        assert batch.shape == (len(poses),), name
        close(batch, [f(R_e[i], t_e[i], R_g[i], t_g[i], *args) for i in range(len(poses))])
    close(pose_error.re(R_e, R_g), [np_re(a, b) for a, b in zip(R_e, R_g, strict=False)])
    close(pose_error.te(t_e, t_g), [np_te(a, b) for a, b in zip(t_e, t_g, strict=False)])
    # One ground truth against a batch of estimates.
    close(pose_error.add(R_e, t_e, R_g[0], t_g[0], model), [np_add(R_e[i], t_e[i], R_g[0], t_g[0], model) for i in range(len(poses))])


def test_bad_input_raises_a_one_line_error(model):
    R, t = np.eye(3), np.array([0.0, 0.0, 500.0])
    with pytest.raises(posebench6d.PosebenchError, match="NaN or infinite"):
        pose_error.add(R, [np.nan, 0.0, 0.0], R, t, model)
    with pytest.raises(posebench6d.PosebenchError, match=r"pts must be \(N, 3\)"):
        pose_error.add(R, t, R, t, model[:, :2])
    with pytest.raises(posebench6d.PosebenchError, match="2 estimated poses but 3 ground-truth poses"):
        pose_error.add(np.stack([R] * 2), np.stack([t] * 2), np.stack([R] * 3), np.stack([t] * 3), model)
    with pytest.raises(posebench6d.PosebenchError, match=r"R_est must be \(3, 3\)"):
        pose_error.adi(np.eye(4), t, R, t, model)
    with pytest.raises(posebench6d.PosebenchError, match="cannot read"):
        posebench6d.model_points("no-such-model.ply")


def test_on_the_megapose_pairs_the_errors_equal_the_official_ones_and_posebenchs_run(shared):
    """Every MegaPose pair of LM-O, one batch per object: the toolkit's add, adi, mssd and mspd
    equal these functions' values, and so do posebench's own (the Rust library's) through
    posebench6d.evaluate."""
    scene_id, im_id, obj_id, score, R, t = read_results(shared / MEGAPOSE)
    row = {(int(im_id[i]), int(obj_id[i]), float(score[i])): i for i in range(len(score))}
    gts = scene_gt(shared)
    info = json.loads((shared / "lmo/models_eval/models_info.json").read_text())
    pairs = posebench6d.evaluate(shared / "lmo", shared / MEGAPOSE)["pair_errors"]
    ours = {
        (int(pairs["im_id"][i]), int(pairs["obj_id"][i]), float(pairs["est_score"][i]), int(pairs["gt_id"][i])): i
        for i in range(len(pairs["im_id"]))
    }
    compared = 0
    for kind, column in [("add", "add_mm"), ("adi", "adds_mm"), ("mssd", "mssd_mm"), ("mspd", "mspd_px")]:
        official = {k: v for k, v in official_errors(shared, kind).items() if np.isfinite(v)}
        for obj in sorted({k[1] for k in official}):
            keys = [k for k in official if k[1] == obj]
            est = [row[k[:3]] for k in keys]
            R_g = np.array([gts[k[0]][k[3]][1] for k in keys])
            t_g = np.array([gts[k[0]][k[3]][2] for k in keys])
            pts = posebench6d.model_points(shared / f"lmo/models_eval/obj_{obj:06d}.ply")
            args = {
                "add": (pts,),
                "adi": (pts,),
                "mssd": (pts, toolkit_syms(info[str(obj)])),
                "mspd": (K_of(shared, keys[0][0]), pts, toolkit_syms(info[str(obj)])),
            }[kind]
            mine = getattr(pose_error, kind)(R[est], t[est], R_g, t_g, *args)
            for key, value in zip(keys, mine, strict=False):
                assert value == pytest.approx(official[key], rel=1e-9), (kind, key)
                assert pairs[column][ours[key]] == value, (kind, key)
            compared += len(keys)
    assert compared > 2000


def K_of(shared, im):
    cams = json.loads((shared / "lmo/test/000002/scene_camera.json").read_text())
    return np.array(cams[str(im)]["cam_K"]).reshape(3, 3)


def toolkit_syms(info):
    """The toolkit's symmetry transformations of a models_info entry (discrete ones only here)."""
    syms = [{"R": np.eye(3), "t": np.zeros((3, 1))}]
    for m in info.get("symmetries_discrete", []):
        m = np.array(m).reshape(4, 4)
        syms.append({"R": m[:3, :3], "t": m[:3, 3].reshape(3, 1)})
    if info.get("symmetries_continuous"):
        pytest.skip("continuous symmetries are not transcribed here")
    return syms


def test_the_docstring_examples_run():
    import doctest

    failures, tried = doctest.testmod(pose_error)
    assert tried >= 2 and failures == 0
