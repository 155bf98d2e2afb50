"""Training data: the `.npz` of `posebench prepare-data samples`.

Arrays read (see `src/prepare/samples.rs`): `points` [M,P,3] (m),
`colors` [M,P,3], `crop_choose` [M,P], `rgb` [M,3,S,S] (bytes),
`directions` [M,P,K+1,3], `obj_index` [M], `scene_id`, `im_id` [M],
`keypoint_obj_ids` [objects].

The paper's spatial sampling: each instance holds a pool of P points, and
every iteration the network sees a fresh random subset of N of them (so its
input, the global feature included, differs every time). Without it, each
instance keeps one fixed subset of N, drawn once from the seed.
"""

import lzma
import math
import zipfile
import zlib
from dataclasses import dataclass

import numpy as np
import torch

REQUIRED = ("points", "colors", "crop_choose", "rgb", "directions", "obj_index", "scene_id", "im_id", "keypoint_obj_ids")


class SamplesError(Exception):
    """A samples file that cannot be used, with the file named."""


@dataclass
class Samples:
    """Instances of a samples file, as tensors."""

    points: torch.Tensor  # [M, P, 3] f32
    colors: torch.Tensor  # [M, P, 3] f32
    choose: torch.Tensor  # [M, P] i64
    rgb: torch.Tensor  # [M, 3, S, S] u8
    directions: torch.Tensor  # [M, P, K+1, 3] f32
    obj_index: torch.Tensor  # [M] i64
    image: np.ndarray  # [M, 2] (scene_id, im_id)
    keypoint_obj_ids: list
    path: str

    @property
    def count(self) -> int:
        return self.points.shape[0]

    @property
    def pool(self) -> int:
        return self.points.shape[1]

    @property
    def keypoints(self) -> int:
        return self.directions.shape[2]

    @property
    def crop_size(self) -> int:
        return self.rgb.shape[-1]

    def subset(self, rows: np.ndarray) -> "Samples":
        index = torch.from_numpy(rows)
        return Samples(
            self.points[index],
            self.colors[index],
            self.choose[index],
            self.rgb[index],
            self.directions[index],
            self.obj_index[index],
            self.image[rows],
            self.keypoint_obj_ids,
            self.path,
        )


