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
layers and an average-pooled global feature. The PointNet sees the points
centred on their mean, and the mean joins the global feature, so the shape
features do not change with the offset that the translation corrects.

One change, measured: DenseFusion regresses the residual from the global
feature alone, and on this project's CPU budget that head never learned the
rotation (on perturbed ground truth, the refiner trained so for 30 epochs
took the median rotation error from 6.37 deg to 6.18 only). Here a point-wise head predicts, for
every observed point, where it lies on the model (its model-frame
coordinates under the true pose) and a confidence; the residual is the
weighted least-squares rigid motion between those predictions and the
points (Horn's closed form: the unit quaternion is the top eigenvector of a
4 x 4 matrix, found by repeated squaring, which ONNX exports as matrix
products). The contract, the loss on the pose (DenseFusion's) and the
iterations are the same; the point-wise predictions give every point a
training signal of its own (`correspondence_error`). The last layer starts
at zero, so an untrained refiner predicts every point where it is and leaves
a pose as it is.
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


#: Squarings of Horn's matrix (shifted to be positive definite): its
#: 256th power, whose columns have turned to the top eigenvector (the
#: rotation agrees with an SVD solution within 1e-6).
SQUARINGS = 8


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
        # Point-wise: the point's features, the global feature and the
        # mean, to each object's model coordinates (3) and confidence (1).
        self.head1 = nn.Conv1d(6 * w + g + 3, 4 * w, 1)
        self.head2 = nn.Conv1d(4 * w, 2 * w, 1)
        self.head3 = nn.Conv1d(2 * w, config.objects * 4, 1)
        nn.init.zeros_(self.head3.weight)
        nn.init.zeros_(self.head3.bias)
        self.register_buffer("identity", torch.tensor([1.0, 0.0, 0.0, 0.0]), persistent=False)

    def correspondences(self, points: torch.Tensor, colors: torch.Tensor, obj_index: torch.Tensor) -> tuple:
        """Each point's predicted model coordinates [B, N, 3] (m) and weight [B, N] in (0, 1)."""
        batch, count, _ = points.shape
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
        h = torch.cat([features, pooled.unsqueeze(2).expand(-1, -1, count)], dim=1)
        h = self.head3(F.relu(self.head2(F.relu(self.head1(h)))))
        h = h.view(batch, self.config.objects, 4, count)
        h = torch.gather(h, 1, obj_index.view(batch, 1, 1, 1).expand(-1, 1, 4, count)).squeeze(1)
        model = points + h[:, :3].transpose(1, 2) / POINT_SCALE
        return model, torch.sigmoid(h[:, 3] + 2.0)

    def forward(self, points: torch.Tensor, colors: torch.Tensor, obj_index: torch.Tensor) -> tuple:
        model, weight = self.correspondences(points, colors, obj_index)
        return rigid_fit(model, points, weight, self.identity)


def rigid_fit(source: torch.Tensor, target: torch.Tensor, weight: torch.Tensor, identity: torch.Tensor) -> tuple:
    """The rigid motion (R, t) minimising sum w |R s + t - p|^2 over the
    points s of `source` and p of `target` [B, N, 3] with weights [B, N]:
    its unit quaternion (w, x, y, z, w >= 0) [B, 4] and t [B, 3] (Horn 1987)."""
    total = weight.sum(dim=1, keepdim=True).clamp_min(1e-12)
    mean_s = (weight.unsqueeze(2) * source).sum(dim=1) / total
    mean_p = (weight.unsqueeze(2) * target).sum(dim=1) / total
    a = source - mean_s.unsqueeze(1)
    b = (target - mean_p.unsqueeze(1)) * weight.unsqueeze(2)
    s = torch.bmm(a.transpose(1, 2), b)  # s[i][j] = sum w a_i b_j
    sxx, sxy, sxz = s[:, 0, 0], s[:, 0, 1], s[:, 0, 2]
    syx, syy, syz = s[:, 1, 0], s[:, 1, 1], s[:, 1, 2]
    szx, szy, szz = s[:, 2, 0], s[:, 2, 1], s[:, 2, 2]
    horn = torch.stack(
        [
            sxx + syy + szz, syz - szy, szx - sxz, sxy - syx,
            syz - szy, sxx - syy - szz, sxy + syx, szx + sxz,
            szx - sxz, sxy + syx, syy - sxx - szz, syz + szy,
            sxy - syx, szx + sxz, syz + szy, szz - sxx - syy,
        ],
        dim=1,
    ).view(-1, 4, 4)
    # Every eigenvalue of Horn's matrix is within 3 sum |s_ij| of zero: the
    # shift makes them positive, in the same order, so the powers' columns
    # turn to the top eigenvector. The start (identity) is never orthogonal
    # to it for the small residuals a refiner corrects.
    shift = 3 * s.abs().sum(dim=(1, 2)) + 1e-12
    power = horn + shift.view(-1, 1, 1) * torch.eye(4, dtype=horn.dtype, device=horn.device)
    for _ in range(SQUARINGS):
        power = power / power.abs().amax(dim=(1, 2), keepdim=True)
        power = torch.bmm(power, power)
    q = torch.matmul(power, identity)
    q = F.normalize(q * torch.where(q[:, :1] < 0, -1.0, 1.0), dim=1, eps=1e-12)
    rotation = quaternion_to_matrix(q)
    return q, mean_p - torch.bmm(rotation, mean_s.unsqueeze(2)).squeeze(2)


def correspondence_error(model: torch.Tensor, points: torch.Tensor, gt_rotation, gt_translation, symmetric) -> torch.Tensor:
    """Mean distance (m) between the predicted model coordinates [B, N, 3]
    of the points [B, N, 3] (camera frame) and their coordinates under the
    ground truth, over the instances of objects without symmetries `[B]`
    (whose coordinates are not unique); 0 without such instances."""
    keep = ~symmetric
    if not keep.any():
        return model.new_zeros(())
    truth = to_model_frame(points[keep], gt_rotation[keep], gt_translation[keep])
    return (model[keep] - truth).norm(dim=2).mean()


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


def compose(rotation, translation, q, t_delta) -> tuple:
    """The poses (R, t) [B, 3, 3], [B, 3] composed with the residuals
    (quaternion [B, 4], translation [B, 3]) in their model frames."""
    return torch.bmm(rotation, quaternion_to_matrix(q)), torch.bmm(rotation, t_delta.unsqueeze(-1)).squeeze(-1) + translation


def refine_step(refiner: PoseRefiner, points, colors, obj_index, rotation, translation) -> tuple:
    """One iteration: the refined (R', t') of the poses (R, t) [B, 3, 3], [B, 3]."""
    q, t_delta = refiner(to_model_frame(points, rotation, translation), colors, obj_index)
    return compose(rotation, translation, q, t_delta)


def refine_step_for_training(refiner: PoseRefiner, points, colors, obj_index, rotation, translation) -> tuple:
    """One iteration, as `refine_step`, with the point-wise model coordinates
    it predicted: (R', t', model [B, N, 3])."""
    in_model_frame = to_model_frame(points, rotation, translation)
    model, weight = refiner.correspondences(in_model_frame, colors, obj_index)
    q, t_delta = rigid_fit(model, in_model_frame, weight, refiner.identity)
    return (*compose(rotation, translation, q, t_delta), model)
