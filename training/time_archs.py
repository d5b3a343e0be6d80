"""Time candidate networks for the learned segmenter with random weights, before training any.

Each candidate of :func:`seg_model.CableNet` is exported to ONNX (random weights, batch-norm
statistics drawn away from the identity) and timed through the segmenter's own path
(``LearnedSegmenter(model)(rgb)``: the input built, ``cv2.dnn`` forward, the depth-to-space
where the network leaves it to the caller, the threshold) on
640 x 480 desk scenes, one pinned core (``cv2.setNumThreads(1)``), thread CPU time, the
candidates and the shipped network called **in turn** (one frame each, round after round),
so a shared machine's load falls on all alike. The timing runs in a process of its own that
imports no PyTorch. Needs the ``train`` extra::

    PYTHONPATH=src python training/time_archs.py --runs 48
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: name -> options of CableNet (``seg_model.make("u3", **options)``)
CANDIDATES: dict[str, dict] = {
    "u3 (shipped first)": {},
    "u3, first conv 2x2/2": {"s1_k": 2},
    "u3, depthwise decoder": {"dec": "dw"},
    "s2d4 input, depthwise decoder": {"inp": "s2d4", "dec": "dw"},
    "s2d4, separable H/8 (c2 24), dw decoder": {"inp": "s2d4", "dec": "dw", "s8": "sep"},
    "s2d4, separable H/8 (c2 32), dw decoder": {
        "inp": "s2d4",
        "dec": "dw",
        "s8": "sep",
        "c2": 32,
    },
    "... + skip as add (c2 24)": {"inp": "s2d4", "dec": "dw", "s8": "sep", "skip": "add"},
    "... + skip as add (c2 32)": {
        "inp": "s2d4",
        "dec": "dw",
        "s8": "sep",
        "c2": 32,
        "skip": "add",
    },
    "lite (+ separable step down, c2 32)": {"arch": "lite"},
    "lite, depth-to-space by cv2.merge (--cells)": {"arch": "lite", "shuffle": False},
    "lite, c2 48": {"arch": "lite", "c2": 48},
    "lite, the u3 input and first conv (--cells)": {
        "arch": "lite",
        "inp": "s2d2",
        "shuffle": False,
    },
    "lite, c1 24 (--cells)": {"arch": "lite", "c1": 24, "shuffle": False},
    "lite, no decoder conv": {"arch": "lite", "dec": "none"},
}


def export(out_dir: Path) -> list[dict]:
    import warnings

    import torch
    from torch import nn

    sys.path.insert(0, str(Path(__file__).parent))
    from seg_model import export_onnx, make

    warnings.filterwarnings("ignore")
    torch.manual_seed(0)
    rows = []
    for i, (name, opts) in enumerate(CANDIDATES.items()):
        opts = dict(opts)
        model = make(opts.pop("arch", "u3"), **opts).eval()
        for m in model.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.running_var.uniform_(0.5, 2.0)
                m.running_mean.uniform_(-0.1, 0.1)
        b = 4 if model.inp == "s2d4" else 2
        x = torch.rand(1, 3 * b * b, 480 // b, 640 // b)
        macs = [0]

        def count(mod, _inp, out, macs=macs):
            k = mod.kernel_size[0] * mod.kernel_size[1] * mod.in_channels // mod.groups
            macs[0] += out.numel() * k

        hooks = [
            m.register_forward_hook(count) for m in model.modules() if isinstance(m, nn.Conv2d)
        ]
        path = out_dir / f"c{i}.onnx"
        with torch.no_grad():
            model(x)
            for h in hooks:
                h.remove()
            export_onnx(model, x, str(path), b)
        n_par = sum(p.numel() for p in model.parameters())
        rows.append({"network": name, "path": str(path), "Mmac": macs[0] / 1e6, "weights": n_par})
    return rows


def time_models(paths: list[str], runs: int) -> list[float]:
    """Median thread CPU ms of ``LearnedSegmenter(p)(rgb)`` per path, called in turn."""
    import numpy as np

    from shapeservo.perception import LearnedSegmenter
    from shapeservo.perception.desk import desk_scene
    from shapeservo.perf.perception import one_core

    restore, _ = one_core()
    rng = np.random.default_rng(0)
    frames = [desk_scene(rng, (480, 640)).rgb for _ in range(4)]
    segs = [LearnedSegmenter(p) for p in paths]
    for s in segs:
        s(frames[0])
    ms: list[list[float]] = [[] for _ in segs]
    for r in range(runs):
        for s, t in zip(segs, ms, strict=True):
            c0 = time.thread_time()
            s(frames[r % len(frames)])
            t.append(1e3 * (time.thread_time() - c0))
    restore()
    return [float(np.median(t)) for t in ms]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=48, help="calls of each network")
    ap.add_argument("--out", type=Path, default=None, help="write the rows (JSON)")
    ap.add_argument("--time", nargs="+", help=argparse.SUPPRESS)  # the torch-free child
    args = ap.parse_args(argv)
    if args.time:
        print(json.dumps(time_models(args.time, args.runs)))
        return
    from shapeservo.perception.learned import DEFAULT_MODEL

    with tempfile.TemporaryDirectory() as tmp:
        rows = export(Path(tmp))
        rows.append({"network": "shipped file", "path": str(DEFAULT_MODEL), "Mmac": None})
        cmd = [sys.executable, __file__, "--runs", str(args.runs), "--time"]
        child = subprocess.run(
            cmd + [r["path"] for r in rows], capture_output=True, text=True, check=True
        )
        times = json.loads(child.stdout.strip().splitlines()[-1])
    base = times[-1]
    print(f"{'network':46s} {'M mult-adds':>11s} {'weights':>7s} {'ms':>6s} {'speed-up':>8s}")
    for r, t in zip(rows, times, strict=True):
        r.pop("path")
        r |= {"ms": t, "speed-up vs shipped": base / t}
        mac = "" if r["Mmac"] is None else f"{r['Mmac']:.0f}"
        print(f"{r['network']:46s} {mac:>11s} {r.get('weights', ''):>7} {t:6.2f} {base / t:8.2f}")
    print(f"{args.runs} calls each, one pinned core, load average {os.getloadavg()[0]:.1f}")
    if args.out is not None:
        args.out.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
