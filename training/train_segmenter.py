"""Train the learned cable segmenter on generated desk scenes only; export it to ONNX.

Needs PyTorch and onnx (``pip install .[train]``); the package never imports this file. Data:
:func:`shapeservo.perception.desk.desk_scene` scenes of 480 x 640 px (the runtime frame's
scale: widths and curvatures in px as in a 640 x 480 frame), rendered at 240 x 320 for
speed, one random 224 x 224 crop each, cached as one ``.npz`` (not committed); validation
crops come from full 480 x 640 scenes of another seed. No real photograph is used. Steps, on
a 2-core machine (one thread each)::

    python training/train_segmenter.py data --out /tmp/seg/train.npz --scenes 5000 --seed 1
    python training/train_segmenter.py data --out /tmp/seg/val.npz --scenes 100 --seed 2 \
        --shape 480,640 --crops 2
    python training/train_segmenter.py train --data /tmp/seg/train.npz --val /tmp/seg/val.npz \
        --minutes 45 --out src/shapeservo/perception/models/cable_seg.onnx

``train`` stops after ``--minutes`` of wall time (the learning rate follows a cosine over
that budget), keeps the weights with the best validation IoU, exports them (opset 13), and
checks that OpenCV's ``dnn`` reads the file and gives the same logits as PyTorch.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

CROP = 224


def make_data(out: Path, n_scenes: int, seed: int, shape: tuple[int, int], crops: int) -> None:
    """Render ``n_scenes`` desk scenes of ``shape`` (H, W) px and cache ``crops`` random
    224 x 224 crops of each in ``out`` (.npz)."""
    from shapeservo.perception.desk import desk_scene

    rng = np.random.default_rng(seed)
    hh, ww = shape
    rgb = np.empty((crops * n_scenes, CROP, CROP, 3), np.uint8)
    mask = np.empty((crops * n_scenes, CROP, CROP), np.bool_)
    t0 = time.perf_counter()
    for i in range(n_scenes):
        sc = desk_scene(rng, (hh, ww))
        for j in range(crops):
            y = int(rng.integers(0, hh - CROP + 1))
            x = int(rng.integers(0, ww - CROP + 1))
            rgb[crops * i + j] = sc.rgb[y : y + CROP, x : x + CROP]
            mask[crops * i + j] = sc.mask[y : y + CROP, x : x + CROP]
        if (i + 1) % 250 == 0:
            print(f"{i + 1}/{n_scenes} scenes, {time.perf_counter() - t0:.0f} s", flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, rgb=rgb, mask=mask, seed=seed, n_scenes=n_scenes, shape=np.array(shape))
    print(f"wrote {out}: {len(rgb)} crops, {time.perf_counter() - t0:.0f} s")


def _augment(rng: np.random.Generator, rgb: np.ndarray, mask: np.ndarray):
    """Flips, transposes, channel permutations, grey, contrast of a batch (N, H, W, ...)."""
    rgb = rgb.astype(np.float32)
    for i in range(len(rgb)):
        k = int(rng.integers(8))
        r, m = rgb[i], mask[i]
        if k & 1:
            r, m = r[:, ::-1], m[:, ::-1]
        if k & 2:
            r, m = r[::-1], m[::-1]
        if k & 4:
            r, m = r.transpose(1, 0, 2), m.T
        if rng.random() < 0.5:
            r = r[..., rng.permutation(3)]
        if rng.random() < 0.1:
            r = np.repeat(r.mean(axis=2, keepdims=True), 3, axis=2)
        if rng.random() < 0.5:
            r = (r - r.mean()) * rng.uniform(0.6, 1.4) + r.mean() * rng.uniform(0.6, 1.4)
        rgb[i] = np.clip(r, 0, 255)
        mask[i] = m
    return rgb, mask


def _to_input(rgb: np.ndarray, block: int = 2) -> np.ndarray:
    """(N, H, W, 3) float 0..255 -> (N, 3 block^2, H/block, W/block) as ``learned.to_input``."""
    n, h, w, _ = rgb.shape
    b = block
    x = rgb.reshape(n, h // b, b, w // b, b, 3).transpose(0, 5, 2, 4, 1, 3)
    return np.ascontiguousarray(x.reshape(n, 3 * b * b, h // b, w // b), np.float32) / 255.0


def _iou(pred: np.ndarray, gt: np.ndarray) -> float:
    inter = np.logical_and(pred, gt).sum()
    union = np.logical_or(pred, gt).sum()
    return float(inter / union) if union else 1.0


def to_cells(src: Path, out: Path) -> float:
    """Write ``src`` without its last layer, the depth-to-space by 4, to ``out``: the network
    then gives 16 logits per 4 x 4 cell, which ``learned.cable_logits`` rearranges faster
    (``cv2.merge``). Returns the largest difference of the two files' logits on a random
    input (both run by ``cv2.dnn``); refuses one over 1e-5."""
    import cv2
    import onnx

    from shapeservo.perception.learned import _depth_to_space, _input_channels

    block = {12: 2, 48: 4}[_input_channels(src.read_bytes())]
    a = cv2.dnn.readNetFromONNX(str(src))  # read before ``out`` may replace it
    m = onnx.load(str(src))
    g = m.graph
    last = g.node[-1]
    if last.op_type != "DepthToSpace" or last.output[0] != g.output[0].name:
        raise SystemExit(f"{src}: its last layer is {last.op_type}, not the output's DepthToSpace")
    for node in g.node:
        node.output[:] = [g.output[0].name if o == last.input[0] else o for o in node.output]
    g.node.remove(last)
    dims = g.output[0].type.tensor_type.shape.dim
    dims[1].dim_value = 16
    dims[2].dim_param, dims[3].dim_param = "H4", "W4"
    onnx.checker.check_model(m)
    out.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(m, str(out))
    x = np.random.default_rng(0).random((1, 3 * block**2, 64 // block, 96 // block), np.float32)
    b = cv2.dnn.readNetFromONNX(str(out))
    a.setInput(x)
    b.setInput(x)
    err = float(np.abs(_depth_to_space(b.forward()[0]) - a.forward()[0, 0]).max())
    if err > 1e-5:
        raise SystemExit(f"{out} and {src} disagree: max |diff| {err}")
    return err


def train(
    data: Path,
    val: Path,
    out: Path,
    minutes: float,
    seed: int,
    batch: int,
    lr: float,
    arch: str = "u3",
    cells: bool = False,
) -> None:
    import torch

    sys.path.insert(0, str(Path(__file__).parent))
    from seg_model import export_onnx, make

    torch.set_num_threads(1)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    d = np.load(data)
    rgb, mask = d["rgb"], d["mask"]
    model = make(arch)
    block = 4 if model.inp == "s2d4" else 2
    v = np.load(val)
    vx = torch.from_numpy(_to_input(v["rgb"].astype(np.float32), block))
    vm = v["mask"]
    n_par = sum(p.numel() for p in model.parameters())
    print(
        f"arch {arch}: {len(rgb)} training crops, {len(vm)} validation crops, {n_par} weights",
        flush=True,
    )
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    pos_w = torch.tensor(3.0)
    budget = 60.0 * minutes
    t0 = time.perf_counter()
    best, best_state, step, log = -1.0, None, 0, []
    losses: list[float] = []
    while True:
        el = time.perf_counter() - t0
        if el > budget:
            break
        for g in opt.param_groups:
            g["lr"] = lr * (0.02 + 0.98 * 0.5 * (1 + np.cos(np.pi * min(1.0, el / budget))))
        idx = rng.integers(0, len(rgb), batch)
        br, bm = _augment(rng, rgb[idx], mask[idx].copy())
        x = torch.from_numpy(_to_input(br, block))
        y = torch.from_numpy(np.ascontiguousarray(bm[:, None], np.float32))
        model.train()
        logit = model(x)
        bce = torch.nn.functional.binary_cross_entropy_with_logits(logit, y, pos_weight=pos_w)
        p = torch.sigmoid(logit)
        dice = 1 - (2 * (p * y).sum() + 1) / (p.sum() + y.sum() + 1)
        loss = bce + dice
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
        step += 1
        if step % 250 == 0 or time.perf_counter() - t0 > budget:
            model.eval()
            with torch.no_grad():
                pv = torch.cat([model(vx[i : i + 32]) for i in range(0, len(vx), 32)]).numpy()
            iou = _iou(pv[:, 0] > 0, vm)
            el = time.perf_counter() - t0
            log.append({"step": step, "s": round(el), "loss": float(np.mean(losses)), "iou": iou})
            print(json.dumps(log[-1]), flush=True)
            losses = []
            if iou > best:
                best = iou
                best_state = {k: t.clone() for k, t in model.state_dict().items()}
    assert best_state is not None
    model.load_state_dict(best_state)
    model.eval()
    out.parent.mkdir(parents=True, exist_ok=True)
    x = torch.from_numpy(_to_input(v["rgb"][:1].astype(np.float32), block))
    export_onnx(model, x, str(out), block)
    import cv2

    net = cv2.dnn.readNetFromONNX(str(out))
    net.setInput(x.numpy())
    got = net.forward()
    with torch.no_grad():
        want = model(x).numpy()
    err = float(np.abs(got - want).max())
    summary = {
        "arch": arch,
        "steps": step,
        "minutes": (time.perf_counter() - t0) / 60,
        "best_val_iou": best,
        "weights": n_par,
        "onnx_bytes": out.stat().st_size,
        "cv2_vs_torch_max_abs_logit_diff": err,
        "train_crops": len(rgb),
        "seed": seed,
        "batch": batch,
        "lr": lr,
    }
    if err > 1e-3:
        raise SystemExit(f"cv2.dnn and torch disagree: max |diff| {err}")
    if cells:
        summary["cells_vs_depth_to_space_max_abs_logit_diff"] = to_cells(out, out)
        summary["onnx_bytes"] = out.stat().st_size
    summary["cells"] = cells
    print(json.dumps(summary))
    out.with_suffix(".json").write_text(json.dumps({"summary": summary, "log": log}, indent=1))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("data", help="render desk scenes and cache crops")
    a.add_argument("--out", type=Path, required=True)
    a.add_argument("--scenes", type=int, default=2500)
    a.add_argument("--seed", type=int, default=1)
    a.add_argument("--shape", default="240,320", help="scene size H,W px (>= 224 each)")
    a.add_argument("--crops", type=int, default=1, help="224 x 224 crops per scene")
    b = sub.add_parser("train", help="train, export to ONNX, check with cv2.dnn")
    b.add_argument("--data", type=Path, required=True)
    b.add_argument("--val", type=Path, required=True)
    b.add_argument("--out", type=Path, required=True)
    b.add_argument("--minutes", type=float, default=45.0)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--batch", type=int, default=16)
    b.add_argument("--lr", type=float, default=4e-3)
    b.add_argument("--arch", default="u3", help="network (seg_model.ARCHS): u3 or lite")
    b.add_argument(
        "--cells", action="store_true", help="export without the last depth-to-space (see cells)"
    )
    c = sub.add_parser("cells", help="drop an exported network's last depth-to-space")
    c.add_argument("src", type=Path)
    c.add_argument("out", type=Path)
    args = ap.parse_args(argv)
    if args.cmd == "data":
        shape = tuple(int(v) for v in args.shape.split(","))
        make_data(args.out, args.scenes, args.seed, shape, args.crops)  # type: ignore[arg-type]
    elif args.cmd == "cells":
        print(f"wrote {args.out}: max |logit difference| {to_cells(args.src, args.out):.2g}")
    else:
        train(
            args.data,
            args.val,
            args.out,
            args.minutes,
            args.seed,
            args.batch,
            args.lr,
            args.arch,
            args.cells,
        )


if __name__ == "__main__":
    main()
