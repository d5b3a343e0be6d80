"""``shapeservo run``: one closed-loop episode on a scene, with its results folder.

Before any work the results folder is checked (it can be made and written) and claimed: a
run owns its folder, so a folder that holds anything but a previous run's files is refused,
and a previous run's files are replaced only with ``overwrite``; the folder is locked while
the run writes into it. On the first run after an installation (or a source change) the
compiled kernels are built in a phase of their own, announced as such, before the progress
bar starts; the bar's ETA then counts simulated servoing time only.
"""

from __future__ import annotations

import sys
import time
from contextlib import nullcontext
from pathlib import Path
from typing import Any

from tqdm import tqdm

from shapeservo.episode.assemble import run_configured
from shapeservo.errors import ConfigError, EpisodeError, ShapeServoError
from shapeservo.experiments.config import RunConfig
from shapeservo.io import LOCK_NAME, folder_lock, prepare_out_dir
from shapeservo.loop import Episode

__all__ = ["claim_run_folder", "compile_phase", "run"]


def claim_run_folder(out: str | Path, overwrite: bool = False, what: str = "--out") -> Path:
    """Check that ``out`` can hold this run's results; return it as a Path (created).

    Raises :class:`~shapeservo.errors.ConfigError` when the folder cannot be made or written,
    when it holds files that are not a run's (nothing is ever deleted there), or when it
    holds a previous run's files and ``overwrite`` is false.
    """
    from shapeservo.report.run_report import INCOMPLETE, RUN_FILES

    p = prepare_out_dir(out, what)
    names = sorted(x.name for x in p.iterdir() if x.name != LOCK_NAME)
    foreign = [n for n in names if n not in RUN_FILES]
    if foreign:
        shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
        raise ConfigError(
            f"{what} {str(p)!r} holds files that are not a run's ({shown}); a run owns its "
            "folder: choose an empty or new one"
        )
    if INCOMPLETE in names and not overwrite:
        raise ConfigError(
            f"{what} {str(p)!r} holds an incomplete run ({INCOMPLETE}: its report was cut "
            "short, there is no summary.json); pass --overwrite to replace it, or choose "
            "another folder"
        )
    if names and not overwrite:
        raise ConfigError(
            f"{what} {str(p)!r} holds a previous run ({len(names)} files: "
            f"{', '.join(names[:4])}{', ...' if len(names) > 4 else ''}); pass --overwrite "
            "to replace it, or choose another folder"
        )
    return p


def compile_phase(config: RunConfig, say: Any = print) -> float:
    """Compile (or load from numba's cache) every kernel an episode of ``config`` calls.

    Announces the compilation when it is the first run (nothing cached yet); returns the
    wall time spent, s.
    """
    from shapeservo import _jit
    from shapeservo.episode.warmup import warm_up

    t0 = time.perf_counter()
    cold = _jit.uncached_modules()
    if cold:
        say(
            "compiling the numba kernels (first run only: they are cached on disk "
            "afterwards; roughly 10-60 s) ..."
        )
    warm_up(config)
    dt = time.perf_counter() - t0
    if cold:
        say(f"  compiled in {dt:.1f} s")
    return dt


def gain_caps(config: RunConfig, ep: Episode) -> dict[str, float | None]:
    """The caps of the adaptive gains the episode's controller ran with: ``eta1_max`` of the
    SMC, ``eta2_max`` of the paper's Jacobian law (``None``: the part has no cap). Read from
    the controller the configuration builds, so defaults and presets count; a cap the
    controller sized for the episode itself (``robust = "measured"``: logged as its
    ``eta1_max`` diagnostic) is read from the log."""
    from shapeservo.episode import parts

    q = sum(1 for c in ep.log.columns if c.startswith("u_min_"))
    if q == 0 or len(ep.log) == 0:
        return {"eta1": None, "eta2": None}
    row = ep.log.iloc[0]
    lo = [float(row[f"u_min_{j}"]) for j in range(q)]
    hi = [float(row[f"u_max_{j}"]) for j in range(q)]
    n = parts.features(config).dim
    try:
        ctl = parts.controller(config, n, lo, hi, float(ep.summary.get("dt", 1 / 30)))
    except Exception:  # a cap is a drawing aid: never fail the report
        return {"eta1": None, "eta2": None}
    cap1 = getattr(getattr(ctl, "config", None), "eta1_max", None)
    if "eta1_max" in ep.log.columns:  # sized per episode (the SMC's measured robust term)
        cap1 = float(ep.log["eta1_max"].iloc[-1])
    cap2 = getattr(getattr(ctl, "estimator", None), "eta2_max", None)
    return {"eta1": _num(cap1), "eta2": _num(cap2)}


def _num(x: Any) -> float | None:
    return float(x) if isinstance(x, int | float) and not isinstance(x, bool) else None


def _files_to_open(files: dict[str, Path]) -> str:
    from shapeservo.report.run_report import RUN_FILES

    order = {n: i for i, n in enumerate(RUN_FILES)}  # summary.txt first, though written last
    paths = sorted(files.values(), key=lambda f: order.get(f.name, len(order)))
    return "\n".join(f"  {f}" for f in paths)


