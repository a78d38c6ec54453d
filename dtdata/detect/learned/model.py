"""The network of the learned detector (torch): a small CenterNet for oriented boxes.

A fully convolutional backbone (stride 16) with a light top-down pathway
back to stride 4, and one head that predicts, per output cell:

- ``heat`` (1 channel, sigmoid): the likelihood that a vehicle's centre
  lies in the cell, class-agnostic (so detection holds when the class is
  unsure);
- ``class`` (K channels, softmax): the vehicle's class;
- ``size`` (2): log of the length and width in output cells;
- ``angle`` (2): cos 2θ and sin 2θ of the long side's direction (a box's
  heading modulo 180°);
- ``offset`` (2): the centre's position inside the cell, 0-1.

The output is one tensor ``(N, 7 + K, H / 4, W / 4)`` in that channel order,
with sigmoid and softmax applied, so the ONNX file needs no post-processing
beyond the peak decoding of :mod:`dtdata.detect.learned.decode`. Images go in
as RGB floats in [0, 1]; the network normalises them itself.

torch is needed only to train and export: ``pip install 'dtdata[train]'``.

Example:
    >>> import torch  # doctest: +SKIP
    >>> net = CenterNet(num_classes=5)  # doctest: +SKIP
    >>> net(torch.zeros(1, 3, 64, 64)).shape  # doctest: +SKIP
    torch.Size([1, 12, 16, 16])
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["CenterNet", "STRIDE", "HEAD_CHANNELS"]

#: Output stride: one output cell per 4x4 input pixels.
STRIDE = 4
#: Channels of the head besides the K class channels: heat, size (2), angle (2), offset (2).
HEAD_CHANNELS = 7


def _conv(cin: int, cout: int, stride: int = 1, k: int = 3) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class _Residual(nn.Module):
    """Two 3x3 convolutions with a skip connection."""

    def __init__(self, ch: int) -> None:
        super().__init__()
        self.a = _conv(ch, ch)
        self.b = nn.Sequential(nn.Conv2d(ch, ch, 3, padding=1, bias=False), nn.BatchNorm2d(ch))
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(x + self.b(self.a(x)))


class CenterNet(nn.Module):
    """Backbone, top-down pathway and head; see the module docstring for the output.

    Args:
        num_classes: K, the number of vehicle classes.
        width: Channels at stride 4; stride 8 and 16 use 2x and 3x that.
    """

    def __init__(self, num_classes: int, width: int = 24) -> None:
        super().__init__()
        c1, c2, c3 = width, 2 * width, 3 * width
        self.num_classes = int(num_classes)
        self.register_buffer("mean", torch.tensor([0.45, 0.45, 0.45]).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor([0.25, 0.25, 0.25]).view(1, 3, 1, 1))
        self.stem = nn.Sequential(_conv(3, 16, stride=2), _conv(16, c1, stride=2))  # /4
        self.s4 = _Residual(c1)
        self.s8 = nn.Sequential(_conv(c1, c2, stride=2), _Residual(c2))  # /8
        self.s16 = nn.Sequential(_conv(c2, c3, stride=2), _Residual(c3), _Residual(c3))  # /16
        self.lat16 = _conv(c3, c2, k=1)
        self.lat8 = _conv(c2, c1, k=1)
        self.fuse8 = _conv(c2, c2)
        self.fuse4 = _conv(c1, c1)
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.head = nn.Sequential(_conv(c1, 32), nn.Conv2d(32, HEAD_CHANNELS + self.num_classes, 1))
        # Start with a low centre likelihood everywhere (focal-loss practice).
        nn.init.constant_(self.head[-1].bias[:1], -2.19)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        x = (x - self.mean) / self.std
        f4 = self.s4(self.stem(x))
        f8 = self.s8(f4)
        f16 = self.s16(f8)
        f8 = self.fuse8(f8 + self.up(self.lat16(f16))[..., : f8.shape[2], : f8.shape[3]])
        return self.fuse4(f4 + self.up(self.lat8(f8))[..., : f4.shape[2], : f4.shape[3]])

    def forward_raw(self, x: torch.Tensor) -> torch.Tensor:
        """The head before sigmoid and softmax (for the losses)."""
        return self.head(self.features(x))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        raw = self.forward_raw(x)
        k = self.num_classes
        heat = torch.sigmoid(raw[:, :1])
        cls = torch.softmax(raw[:, 1 : 1 + k], dim=1)
        rest = raw[:, 1 + k :]
        size, angle, offset = rest[:, :2], rest[:, 2:4], torch.sigmoid(rest[:, 4:6])
        return torch.cat([heat, cls, size, angle, offset], dim=1)
