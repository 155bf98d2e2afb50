from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

Error = float | npt.NDArray[np.float64]
Symmetries = Sequence[Mapping[str, npt.ArrayLike]]

def add(R_est: npt.ArrayLike, t_est: npt.ArrayLike, R_gt: npt.ArrayLike, t_gt: npt.ArrayLike, pts: npt.ArrayLike) -> Error: ...
def adi(R_est: npt.ArrayLike, t_est: npt.ArrayLike, R_gt: npt.ArrayLike, t_gt: npt.ArrayLike, pts: npt.ArrayLike) -> Error: ...
def mssd(
    R_est: npt.ArrayLike, t_est: npt.ArrayLike, R_gt: npt.ArrayLike, t_gt: npt.ArrayLike, pts: npt.ArrayLike, syms: Symmetries
) -> Error: ...
def mspd(
    R_est: npt.ArrayLike,
    t_est: npt.ArrayLike,
    R_gt: npt.ArrayLike,
    t_gt: npt.ArrayLike,
    K: npt.ArrayLike,
    pts: npt.ArrayLike,
    syms: Symmetries,
) -> Error: ...
def proj(
    R_est: npt.ArrayLike, t_est: npt.ArrayLike, R_gt: npt.ArrayLike, t_gt: npt.ArrayLike, K: npt.ArrayLike, pts: npt.ArrayLike
) -> Error: ...
def re(R_est: npt.ArrayLike, R_gt: npt.ArrayLike) -> Error: ...
def te(t_est: npt.ArrayLike, t_gt: npt.ArrayLike) -> Error: ...
