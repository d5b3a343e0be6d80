"""``shapeservo run --world ur-sim``: the UR adapter, unchanged, closes the loop end to end."""

from __future__ import annotations

import json

from shapeservo.cli import main


def test_run_on_the_simulated_ur_controller_converges(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    argv = ["run", "--world", "ur-sim", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["world"] == "ur-sim"
    assert summary["converged"] and summary["stopped_by"] == "converged"
    assert summary["final_rms_px"] <= 2.0  # the true error when the world has ground truth
    assert summary["deadline_misses"] == 0  # simulated clock: the CPU's speed does not count
    assert summary["time_to_converge_s"] < 30.0
