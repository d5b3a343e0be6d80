"""The learned segmenter's networks (PyTorch), used only by ``training/train_segmenter.py``.

Compact U-Nets (OpenCV's ``dnn`` runs them on one core):

* input: the frame space-to-depth by 2, i.e. ``(N, 12, H/2, W/2)`` float in 0..1, channel
  ``4 * c + 2 * dy + dx`` holding colour ``c`` (R, G, B) of pixel ``(2 y + dy, 2 x + dx)``
  (:func:`shapeservo.perception.learned.to_input` builds it);
* encoder: a stride-2 stage at H/4 (``c1`` channels), a stride-2 stage at H/8 (``c2``) with
  dilations 2 and 4 (a receptive field of about 130 px, so a tube is told from a blob or a
  bar by its shape);
* decoder: up to H/4, joined with the H/4 features by a 1x1 convolution, a spatial one;
* head: 16 logits per H/4 cell, depth-to-space by 4: one logit per frame pixel
  ``(N, 1, H, W)``.

Architectures (``ARCHS``, ``--arch`` of the training script), multiply-adds a 640 x 480 frame:

* ``u3`` (shipped first): every spatial convolution a plain 3x3; 161 million, 19 008 weights.
* ``lite``: the frame space-to-depth by 4 (``inp="s2d4"``: ``(N, 48, H/4, W/4)``) and a 1x1
  convolution at H/4; the step down to H/8 a depthwise 3x3 of stride 2 and a 1x1
  (``down="sep"``), the dilated stage depthwise 3x3 + 1x1 (``s8="sep"``, ``c2=32``); the skip
  as ``up(W_a x8) + W_b x4`` (``skip="add"``: the concatenation's 1x1 convolution split,
  nearest upsampling commutes with it), the decoder's spatial convolution a depthwise 3x3
  (``dec="dw"``); 46 million, 5 712 weights, the same receptive field (116 px against 118).
* ``lite2``: ``lite`` with the input and first convolution of ``u3`` (the frame
  space-to-depth by 2, a 3x3 stride-2 convolution: 6 x 6 px windows that overlap, where
  ``lite``'s 1x1 sees one 4 x 4 cell); 64 million, 6 672 weights.
* the options each alone (``s1_k=2``: a 2x2 stride-2 first convolution; ``dec="none"``) were
  timed too (``training/time_archs.py``).
"""

from __future__ import annotations

import torch
from torch import nn

#: name -> keyword arguments of :class:`CableNet`
ARCHS: dict[str, dict] = {
    "u3": {},
    "lite": {"inp": "s2d4", "down": "sep", "c2": 32, "s8": "sep", "skip": "add", "dec": "dw"},
    "lite2": {"down": "sep", "c2": 32, "s8": "sep", "skip": "add", "dec": "dw"},
}


def _cbr(
    cin: int, cout: int, stride: int = 1, dilation: int = 1, k: int = 3, groups: int = 1
) -> nn.Sequential:
    pad = dilation * (k // 2) if k % 2 else 0
    return nn.Sequential(
        nn.Conv2d(cin, cout, k, stride, pad, dilation, groups=groups, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


def _s8(c: int, dilation: int, kind: str) -> nn.Sequential:
    if kind == "conv":
        return _cbr(c, c, dilation=dilation)
    return nn.Sequential(_cbr(c, c, dilation=dilation, groups=c), _cbr(c, c, k=1))


class CableNet(nn.Module):
    """Cable-vs-background logits; see the module docstring for the shapes and options."""

    def __init__(
        self,
        c1: int = 16,
        c2: int = 24,
        s1_k: int = 3,
        dec: str = "conv",
        s8: str = "conv",
        inp: str = "s2d2",
        skip: str = "cat",
        shuffle: bool = True,
        down: str = "conv",
        dilations: tuple[int, ...] = (2, 4),
    ) -> None:
        super().__init__()
        self.inp, self.skip_kind = inp, skip
        if inp == "s2d4":  # the frame space-to-depth by 4: a 1x1 convolution at H/4
            self.s1 = _cbr(48, c1, 1, k=1)
        else:
            self.s1 = _cbr(12, c1, 2, k=s1_k)
        if down == "conv":
            first = _cbr(c1, c2, 2)
        else:  # depthwise 3x3 stride 2, then 1x1
            first = nn.Sequential(_cbr(c1, c1, 2, groups=c1), _cbr(c1, c2, k=1))
        self.s2 = nn.Sequential(first, *(_s8(c2, d, s8) for d in dilations))
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        spatial = {
            "conv": [_cbr(c1, c1)],
            "dw": [_cbr(c1, c1, groups=c1)],
            "none": [],
        }[dec]
        if skip == "cat":
            self.dec = nn.Sequential(_cbr(c1 + c2, c1, k=1), *spatial)
        else:  # the same 1x1 convolution split: up(W_a x2) + W_b x1 (nearest up commutes)
            self.fuse8 = nn.Sequential(nn.Conv2d(c2, c1, 1, bias=False), nn.BatchNorm2d(c1))
            self.fuse4 = nn.Sequential(nn.Conv2d(c1, c1, 1, bias=False), nn.BatchNorm2d(c1))
            self.dec = nn.Sequential(nn.ReLU(inplace=True), *spatial)
        self.head = nn.Conv2d(c1, 16, 1)
        self.shuffle = nn.PixelShuffle(4) if shuffle else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x1 = self.s1(x)
        x2 = self.s2(x1)
        if self.skip_kind == "cat":
            y = self.dec(torch.cat([self.up(x2), x1], 1))
        else:
            y = self.dec(self.up(self.fuse8(x2)) + self.fuse4(x1))
        return self.shuffle(self.head(y))


def make(arch: str = "u3", **over) -> CableNet:
    """The network of architecture ``arch`` (a key of :data:`ARCHS`), options overridden."""
    if arch not in ARCHS:
        raise SystemExit(f"unknown --arch {arch!r}: expected one of {', '.join(ARCHS)}")
    return CableNet(**(ARCHS[arch] | over))


def export_onnx(model: nn.Module, x: torch.Tensor, path: str, block: int) -> None:
    """Export ``model`` to ONNX opset 13 at ``path`` with the input layout the runtime reads
    (``rgb_s2d`` for space-to-depth by 2, ``rgb_s2d4`` by 4; any height and width)."""
    name = "rgb_s2d" if block == 2 else "rgb_s2d4"
    torch.onnx.export(
        model,
        x,
        path,
        opset_version=13,
        dynamo=False,
        input_names=[name],
        output_names=["logit"],
        dynamic_axes={name: {2: "h", 3: "w"}, "logit": {2: "H", 3: "W"}},
    )
