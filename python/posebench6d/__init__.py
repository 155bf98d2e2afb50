"""posebench6d: posebench for Python, the BOP toolkit's pose errors and scores, to the digit,
and fast (the distribution and import name ``posebench6d``: ``posebench`` on PyPI is another
project).

- :mod:`posebench6d.pose_error`: ``add``, ``adi``, ``mssd``, ``mspd``, ``proj``, ``re``, ``te`` with
  the arguments and units of ``bop_toolkit_lib.pose_error``, vectorised over batches of poses.
- :func:`evaluate`: a BOP results file scored on a dataset, as ``posebench run-eval`` scores it.
- :class:`Scorer`: built once per dataset, it scores batches of poses given as arrays (a
  validation step of a training loop), without files.

Errors (a missing file, a malformed one, a bad setting, a NaN pose) raise
:class:`PosebenchError` with the one-line message of posebench's command line.
"""

from __future__ import annotations

import json

from posebench6d import pose_error
from posebench6d._posebench import PosebenchError, model_points
from posebench6d._posebench import Scorer as _Scorer
from posebench6d._posebench import evaluate as _evaluate

__all__ = ["PosebenchError", "Scorer", "evaluate", "model_points", "pose_error"]


def _result(summary, pairs, targets):
    result = json.loads(summary)
    result["pair_errors"] = pairs
    result["target_values"] = targets
    return result


def evaluate(
    dataset, results, protocol="bop", *, targets=None, misses=None, scenes=None, task="localization"
):
    """Scores the BOP results file ``results`` on the dataset folder ``dataset``.

    Returns the content of the run's ``summary.json`` (the protocol and its rules, the
    dataset, every recall and average recall: ``result["bop19"]["ar_mssd"]``, ...) as a
    dict, with two more keys of numpy arrays: ``pair_errors`` (one entry per evaluated
    estimate and ground truth: ``scene_id``, ``im_id``, ``obj_id``, ``gt_id``, ``est_score``,
    ``visib_fract`` and the errors ``add_mm``, ``adds_mm``, ``ad_mm``, ``mssd_mm``,
    ``mspd_px``, ``re_deg``, ``te_mm``, ``proj_px``, and ``vsd`` (P, 10) with depth) and
    ``target_values`` (one entry per target: its ids, ``visib_fract`` and its value under
    each criterion, as in ``targets.csv``).

    ``protocol`` is ``bop``, ``densefusion``, ``pvn3d`` or ``pvnet``; ``targets``
    (``bop19``, ``classic``, ``all`` or a targets file) and ``misses`` (``count``,
    ``left-out``, ``identity``) default to the protocol's; ``scenes`` keeps only those.

    ``task="detection"`` scores the BOP'24 6D detection task as ``run-eval --task detection``
    does: ``result["detection"]["bop24_mAP"]`` and the other keys of the toolkit's
    ``scores_bop24.json``, with per-object average precisions and per-threshold precision and
    recall under ``result["detection"]["errors"]``; ``pair_errors`` holds every evaluated
    estimate and ground truth of its object (``scene_id``, ``im_id``, ``obj_id``, ``gt_id``,
    ``line``, ``est_score``, ``visib_fract``, ``mssd_mm``, ``mspd_px``, ``re_deg``, ``te_mm``)
    and ``target_values`` is empty. The protocol must be ``bop``, without ``misses``.
    """
    return _result(
        *_evaluate(str(dataset), str(results), protocol, targets, misses, scenes, task)
    )


class Scorer:
    """Scores batches of estimates on one dataset, without files.

    Built once (the dataset's targets, its models and their nearest-point indexes), then
    :meth:`score` takes arrays and returns what :func:`evaluate` returns.
    """

    def __init__(self, dataset, protocol="bop", *, targets=None, misses=None):
        self._scorer = _Scorer(str(dataset), protocol, targets, misses)

    @property
    def target_count(self):
        """The number of targets scored."""
        return self._scorer.target_count

    def score(self, scene_id, im_id, obj_id, score, R, t):
        """Scores B estimates: ids and scores of length B, ``R`` (B, 3, 3), ``t`` (B, 3) in mm."""
        import numpy as np

        as_ids = lambda v: np.ascontiguousarray(v, dtype=np.int64).reshape(-1)  # noqa: E731
        R = np.ascontiguousarray(R, dtype=np.float64)
        t = np.ascontiguousarray(np.asarray(t, dtype=np.float64).reshape(len(R), 3))
        score = np.ascontiguousarray(score, dtype=np.float64).reshape(-1)
        return _result(*self._scorer.score(as_ids(scene_id), as_ids(im_id), as_ids(obj_id), score, R, t))