def _read_arrays(path: str, names=REQUIRED) -> dict:
    """The arrays `names` of an `.npz`, each checked before it is read: its `.npy`
    header must promise no more bytes than its member holds, so a header that
    claims a huge shape cannot make numpy allocate for it."""
    arrays = {}
    with zipfile.ZipFile(path) as archive:
        for info in archive.infolist():
            name = info.filename.removesuffix(".npy")
            if name not in names:
                continue
            with archive.open(info) as member:
                version = np.lib.format.read_magic(member)
                if version == (1, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_1_0(member)
                elif version == (2, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_2_0(member)
                else:
                    raise ValueError(f"array {name} has .npy version {version}")
                header = member.tell()
            if dtype.hasobject:
                raise ValueError(f"array {name} holds Python objects")
            size = math.prod(shape) * dtype.itemsize
            if size > info.file_size - header:
                raise ValueError(f"array {name} claims shape {shape} ({size} bytes) but holds {info.file_size - header}")
            with archive.open(info) as member:
                arrays[name] = np.lib.format.read_array(member, allow_pickle=False)
    return arrays


def _check(path: str, a: dict) -> None:
    """Checks the shapes, types and ranges of the arrays against each other."""

    def fail(message: str) -> None:
        raise SamplesError(f"{path}: {message}")

    def kind(name: str, kinds: str) -> None:
        if a[name].dtype.kind not in kinds:
            fail(f"{name} has type {a[name].dtype}")

    points = a["points"]
    if points.ndim != 3 or points.shape[2] != 3:
        fail(f"points have shape {points.shape}, expected [M, P, 3]")
    m, p, _ = points.shape
    if m == 0 or p == 0:
        fail("no instances" if m == 0 else "no points")
    expected = {
        "colors": (m, p, 3),
        "crop_choose": (m, p),
        "obj_index": (m,),
        "scene_id": (m,),
        "im_id": (m,),
    }
    for name, shape in expected.items():
        if a[name].shape != shape:
            fail(f"{name} has shape {a[name].shape}, expected {shape}")
    directions = a["directions"]
    if directions.ndim != 4 or directions.shape[:2] != (m, p) or directions.shape[3] != 3:
        fail(f"directions have shape {directions.shape}, points {points.shape}")
    rgb = a["rgb"]
    if rgb.ndim != 4 or rgb.shape[:2] != (m, 3) or rgb.shape[2] != rgb.shape[3] or rgb.shape[2] == 0:
        fail(f"rgb has shape {rgb.shape}, expected [{m}, 3, S, S]")
    if rgb.dtype != np.uint8:
        fail(f"rgb has type {rgb.dtype}, expected uint8")
    ids = a["keypoint_obj_ids"]
    if ids.ndim != 1 or ids.size == 0:
        fail(f"keypoint_obj_ids has shape {ids.shape}")
    for name in ("points", "colors", "directions"):
        kind(name, "fiu")
        if not np.isfinite(a[name]).all():
            fail(f"{name} has a NaN or infinite value")
    for name in ("crop_choose", "obj_index", "scene_id", "im_id", "keypoint_obj_ids"):
        kind(name, "iu")
    if a["obj_index"].min() < 0 or a["obj_index"].max() >= ids.size:
        fail(f"obj_index is outside the {ids.size} objects of keypoint_obj_ids")
    cells = rgb.shape[2] * rgb.shape[3]
    if a["crop_choose"].min() < 0 or a["crop_choose"].max() >= cells:
        fail(f"crop_choose is outside the {rgb.shape[2]} x {rgb.shape[3]} crop")


def _read_checked(path: str, names) -> dict:
    """The arrays `names` of a samples file, all present; raises SamplesError
    naming the file and fault."""
    try:
        data = _read_arrays(path, names)
    except (
        OSError,
        ValueError,
        EOFError,
        KeyError,
        zipfile.BadZipFile,
        zipfile.LargeZipFile,
        NotImplementedError,
        RuntimeError,
        zlib.error,
        lzma.LZMAError,
    ) as e:
        raise SamplesError(f"{path}: cannot read the samples file: {e}") from e
    missing = [name for name in names if name not in data]
    if missing:
        raise SamplesError(f"{path}: missing arrays {', '.join(missing)} (write it again with this posebench's `prepare-data samples`)")
    return data


def load(path: str) -> Samples:
    """Reads a samples file; raises SamplesError naming the file and fault."""
    data = _read_checked(path, REQUIRED)
    _check(path, data)
    image = np.stack([data["scene_id"], data["im_id"]], axis=1)
    return Samples(
        torch.from_numpy(data["points"].astype(np.float32)),
        torch.from_numpy(data["colors"].astype(np.float32)),
        torch.from_numpy(data["crop_choose"].astype(np.int64)),
        torch.from_numpy(data["rgb"].copy()),
        torch.from_numpy(data["directions"].astype(np.float32)),
        torch.from_numpy(data["obj_index"].astype(np.int64)),
        image,
        [int(i) for i in data["keypoint_obj_ids"]],
        path,
    )


def concat(a: Samples, b: Samples) -> Samples:
    """The instances of `a`, then those of `b` (same objects, keypoints, crop
    size and pool; the caller checks)."""
    return Samples(
        torch.cat([a.points, b.points]),
        torch.cat([a.colors, b.colors]),
        torch.cat([a.choose, b.choose]),
        torch.cat([a.rgb, b.rgb]),
        torch.cat([a.directions, b.directions]),
        torch.cat([a.obj_index, b.obj_index]),
        np.concatenate([a.image, b.image]),
        a.keypoint_obj_ids,
        a.path,
    )


def split_by_image(samples: Samples, fraction: float, seed: int) -> tuple:
    """Splits into (train, held-out) by whole images, so that no image gives
    instances to both; `fraction` of the images are held out."""
    images = np.unique(samples.image, axis=0)
    rng = np.random.default_rng(seed)
    held = max(1, int(round(fraction * len(images)))) if fraction > 0 else 0
    chosen = images[rng.permutation(len(images))[:held]]
    is_held = (samples.image[:, None, :] == chosen[None, :, :]).all(-1).any(-1)
    train = np.flatnonzero(~is_held)
    val = np.flatnonzero(is_held)
    if len(train) == 0:
        raise SamplesError(f"{samples.path}: no training instances left after holding out {held} images")
    return samples.subset(train), (samples.subset(val) if len(val) else None)


@dataclass
class Batch:
    """Network inputs and targets of one batch."""

    points: torch.Tensor
    colors: torch.Tensor
    choose: torch.Tensor
    rgb: torch.Tensor
    obj_index: torch.Tensor
    directions: torch.Tensor

    def to(self, device) -> "Batch":
        return Batch(*(t.to(device) for t in (self.points, self.colors, self.choose, self.rgb, self.obj_index, self.directions)))

    def inputs(self) -> tuple:
        return (self.points, self.colors, self.choose, self.rgb, self.obj_index)


def batch(samples: Samples, rows: torch.Tensor, picks: torch.Tensor, jitter: torch.Tensor | None = None) -> Batch:
    """The instances `rows` with the points `picks` ([len(rows), N] indices
    into each pool). `jitter` ([len(rows), 2]: gain, offset) changes the
    brightness of the crop and the colours alike."""
    def gather3(t):
        return torch.gather(t[rows], 1, picks.unsqueeze(-1).expand(-1, -1, 3))

    rgb = samples.rgb[rows].float() / 255.0
    colors = gather3(samples.colors)
    if jitter is not None:
        gain, offset = jitter[:, 0], jitter[:, 1]
        rgb = (rgb * gain.view(-1, 1, 1, 1) + offset.view(-1, 1, 1, 1)).clamp(0.0, 1.0)
        colors = (colors * gain.view(-1, 1, 1) + offset.view(-1, 1, 1)).clamp(0.0, 1.0)
    k = samples.keypoints
    directions = torch.gather(samples.directions[rows], 1, picks.view(*picks.shape, 1, 1).expand(-1, -1, k, 3))
    return Batch(
        gather3(samples.points),
        colors,
        torch.gather(samples.choose[rows], 1, picks),
        rgb,
        samples.obj_index[rows],
        directions,
    )


def random_picks(count: int, pool: int, n: int, generator: torch.Generator) -> torch.Tensor:
    """`count` random subsets of n of `pool` points: [count, n]."""
    return torch.rand(count, pool, generator=generator).argsort(dim=1)[:, :n]


REFINER_REQUIRED = ("points", "colors", "obj_index", "R", "t", "model_points", "symmetric", "keypoint_obj_ids", "scene_id", "im_id")


@dataclass
class RefinerSamples:
    """What the refiner trains on: each instance's points and colours, its
    ground-truth pose, and each object's model points."""

    points: torch.Tensor  # [M, P, 3] f32, camera frame, m
    colors: torch.Tensor  # [M, P, 3] f32
    obj_index: torch.Tensor  # [M] i64
    rotation: torch.Tensor  # [M, 3, 3] f32
    translation: torch.Tensor  # [M, 3] f32, m
    model_points: torch.Tensor  # [objects, Q, 3] f32, model frame, m
    symmetric: torch.Tensor  # [objects] bool
    image: np.ndarray  # [M, 2]
    keypoint_obj_ids: list
    path: str

    @property
    def count(self) -> int:
        return self.points.shape[0]

    @property
    def pool(self) -> int:
        return self.points.shape[1]

    def subset(self, rows: np.ndarray) -> "RefinerSamples":
        index = torch.from_numpy(rows)
        return RefinerSamples(
            self.points[index],
            self.colors[index],
            self.obj_index[index],
            self.rotation[index],
            self.translation[index],
            self.model_points,
            self.symmetric,
            self.image[rows],
            self.keypoint_obj_ids,
            self.path,
        )


def load_refiner_samples(path: str) -> RefinerSamples:
    """Reads what the refiner needs of a samples file; raises SamplesError
    naming the file and fault."""
    a = _read_checked(path, REFINER_REQUIRED)

    def fail(message: str) -> None:
        raise SamplesError(f"{path}: {message}")

    points = a["points"]
    if points.ndim != 3 or points.shape[2] != 3 or points.shape[0] == 0 or points.shape[1] == 0:
        fail(f"points have shape {points.shape}, expected [M, P, 3] with M, P > 0")
    m, p, _ = points.shape
    objects = a["keypoint_obj_ids"].size
    expected = {
        "colors": (m, p, 3),
        "obj_index": (m,),
        "R": (m, 3, 3),
        "t": (m, 3),
        "symmetric": (objects,),
        "scene_id": (m,),
        "im_id": (m,),
    }
    for name, shape in expected.items():
        if a[name].shape != shape:
            fail(f"{name} has shape {a[name].shape}, expected {shape}")
    mp = a["model_points"]
    if mp.ndim != 3 or mp.shape[0] != objects or mp.shape[2] != 3 or mp.shape[1] == 0:
        fail(f"model_points has shape {mp.shape}, expected [{objects}, Q, 3]")
    for name in ("points", "colors", "R", "t", "model_points"):
        if a[name].dtype.kind not in "fiu" or not np.isfinite(a[name]).all():
            fail(f"{name} is not finite numbers")
    if a["obj_index"].min() < 0 or a["obj_index"].max() >= objects:
        fail(f"obj_index is outside the {objects} objects of keypoint_obj_ids")
    return RefinerSamples(
        torch.from_numpy(points.astype(np.float32)),
        torch.from_numpy(a["colors"].astype(np.float32)),
        torch.from_numpy(a["obj_index"].astype(np.int64)),
        torch.from_numpy(a["R"].astype(np.float32)),
        torch.from_numpy(a["t"].astype(np.float32)),
        torch.from_numpy(mp.astype(np.float32)),
        torch.from_numpy(a["symmetric"] != 0),
        np.stack([a["scene_id"], a["im_id"]], axis=1),
        [int(i) for i in a["keypoint_obj_ids"]],
        path,
    )
