import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from posebench6d import pose_error as pose_error

PathLike = str | os.PathLike[str]

class PosebenchError(Exception): ...

def model_points(path: PathLike) -> npt.NDArray[np.float64]: ...
def evaluate(
    dataset: PathLike,
    results: PathLike,
    protocol: str = "bop",
    *,
    targets: str | None = None,
    misses: str | None = None,
    scenes: Sequence[int] | None = None,
    task: str = "localization",
) -> dict[str, Any]: ...

class Scorer:
    def __init__(
        self,
        dataset: PathLike,
        protocol: str = "bop",
        *,
        targets: str | None = None,
        misses: str | None = None,
    ) -> None: ...
    @property
    def target_count(self) -> int: ...
    def score(
        self,
        scene_id: npt.ArrayLike,
        im_id: npt.ArrayLike,
        obj_id: npt.ArrayLike,
        score: npt.ArrayLike,
        R: npt.ArrayLike,
        t: npt.ArrayLike,
    ) -> dict[str, Any]: ...
