"""The point-to-keypoint voting network of the paper (section III-A/B).

Inputs and output follow the contract of posebench's ONNX backend
(`src/backend/onnx.rs`):

    points    f32 [B, N, 3]      sampled points, camera frame, metres
    colors    f32 [B, N, 3]      RGB / 255 at the points
    choose    i64 [B, N]         each point's cell in the crop, row * W + column
    rgb       f32 [B, 3, H, W]   the square crop around the mask, RGB / 255
    obj_index i64 [B]            the object's row (objects by increasing id)
    -> directions f32 [B, N, K + 1, 3]  unit vectors from each point towards
                                        each keypoint; keypoint K is the centre

The parts, as the paper describes them (after DenseFusion):
- a CNN on the RGB crop (PSPNet-style: a strided encoder, pyramid pooling,
  an upsampling decoder) gives a colour embedding per crop cell, gathered
  at the points' cells (`choose`), with each point's own colour appended;
- a PointNet on the points gives a geometric embedding per point;
- dense fusion concatenates the two per point at two depths and appends an
  average-pooled global feature to every point;
- point-wise fully connected layers (1x1 convolutions) predict K + 1
  vectors per point and object; the object's are picked with `obj_index`
  and normalised to unit length.

The points are centred on their mean (and scaled by POINT_SCALE) inside the
network: the direction from a point to a keypoint does not change when the
whole scene moves, so the network need not learn the absolute position.
"""

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

#: Centred points (m) are multiplied by this before the PointNet, so that an
#: object of ~0.1 m spans ~1.
POINT_SCALE = 10.0


@dataclass(frozen=True)
class NetworkConfig:
    """Sizes of the network. `width=64, global_width=1024, embedding=32,
    cnn_width=64, cnn_stages=3` is the paper's (DenseFusion's) size; the
    shipped CPU model is smaller."""

    #: Objects (rows of obj_index).
    objects: int
    #: Keypoints per object, the centre included (K + 1).
    keypoints: int
    #: Side of the RGB crop (px); the ONNX export fixes H = W = crop_size.
    crop_size: int = 64
    #: Colour embedding channels per crop cell (DenseFusion: 32).
    embedding: int = 32
    #: Channels of the CNN's first stage (doubling at each further stage).
    cnn_width: int = 32
    #: Strided stages of the CNN encoder (each halves the resolution).
    cnn_stages: int = 3
    #: Width of the PointNet and fusion layers (DenseFusion: 64); the head
    #: has 10, 4 and 2 times this many channels (DenseFusion: 640, 256, 128).
    width: int = 64
    #: Channels of the average-pooled global feature (DenseFusion: 1024).
    global_width: int = 1024

    def to_dict(self) -> dict:
        return asdict(self)


