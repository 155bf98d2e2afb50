"""The iterative pose refiner of the paper's method (DenseFusion's PoseRefineNet).

After voting and the weighted least-squares fit, "the scene point cloud is
transformed according to the predicted pose and fed into the refine network
to predict the pose residual" (the paper, after DenseFusion). Inputs and
outputs follow the contract of posebench's refiner stage
(`src/pipeline/refine_net.rs`):

    points      f32 [B, N, 3]   the observed points in the current estimate's
                                model frame, R^T (p - t), metres
    colors      f32 [B, N, 3]   RGB / 255 at the points (the point-wise features)
    obj_index   i64 [B]         the object's row (objects by increasing id)
    -> rotation    f32 [B, 4]   the residual rotation, a unit quaternion (w, x, y, z)
    -> translation f32 [B, 3]   the residual translation, metres

The residual is a pose in the current estimate's model frame: the refined
pose is the current one composed with it, R' = R R_d, t' = R t_d + t
(DenseFusion's `my_mat_final = my_mat @ my_mat_2`). One call is one
iteration; run-eval calls it `iterations` times, each time on the points
transformed by the latest pose.

The parts, as DenseFusion's refiner has them: a PointNet on the points and
one on the colours, fused point-wise at two depths, two further point-wise
layers and an average-pooled global feature; from it, per object, fully
connected layers predict the rotation and the translation. One change: the
PointNet sees the points centred on their mean, and the mean joins the
global feature, so the shape features do not change with the offset that
the translation corrects (the rotation learns much faster so). The last
layers start at zero (with the quaternion's w offset by one), so an
untrained refiner leaves a pose as it is.
"""

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

#: Points (m, model frame) are multiplied by this before the PointNet, and
#: the translation is predicted in the same units (an object of ~0.1 m spans ~1).
POINT_SCALE = 10.0

INPUTS = ("points", "colors", "obj_index")
OUTPUTS = ("rotation", "translation")


@dataclass(frozen=True)
class RefinerConfig:
    """Sizes of the refiner. `width=64, global_width=1024` is DenseFusion's."""

    #: Objects (rows of obj_index).
    objects: int
    #: Width of the first point-wise layers (then 2x, 8x); the heads have 8x and 2x.
    width: int = 64
    #: Channels of the average-pooled global feature.
    global_width: int = 1024

    def to_dict(self) -> dict:
        return asdict(self)


def _head(inputs: int, w: int, outputs: int) -> nn.Sequential:
    """Fully connected layers of 8 w and 2 w channels, then the outputs."""
    return nn.Sequential(
        nn.Linear(inputs, 8 * w), nn.ReLU(inplace=True), nn.Linear(8 * w, 2 * w), nn.ReLU(inplace=True), nn.Linear(2 * w, outputs)
    )


class PoseRefiner(nn.Module):
    """(points, colors, obj_index) to (rotation, translation); see the module documentation."""

    def __init__(self, config: RefinerConfig):
        super().__init__()
        self.config = config
        w, g = config.width, config.global_width
        self.conv1 = nn.Conv1d(3, w, 1)
        self.e_conv1 = nn.Conv1d(3, w, 1)
        self.conv2 = nn.Conv1d(w, 2 * w, 1)
        self.e_conv2 = nn.Conv1d(w, 2 * w, 1)
        self.conv5 = nn.Conv1d(6 * w, 8 * w, 1)
        self.conv6 = nn.Conv1d(8 * w, g, 1)
        self.rotation_head = _head(g + 3, w, config.objects * 4)
        self.translation_head = _head(g + 3, w, config.objects * 3)
        for head in (self.rotation_head, self.translation_head):
            nn.init.zeros_(head[-1].weight)
            nn.init.zeros_(head[-1].bias)
        self.register_buffer("identity", torch.tensor([1.0, 0.0, 0.0, 0.0]), persistent=False)

    def forward(self, points: torch.Tensor, colors: torch.Tensor, obj_index: torch.Tensor) -> tuple:
        centroid = points.mean(dim=1)
        x = F.relu(self.conv1(((points - centroid.unsqueeze(1)) * POINT_SCALE).transpose(1, 2)))
        e = F.relu(self.e_conv1(colors.transpose(1, 2)))
        fused_1 = torch.cat([x, e], dim=1)
        x = F.relu(self.conv2(x))
        e = F.relu(self.e_conv2(e))
        fused_2 = torch.cat([x, e], dim=1)
        features = torch.cat([fused_1, fused_2], dim=1)
        pooled = F.relu(self.conv6(F.relu(self.conv5(features)))).mean(dim=2)
        pooled = torch.cat([pooled, centroid * POINT_SCALE], dim=1)
        batch = points.shape[0]
        rotation = self.rotation_head(pooled).view(batch, self.config.objects, 4)
        translation = self.translation_head(pooled).view(batch, self.config.objects, 3)
        rotation = torch.gather(rotation, 1, obj_index.view(batch, 1, 1).expand(-1, 1, 4)).squeeze(1)
        translation = torch.gather(translation, 1, obj_index.view(batch, 1, 1).expand(-1, 1, 3)).squeeze(1)
        rotation = F.normalize(rotation + self.identity, dim=1, eps=1e-8)
        return rotation, translation / POINT_SCALE


def quaternion_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices [B, 3, 3] of unit quaternions [B, 4] (w, x, y, z)."""
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).view(*q.shape[:-1], 3, 3)


def to_model_frame(points: torch.Tensor, rotation: torch.Tensor, translation: torch.Tensor) -> torch.Tensor:
    """R^T (p - t) for points [B, N, 3] (camera frame) and poses R [B, 3, 3], t [B, 3]."""
    return torch.bmm(points - translation.unsqueeze(1), rotation)


def refine_step(refiner: PoseRefiner, points, colors, obj_index, rotation, translation) -> tuple:
    """One iteration: the refined (R', t') of the poses (R, t) [B, 3, 3], [B, 3]."""
    q, t_delta = refiner(to_model_frame(points, rotation, translation), colors, obj_index)
    r_delta = quaternion_to_matrix(q)
    return torch.bmm(rotation, r_delta), torch.bmm(rotation, t_delta.unsqueeze(-1)).squeeze(-1) + translation
