"""The chain cable against MuJoCo 3's composite cable: settled shapes, dynamics, speed.

Both cable models of ``CableConfig.model`` are run on the same joint configurations (the
default scene's ``make_targets``, drawn on the composite) and the same velocity command
sequence: for every configuration the world is reset, moved there and settled (``settle_time``,
then still to 0.1 mm), and the projected centrelines (main camera, px) and the 3-D
centrelines (mm) of the two models are compared; the command sequence compares the
centrelines at every control step. Physics speed is the wall time of one ``mj_step``
substep (one pinned core, the best of 5 repeats).

MuJoCo 3 and 4 cannot share a process, and MuJoCo 4 has no composite. So under MuJoCo 3 the
script runs both models and saves the composite's results (``composite.npz`` in ``--out``);
under MuJoCo 4 it runs the chain alone and compares it with that file (``--reference``):

    python benchmarks/cable_models.py --out results/cable_models                # MuJoCo 3
    /path/to/mujoco4/python benchmarks/cable_models.py --out results/cable_models \\
        --reference results/cable_models/composite.npz                          # MuJoCo 4

Prints a table and writes it to ``cable_models-mujoco<version>.md`` and ``.json`` in ``--out``.
"""

from __future__ import annotations

import argparse
import io
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from shapeservo.io import atomic_write_bytes, atomic_write_text, format_table, write_json
from shapeservo.perf.perception import one_core
from shapeservo.sim import CableConfig, CableWorld, WorldConfig
from shapeservo.sim.targets import make_targets

MAJOR = int(mujoco.__version__.split(".")[0])


#: Cables compared: the default (G J = E I, the chain's ball-joint springs alone) and one
#: with half the twist stiffness (the chain's twist actuators at work).
CASES: dict[str, dict[str, float]] = {
    "default cable (GJ = EI)": {},
    "GJ = EI / 2 (G = E / 4)": {"shear_modulus": 2.5e6},
}


def world_config(model: str, **cable: float) -> WorldConfig:
    return WorldConfig(cable=CableConfig(model=model, **cable))


