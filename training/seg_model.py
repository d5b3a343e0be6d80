"""The learned segmenter's network (PyTorch), used only by ``training/train_segmenter.py``.

A compact U-Net of plain 3x3 convolutions (OpenCV's ``dnn`` runs them fastest on one core):

* input: the frame space-to-depth by 2, i.e. ``(N, 12, H/2, W/2)`` float in 0..1, channel
  ``4 * c + 2 * dy + dx`` holding colour ``c`` (R, G, B) of pixel ``(2 y + dy, 2 x + dx)``
  (:func:`shapeservo.perception.learned.to_input` builds it);
* encoder: a stride-2 stage at H/4 (``c1`` channels), a stride-2 stage at H/8 (``c2``) with
  dilations 2 and 4 (a receptive field of about 130 px, so a tube is told from a blob or a
  bar by its shape);
* decoder: up to H/4, concatenated with the H/4 features, two convolutions;
* head: 16 logits per H/4 cell, depth-to-space by 4: one logit per frame pixel
  ``(N, 1, H, W)``.
"""

from __future__ import annotations

import torch
from torch import nn


def _cbr(cin: int, cout: int, stride: int = 1, dilation: int = 1, k: int = 3) -> nn.Sequential:
    pad = dilation * (k // 2)
    return nn.Sequential(
        nn.Conv2d(cin, cout, k, stride, pad, dilation, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class CableNet(nn.Module):
    """Cable-vs-background logits; see the module docstring for the shapes."""

    def __init__(self, c1: int = 16, c2: int = 24) -> None:
        super().__init__()
        self.s1 = _cbr(12, c1, 2)
        self.s2 = nn.Sequential(_cbr(c1, c2, 2), _cbr(c2, c2, dilation=2), _cbr(c2, c2, dilation=4))
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.dec = nn.Sequential(_cbr(c1 + c2, c1, k=1), _cbr(c1, c1))
        self.head = nn.Conv2d(c1, 16, 1)
        self.shuffle = nn.PixelShuffle(4)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x1 = self.s1(x)
        x2 = self.s2(x1)
        y = self.dec(torch.cat([self.up(x2), x1], 1))
        return self.shuffle(self.head(y))
