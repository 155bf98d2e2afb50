"""The BOP toolkit's pose errors (``bop_toolkit_lib.pose_error``), computed by posebench.

Each function takes the arguments of the toolkit's function of the same name, in the same
units (rotations 3 x 3, translations in mm as (3,) or (3, 1), model points (N, 3) in mm), and
gives the same value. Each is also vectorised: with rotations (B, 3, 3) and translations
(B, 3) or (B, 3, 1) it returns an array of B errors, computed in parallel with the GIL
released. Bad input raises :class:`posebench6d.PosebenchError` with a one-line message.

>>> import numpy as np
>>> from posebench6d import pose_error
>>> pts = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
>>> R, t = np.eye(3), np.array([0.0, 0.0, 500.0])
>>> pose_error.add(R, t + [3.0, 4.0, 0.0], R, t, pts)
5.0
>>> pose_error.te(np.zeros((4, 3)), np.ones((4, 3))).round(3).tolist()
[1.732, 1.732, 1.732, 1.732]
"""

from __future__ import annotations

import numpy as np

from posebench6d import _posebench

__all__ = ["add", "adi", "mssd", "mspd", "proj", "re", "te"]


def _batch(R, t, name):
    """Rotations (B, 3, 3) and translations (B, 3) as contiguous float64, and whether one pose was given."""
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    single = R.ndim == 2
    if single:
        R = R[None]
        t = t.reshape(1, -1)
    elif t.ndim == 3:
        t = t.reshape(t.shape[0], -1)
    if R.ndim != 3 or R.shape[1:] != (3, 3) or t.ndim != 2 or t.shape[1] != 3:
        raise _posebench.PosebenchError(
            f"R_{name} must be (3, 3) or (B, 3, 3) and t_{name} (3,), (3, 1), (B, 3) or (B, 3, 1); "
            f"they are {np.shape(R)} and {np.shape(t)}"
        )
    return np.ascontiguousarray(R), np.ascontiguousarray(t), single


def _syms(syms):
    """The toolkit's symmetries (a list of dicts with 'R' and 't') as arrays (S, 3, 3) and (S, 3)."""
    if syms is None or len(syms) == 0:
        return None, None
    R = np.ascontiguousarray([np.asarray(s["R"], dtype=np.float64).reshape(3, 3) for s in syms])
    t = np.ascontiguousarray([np.asarray(s["t"], dtype=np.float64).reshape(3) for s in syms])
    return R, t


def _errors(kind, R_est, t_est, R_gt, t_gt, pts=None, K=None, syms=None):
    R_e, t_e, single_e = _batch(R_est, t_est, "est")
    R_g, t_g, single_g = _batch(R_gt, t_gt, "gt")
    if single_g and not single_e:  # one ground truth against a batch of estimates
        R_g = np.ascontiguousarray(np.broadcast_to(R_g, R_e.shape))
        t_g = np.ascontiguousarray(np.broadcast_to(t_g, t_e.shape))
    if pts is not None:
        pts = np.ascontiguousarray(pts, dtype=np.float64)
        if pts.ndim != 2:
            raise _posebench.PosebenchError(f"pts must be (N, 3); it is {pts.shape}")
    if K is not None:
        K = np.ascontiguousarray(K, dtype=np.float64)
    syms_r, syms_t = _syms(syms)
    values = _posebench.pose_errors(kind, R_e, t_e, R_g, t_g, pts, K, syms_r, syms_t)
    return float(values[0]) if single_e and single_g else values


def add(R_est, t_est, R_gt, t_gt, pts):
    """ADD: the mean distance between the model points under the two poses (mm)."""
    return _errors("add", R_est, t_est, R_gt, t_gt, pts)


def adi(R_est, t_est, R_gt, t_gt, pts):
    """ADD-S (ADI): the mean distance from each ground-truth point to the nearest estimated point (mm)."""
    return _errors("adi", R_est, t_est, R_gt, t_gt, pts)


def mssd(R_est, t_est, R_gt, t_gt, pts, syms):
    """MSSD: the maximum point distance, minimised over the symmetries ``syms`` (mm)."""
    return _errors("mssd", R_est, t_est, R_gt, t_gt, pts, syms=syms)


def mspd(R_est, t_est, R_gt, t_gt, K, pts, syms):
    """MSPD: the maximum distance of the projected points, minimised over the symmetries (px)."""
    return _errors("mspd", R_est, t_est, R_gt, t_gt, pts, K=K, syms=syms)


def proj(R_est, t_est, R_gt, t_gt, K, pts):
    """The 2D projection error: the mean distance of the projected points (px)."""
    return _errors("proj", R_est, t_est, R_gt, t_gt, pts, K=K)


def re(R_est, R_gt):
    """The rotation error (degrees)."""
    R_e = np.asarray(R_est, dtype=np.float64)
    R_g = np.asarray(R_gt, dtype=np.float64)
    return _errors("re", R_e, np.zeros(R_e.shape[:-1]), R_g, np.zeros(R_g.shape[:-1]))


def _identities(t):
    """Identity rotations for the translations ``t``: one for (3,) or (3, 1), else one each."""
    t = np.asarray(t, dtype=np.float64)
    if t.shape in ((3,), (3, 1)):
        return np.eye(3)
    return np.broadcast_to(np.eye(3), (t.shape[0], 3, 3))


def te(t_est, t_gt):
    """The translation error: the distance between the translations (mm)."""
    return _errors("te", _identities(t_est), t_est, _identities(t_gt), t_gt)