def commands(seed: int, n_steps: int, config: WorldConfig) -> np.ndarray:
    """A smooth random joint-velocity sequence (rad/s) within half the velocity limits."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_steps) * config.dt
    lo, hi = np.array(config.u_min), np.array(config.u_max)
    freq = rng.uniform(0.2, 0.8, size=6)
    phase = rng.uniform(0, 2 * np.pi, size=6)
    s = np.sin(2 * np.pi * freq * t[:, None] + phase)
    return np.where(s >= 0, s * hi, -s * lo) * 0.5


def run_model(
    config: WorldConfig, qs: np.ndarray, cmds: np.ndarray, speed_steps: int
) -> dict[str, Any]:
    """Settled shapes at ``qs``, the trajectory under ``cmds`` and the physics speed."""
    px, p3 = [], []
    with CableWorld(config) as w:
        for q in qs:
            w.reset()
            w.set_joint_positions(q)
            w.wait_until_still(tol=1e-4)
            px.append(w.centreline_px())
            p3.append(w.centreline_3d())
        w.reset()
        home_px = w.centreline_px()
        traj_px, traj_3d = [], []
        for u in cmds:
            w.step(u)
            traj_px.append(w.centreline_px())
            traj_3d.append(w.centreline_3d())
        w.reset()
        restore, _ = one_core()
        try:
            m, d = w.model, w.data
            m.opt.timestep = w.config.timestep
            mujoco.mj_step(m, d)  # warm
            per_step = []
            for _ in range(5):  # the best of 5 repeats: the least disturbed by other load
                t0 = time.perf_counter()
                for _ in range(speed_steps):
                    mujoco.mj_step(m, d)
                per_step.append((time.perf_counter() - t0) / speed_steps)
            ms = min(per_step) * 1e3
        finally:
            restore()
        nv = int(w.model.nv)
    return {
        "px": np.array(px),
        "p3": np.array(p3),
        "home_px": home_px,
        "traj_px": np.array(traj_px),
        "traj_3d": np.array(traj_3d),
        "ms_per_step": ms,
        "nv": nv,
    }


def compare(ref: dict[str, Any], new: dict[str, Any], **label: str) -> dict[str, Any]:
    dpx = np.linalg.norm(ref["px"] - new["px"], axis=2)  # (targets, points)
    d3 = np.linalg.norm(ref["p3"] - new["p3"], axis=2) * 1e3
    dtr = np.linalg.norm(ref["traj_px"] - new["traj_px"], axis=2)
    dtr3 = np.linalg.norm(ref["traj_3d"] - new["traj_3d"], axis=2) * 1e3
    return {
        **label,
        "targets": int(dpx.shape[0]),
        "settled max px": float(dpx.max()),
        "settled rms px": float(np.sqrt(np.mean(dpx**2))),
        "settled max mm": float(d3.max()),
        "home max px": float(np.linalg.norm(ref["home_px"] - new["home_px"], axis=1).max()),
        "dynamic max px": float(dtr.max()),
        "dynamic max mm": float(dtr3.max()),
        "ms/step ref": float(ref["ms_per_step"]),
        "ms/step new": float(new["ms_per_step"]),
    }


def save_npz(path: Path, data: dict[str, Any]) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v) for k, v in data.items()})
    atomic_write_bytes(path, buf.getvalue())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20, help="number of target configurations")
    ap.add_argument("--seed", type=int, default=0, help="seed of the targets and commands")
    ap.add_argument("--dynamic-s", type=float, default=6.0, help="command sequence length (s)")
    ap.add_argument(
        "--speed-steps", type=int, default=2000, help="mj_step calls per timing repeat (5)"
    )
    ap.add_argument("--out", default="results/cable_models")
    ap.add_argument(
        "--reference", default=None, help="composite.npz saved by a MuJoCo 3 run of this script"
    )
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    version = mujoco.__version__
    rows = []
    if args.reference is None:
        if MAJOR >= 4:
            raise SystemExit(
                f"MuJoCo {version} has no composite cable: pass --reference composite.npz "
                "saved by a MuJoCo 3 run of this script"
            )
        targets = make_targets(world_config("composite"), args.n, args.seed)
        qs = np.array([t.q for t in targets])
        cmds = commands(args.seed, round(args.dynamic_s / WorldConfig().dt), WorldConfig())
        refs = {
            case: run_model(world_config("composite", **kw), qs, cmds, args.speed_steps)
            for case, kw in CASES.items()
        }
        saved = {f"{i}/{k}": v for i, r in enumerate(refs.values()) for k, v in r.items()}
        save_npz(out / "composite.npz", {**saved, "qs": qs, "cmds": cmds, "mujoco": version})
        ref_version = version
    else:
        with np.load(args.reference) as f:
            saved = {k: f[k] for k in f.files}
        qs, cmds = saved["qs"], saved["cmds"]
        ref_version = str(saved["mujoco"])
        refs = {
            case: {k.split("/", 1)[1]: v for k, v in saved.items() if k.startswith(f"{i}/")}
            for i, case in enumerate(CASES)
        }
    nv = {}
    for case, kw in CASES.items():
        new = run_model(world_config("chain", **kw), qs, cmds, args.speed_steps)
        nv[case] = new["nv"]
        rows.append(
            compare(refs[case], new, cable=case, chain=f"MuJoCo {version}", composite=ref_version)
        )
    table = format_table(rows)
    header = (
        f"Cable models: {len(qs)} targets (make_targets seed {args.seed}), "
        f"{len(cmds)} control steps of commands; ms/step: composite (ref) and chain (new) "
        "physics substep on one core\n\n"
    )
    print(header + table)
    stem = f"cable_models-mujoco{version}"
    atomic_write_text(out / f"{stem}.md", header + table + "\n")
    write_json(
        out / f"{stem}.json",
        {"rows": rows, "mujoco": version, "reference": ref_version, "nv": nv, "n": len(qs)},
    )


if __name__ == "__main__":
    main()
