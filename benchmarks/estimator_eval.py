"""One-step prediction error of the Jacobian estimators, offline, at several frame rates.

Records ``(s, u)`` sequences in the MuJoCo world (the arm moved by seeded random joint
motion within the limits, the cable's true projected centreline at 120 Hz, ``bezier3``
features), then replays them through every estimator at 30, 60 and 120 Hz (the input
averaged over each period), fed clean features and features of centrelines with Gaussian
pixel noise, and prints the relative one-step prediction error
``sqrt(sum ||dt J_hat_k u_k - ds_k||^2 / sum ||ds_k||^2)`` (1.0 = predicting no change),
scored against the *clean* change ``ds_k`` (:func:`shapeservo.estimation.offline.one_step_error`).
Every estimator starts from the same explored ``J0`` (central differences of each joint,
as the loop's exploration) and is told the feature noise measured on still frames, as the
loop tells it. ``sliding-ls`` is the reference: a least-squares fit over the last 2 s.

    python benchmarks/estimator_eval.py --seeds 3 --seconds 20 --out results/estimators

writes ``estimators.md`` (the table) and ``estimators.json`` into ``--out``; the recorded
sequences are kept in ``--out/sequences`` and reused.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from shapeservo.estimation import explore_jacobian, make_estimator
from shapeservo.estimation.offline import one_step_error
from shapeservo.features import make_features
from shapeservo.io import format_table
from shapeservo.polyline import resample

RATE = 120  # Hz of the recording
RATES = (30, 60, 120)

#: label -> (estimator name, parameters); the defaults first
ESTIMATORS: dict[str, tuple[str, dict]] = {
    "paper (default: window=5)": ("paper", {}),
    "paper window=auto": ("paper", {"window": "auto"}),
    "paper window=1": ("paper", {"window": 1}),
    "paper window=5 lambda2=9/s (the default before)": ("paper", {"window": 5, "lambda2": 9.0}),
    "kalman window=auto": ("kalman", {"window": "auto"}),
    "kalman window=1": ("kalman", {"window": 1}),
    "kalman (window=5)": ("kalman", {}),
    "rls (window=5)": ("rls", {}),
    "broyden (window=5)": ("broyden", {}),
    "sliding-ls 2 s": ("sliding-ls", {}),
}


def record(seed: int, seconds: float, n_points: int = 32) -> dict[str, np.ndarray]:
    """One sequence at RATE Hz: true centrelines (n, N, 2) px, inputs (n, q), explored J0."""
    from shapeservo.sim import CableWorld, WorldConfig
    from shapeservo.sim.motion import RandomMotion

    fmap = make_features("bezier3")
    dt = 1.0 / RATE
    with CableWorld(WorldConfig()) as w:
        w.reset()
        lo, hi = w.velocity_limits()

        def apply(u: np.ndarray, sec: float) -> None:
            for _ in range(max(1, round(sec / dt))):
                w.step(u, dt)

        def measure() -> np.ndarray:
            apply(np.zeros(lo.size), 0.3)
            return fmap(resample(w.centreline_px(0), n_points))

        J0 = explore_jacobian(apply, measure, lo, hi)
        apply(np.zeros(lo.size), 0.5)
        motion = RandomMotion(lo, hi, *w.position_limits(), seed=seed, hold=1.0, p_burst=0.1)
        rng = np.random.default_rng(seed)
        C, U = [], []
        for k in range(round(seconds * RATE)):
            C.append(resample(w.centreline_px(0), n_points))
            if k % RATE == 0:  # each second a speed between 3 % and 100 % of the motion's
                scale = 10.0 ** rng.uniform(-1.5, 0.0)
            u = scale * motion(k * dt, w.q)
            if (k // RATE) % 4 == 3:  # one still second in four: stop-and-go, as servoing
                u = np.zeros_like(u)
            U.append(u)
            w.step(u, dt)
    return {"C": np.asarray(C), "U": np.asarray(U), "J0": J0}


def downsample(C: np.ndarray, U: np.ndarray, factor: int) -> tuple[np.ndarray, np.ndarray]:
    """Every ``factor``-th frame; the input averaged over each period."""
    n = (len(U) // factor) * factor
    return C[:n:factor], U[:n].reshape(-1, factor, U.shape[1]).mean(axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="number of recorded sequences")
    ap.add_argument("--seconds", type=float, default=20.0, help="length of each, s")
    ap.add_argument("--noise", default="0,1", help="pixel noise levels (std, px)")
    ap.add_argument("--out", default="results/estimators")
    args = ap.parse_args()
    out = Path(args.out)
    (out / "sequences").mkdir(parents=True, exist_ok=True)
    fmap = make_features("bezier3")
    seqs = []
    for seed in range(args.seeds):
        f = out / "sequences" / f"seed{seed}_{args.seconds:g}s.npz"
        if not f.exists():
            t0 = time.perf_counter()
            np.savez_compressed(f, **record(seed, args.seconds))
            print(f"recorded {f} in {time.perf_counter() - t0:.0f} s", flush=True)
        seqs.append(dict(np.load(f)))
    noises = [float(x) for x in args.noise.split(",")]
    results: dict[str, dict[str, list[float]]] = {}
    for seed, seq in enumerate(seqs):
        rng = np.random.default_rng(1000 + seed)
        for noise in noises:
            C_noisy = seq["C"] + rng.normal(0.0, noise, seq["C"].shape)
            # the noise the loop would measure: the spread of features over still frames
            still = seq["C"][0] + rng.normal(0.0, noise, (20, *seq["C"].shape[1:]))
            sigma = np.std([fmap(c) for c in still], axis=0, ddof=1)
            for rate in RATES:
                C, U = downsample(C_noisy, seq["U"], RATE // rate)
                C0, _ = downsample(seq["C"], seq["U"], RATE // rate)
                S = np.array([fmap(c) for c in C])
                S0 = np.array([fmap(c) for c in C0])
                col = f"{rate} Hz, noise {noise:g} px"
                for label, (name, params) in ESTIMATORS.items():
                    est = make_estimator(
                        name, S.shape[1], U.shape[1], dt=1.0 / rate, feature_noise=sigma, **params
                    )
                    err = one_step_error(est, S, U, seq["J0"], s_true=S0, skip=rate)
                    results.setdefault(label, {}).setdefault(col, []).append(err)
    cols = [f"{r} Hz, noise {n:g} px" for n in noises for r in RATES]
    rows = [
        {"estimator": label, **{c: f"{np.mean(v[c]):.3f}" for c in cols}}
        for label, v in results.items()
    ]
    table = format_table(rows)
    head = (
        f"Relative one-step prediction error (1.0 = predicting no change), mean of {len(seqs)} "
        f"sequences of {args.seconds:g} s; `python benchmarks/estimator_eval.py --seeds "
        f"{args.seeds} --seconds {args.seconds:g}`\n\n"
    )
    print(head + table)
    (out / "estimators.md").write_text(head + table + "\n")
    (out / "estimators.json").write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