def _conv_block(cin: int, cout: int, stride: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
        nn.Conv2d(cout, cout, 3, padding=1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class ColourEmbedding(nn.Module):
    """PSPNet-style CNN: per-cell colour embeddings of the crop, at the crop's
    resolution."""

    def __init__(self, config: NetworkConfig):
        super().__init__()
        if config.crop_size % (2**config.cnn_stages) != 0:
            raise ValueError(
                f"crop_size {config.crop_size} must be divisible by 2^cnn_stages = {2**config.cnn_stages}"
            )
        widths = [config.cnn_width * 2**i for i in range(config.cnn_stages + 1)]
        self.stem = _conv_block(3, widths[0], 1)
        self.down = nn.ModuleList(_conv_block(widths[i], widths[i + 1], 2) for i in range(config.cnn_stages))
        bottom = widths[-1]
        self.bins = (1, 2, 4)
        self.pyramid = nn.ModuleList(
            nn.Sequential(nn.Conv2d(bottom, bottom // 4, 1, bias=False), nn.ReLU(inplace=True)) for _ in self.bins
        )
        self.fuse = _conv_block(bottom + len(self.bins) * (bottom // 4), widths[-2], 1)
        # Stage j takes the coarser output (widths[j]) upsampled to the j-th
        # skip's resolution, with that skip (widths[j]), and gives widths[j - 1].
        self.up = nn.ModuleList(
            _conv_block(2 * widths[j], widths[j - 1], 1) for j in reversed(range(1, config.cnn_stages))
        )
        self.out = nn.Conv2d(widths[0] + widths[0], config.embedding, 1)

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        skips = [self.stem(rgb)]
        for stage in self.down:
            skips.append(stage(skips[-1]))
        x = skips.pop()
        size = x.shape[-2:]
        pooled = [
            F.interpolate(branch(F.adaptive_avg_pool2d(x, b)), size=size, mode="bilinear", align_corners=False)
            for b, branch in zip(self.bins, self.pyramid, strict=True)
        ]
        x = self.fuse(torch.cat([x, *pooled], dim=1))
        for stage in self.up:
            x = F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
            x = stage(torch.cat([x, skips.pop()], dim=1))
        x = F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
        return self.out(torch.cat([x, skips.pop()], dim=1))


def _point_layer(cin: int, cout: int) -> nn.Sequential:
    """A point-wise fully connected layer: 1x1 convolution, batch norm, ReLU."""
    return nn.Sequential(nn.Conv1d(cin, cout, 1, bias=False), nn.BatchNorm1d(cout), nn.ReLU(inplace=True))


class DenseFusion(nn.Module):
    """PointNet on the points, fused point-wise with the colour embeddings,
    plus an average-pooled global feature (DenseFusion's PoseNetFeat)."""

    def __init__(self, config: NetworkConfig):
        super().__init__()
        w = config.width
        self.conv1 = _point_layer(3, w)
        self.e_conv1 = _point_layer(config.embedding + 3, w)
        self.conv2 = _point_layer(w, 2 * w)
        self.e_conv2 = _point_layer(w, 2 * w)
        self.conv5 = _point_layer(4 * w, 8 * w)
        self.conv6 = _point_layer(8 * w, config.global_width)
        self.channels = 2 * w + 4 * w + config.global_width

    def forward(self, points: torch.Tensor, embedding: torch.Tensor) -> torch.Tensor:
        x = self.conv1(points)
        e = self.e_conv1(embedding)
        fused_1 = torch.cat([x, e], dim=1)
        x = self.conv2(x)
        e = self.e_conv2(e)
        fused_2 = torch.cat([x, e], dim=1)
        g = self.conv6(self.conv5(fused_2))
        pooled = g.mean(dim=2, keepdim=True).expand(-1, -1, points.shape[2])
        return torch.cat([fused_1, fused_2, pooled], dim=1)


class PointKeypointVotingNet(nn.Module):
    """The whole network: (points, colors, choose, rgb, obj_index) to
    directions (see the module documentation)."""

    def __init__(self, config: NetworkConfig):
        super().__init__()
        self.config = config
        w = config.width
        self.colour = ColourEmbedding(config)
        self.fusion = DenseFusion(config)
        self.head = nn.Sequential(
            _point_layer(self.fusion.channels, 10 * w),
            _point_layer(10 * w, 4 * w),
            _point_layer(4 * w, 2 * w),
            nn.Conv1d(2 * w, config.objects * config.keypoints * 3, 1),
        )

    def forward(
        self,
        points: torch.Tensor,
        colors: torch.Tensor,
        choose: torch.Tensor,
        rgb: torch.Tensor,
        obj_index: torch.Tensor,
    ) -> torch.Tensor:
        batch, n = points.shape[0], points.shape[1]
        k = self.config.keypoints
        centred = (points - points.mean(dim=1, keepdim=True)) * POINT_SCALE
        cells = self.colour(rgb).flatten(2)  # [B, E, H*W]
        gathered = torch.gather(cells, 2, choose.unsqueeze(1).expand(-1, cells.shape[1], -1))
        embedding = torch.cat([gathered, colors.transpose(1, 2)], dim=1)
        features = self.fusion(centred.transpose(1, 2), embedding)
        out = self.head(features).view(batch, self.config.objects, k * 3, n)
        index = obj_index.view(batch, 1, 1, 1).expand(-1, 1, k * 3, n)
        picked = torch.gather(out, 1, index).view(batch, k, 3, n)
        return F.normalize(picked.permute(0, 3, 1, 2), dim=-1, eps=1e-8)