def run(
    config: RunConfig,
    out: Path | str | None = None,
    progress: bool = True,
    verbose: bool = True,
    overwrite: bool = False,
    record: str | Path | None = None,
) -> Episode:
    """Draw a reachable target, servo the cable to it, write the report to ``out``.

    Parameters
    ----------
    config : RunConfig
        The run (scene, loop, controller, estimator, features, disturbance, seed).
    out : path, optional
        Results folder; nothing is written when ``None``. Checked and claimed before any
        work (see :func:`claim_run_folder`) and locked while the run lasts.
    progress : bool
        Show a progress bar on stderr.
    verbose : bool
        Print what happens, the summary and the files to open.
    overwrite : bool
        Replace a previous run's files in ``out``.
    record : path, optional
        Record the episode into this ROS 2 bag (``FILE.mcap``, see
        :class:`~shapeservo.record.BagRecorder`); checked before any work, replaced with
        ``overwrite``.

    Raises
    ------
    EpisodeError
        When the world raises during the episode: the arm is held, ``out`` holds the
        configuration, the log of the steps that ran and ``INCOMPLETE.txt`` saying why (no
        summary), and the message says so.
    """
    from shapeservo.episode.scenes import EpisodeScenes
    from shapeservo.report.run_report import format_summary, write_run_report

    EpisodeScenes.check(config)  # a scenario the world cannot take: refused before any work
    say = print if verbose else (lambda *a, **k: None)
    wall0 = time.perf_counter()
    if record is not None:
        from shapeservo.ros2bag import check_bag_path

        check_bag_path(record, overwrite)
    outp = None if out is None else claim_run_folder(out, overwrite)
    lock = nullcontext() if outp is None else folder_lock(outp, "shapeservo run")
    with lock:
        say(
            f"controller {config.controller}, estimator {config.estimator_name}, features "
            f"{config.features}, sensing {config.sensing_kind}, target seed {config.seed}"
            + (f", disturbance {config.disturbance.to_dict()}" if config.disturbance.active else "")
        )
        compile_phase(config, say)
        say("drawing a reachable target and exploring the initial Jacobian ...")
        bar: Any = None
        budget = round(config.loop.duration, 2)

        def tick(t: float, err: float) -> None:
            nonlocal bar
            if not progress:
                return
            if bar is None:  # the servoing starts: the ETA counts from here
                bar = tqdm(
                    total=budget,
                    unit="s",
                    desc="servoing (simulated s)",
                    leave=False,
                    file=sys.stderr,
                    bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} s [{elapsed}<{remaining}"
                    "{postfix}]",
                )
            bar.n = round(min(t, config.loop.duration), 2)
            bar.set_postfix_str(f"rms {err:6.2f} px", refresh=False)
            bar.refresh()

        recorder = _recorder(record, config, overwrite)
        try:
            with recorder if recorder is not None else nullcontext():
                ep, _ = run_configured(config, progress=tick, observer=recorder)
                if recorder is not None:
                    recorder.close(stopped_by=ep.summary["stopped_by"])
        except EpisodeError as exc:
            if outp is None:
                raise
            raise _incomplete(exc, outp, config) from exc.__cause__
        finally:
            if bar is not None:
                bar.close()
        ep.summary["total_wall_s"] = time.perf_counter() - wall0
        ep.summary["gain_caps"] = gain_caps(config, ep)
        files = None
        if outp is not None:  # written before the summary is told: it may fail (a full disk)
            files = write_run_report(ep, outp, config.to_dict(), config.loop.converge_px)
        say(f"target: {ep.summary['target_rms_px_from_start']:.1f} px RMS from the start shape")
        say(format_summary(ep.summary, ep.lyapunov))
        if recorder is not None:
            say(_recorded(recorder))
        if files is not None:
            say(f"results in {outp}/; open:\n{_files_to_open(files)}")
    return ep


def _incomplete(exc: EpisodeError, out: Path, config: RunConfig) -> EpisodeError:
    """The results folder of an episode that could not finish, written; the error that
    says so."""
    from shapeservo.report.run_report import INCOMPLETE, write_incomplete_report

    try:
        files = write_incomplete_report(out, exc.log, config.to_dict(), str(exc))
    except ShapeServoError as failed:  # a full disk: both are said
        return EpisodeError(f"{exc}; {failed}", exc.log)
    n = 0 if exc.log is None else len(exc.log)
    kept = f", log.csv of {n} steps" if "log" in files else ""
    return EpisodeError(f"{exc}; the results in {out} are incomplete ({INCOMPLETE}{kept})", exc.log)


def _recorder(record: str | Path | None, config: RunConfig, overwrite: bool) -> Any:
    """The bag recorder of ``run --record`` (``None`` without)."""
    if record is None:
        return None
    from shapeservo import __version__
    from shapeservo.record import BagRecorder

    info = {"config": config.to_dict(), "shapeservo": __version__}
    return BagRecorder(record, info=info, overwrite=overwrite)


def _recorded(recorder: Any) -> str:
    """One line on the recording: where, how many steps, its cost in the loop."""
    from shapeservo.ros2bag import bag_status

    end = bag_status(recorder.path)
    ms = recorder.step_ms
    cost = f", {sorted(ms)[len(ms) // 2]:.2f} ms per step in the loop (median)" if ms else ""
    state = "complete" if end.get("complete") else f"INCOMPLETE ({end.get('reason')})"
    return f"recorded {len(ms)} steps into {recorder.path} ({state}{cost})"
