"""The ``shapeservo`` command line.

Subcommands::

    shapeservo run        one closed-loop episode on the default scene, with a report
    shapeservo figure     figures of the method (``saturation``: the paper's Fig. 1)
    shapeservo perf       micro-benchmarks: ``control``, ``world``, ``perception``, ``episode``
    shapeservo bench      controllers side by side over many targets
    shapeservo perception calibrate   learn the cable's colour range from a sample image
    shapeservo track      the centreline of every frame of a video, image folder or camera
    shapeservo config     the run configuration: a commented template or the key reference

Every bad input (an unknown option value, an option given twice, a bad configuration file,
an output path that cannot be written, ...) is one ``shapeservo: error: ...`` line on stderr
and exit status 2, reported before any work starts. The user sees only shapeservo's own
messages: its warnings are one ``shapeservo: warning: ...`` line each, third-party warnings
(numpy's floating-point warnings, ...) are not shown, and a closed pipe (``shapeservo ... |
head``) ends the command quietly.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from shapeservo import __version__
from shapeservo.errors import ConfigError, ShapeServoError, one_line, show_own_warnings
from shapeservo.experiments.cli_args import int_in


def _perf(args: argparse.Namespace) -> int:
    from shapeservo.io import check_out_file
    from shapeservo.perf import measurement

    json_path = None if args.json is None else check_out_file(args.json, "--json")
    from shapeservo.bench.config import parse_seeds

    seeds = parse_seeds(args.seeds)  # checked whatever is measured
    _check_real_options(args)
    flags = tuple(f"--{f}" for f in ("real", "scenes", "multi", "frame") if getattr(args, f, None))
    kw: dict[str, Any] = {}
    if args.what == "episode":
        kw["seeds"] = seeds
    scene_kw = {"per_kind": args.per_kind, "seed": args.scene_seed}
    if any(v is not None for v in scene_kw.values()):
        if args.what != "perception" or not args.scenes:
            raise ConfigError("--per-kind and --scene-seed go with perf perception --scenes")
        kw |= {k: v for k, v in scene_kw.items() if v is not None}
    if args.what == "perception" and args.real is not None:
        kw |= {
            "root": args.real,
            "segmenters": tuple(s for s in args.segmenter.split(",") if s),
            "point": args.point,
            "limit": args.limit,
            "every": args.every,
        }
    measurement(args.what, flags)(json_path=json_path, **kw)
    return 0


#: Defaults of the options that go with ``perf perception --real DIR``.
_REAL_DEFAULTS = {"segmenter": "colour,oracle", "limit": None, "every": 1}


def _check_real_options(args: argparse.Namespace) -> None:
    """``--real DIR`` is for ``perf perception``; ``--segmenter``, ``--limit`` and
    ``--every`` go with it (refused alone rather than ignored). The values themselves were
    checked by the parser (:func:`_real_dir`, :func:`_segmenters`, ``int_in``)."""
    real = getattr(args, "real", None)
    given = [f"--{k}" for k, v in _REAL_DEFAULTS.items() if getattr(args, k, v) != v]
    if real is None:
        if given:
            raise ConfigError(f"{', '.join(given)} go(es) with --real DIR (perf perception)")
        return
    if args.what != "perception":
        raise ConfigError(f"--real is for perf perception, not perf {args.what}")


def _figure(args: argparse.Namespace) -> int:
    from shapeservo.io import check_out_file

    out = check_out_file(args.out, "--out")
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in FIGURE_FORMATS:
        raise ConfigError(
            f"--out {args.out!r}: the file must end in one of "
            f"{', '.join('.' + f for f in FIGURE_FORMATS)}"
        )
    from shapeservo.report.figures import saturation_figure

    out = saturation_figure(out)
    print(f"wrote {out}")
    return 0


#: Image formats of ``shapeservo figure`` (by the file's suffix).
FIGURE_FORMATS = ("png", "pdf", "svg")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one ``shapeservo: error:`` line (exit status 2,
    as argparse's), not its usage text."""

    def error(self, message: str) -> Any:  # type: ignore[override]
        where = self.prog.removeprefix("shapeservo").strip()
        hint = f"see shapeservo {where + ' ' if where else ''}--help"
        text = one_line(f"{where + ': ' if where else ''}{message} ({hint})")
        print(f"shapeservo: error: {text}", file=sys.stderr)
        raise SystemExit(2)


@functools.cache
def _once_class(cls: type) -> type:
    def __call__(
        self: Any, parser: Any, namespace: Any, values: Any, option_string: Any = None
    ) -> None:
        seen = namespace.__dict__.setdefault("_options_given", set())
        if self.dest in seen:
            parser.error(f"{option_string or self.dest} is given twice; give it once")
        seen.add(self.dest)
        cls.__call__(self, parser, namespace, values, option_string)

    return type(f"Once{cls.__name__}", (cls,), {"__call__": __call__})


def _refuse_repeats(parser: argparse.ArgumentParser) -> None:
    """Make every option that takes a value refuse to be given twice (the second would
    silently replace the first), in ``parser`` and its subcommands."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in {id(p): p for p in action.choices.values()}.values():
                _refuse_repeats(sub)
        elif (
            action.option_strings
            and action.nargs != 0
            and type(action).__call__ in (argparse._StoreAction.__call__,)
        ):
            action.__class__ = _once_class(type(action))


def _real_dir(text: str) -> str:
    from pathlib import Path

    try:
        ok = bool(text.strip()) and Path(text).is_dir()
    except (OSError, ValueError):  # a name too long, a NUL byte
        ok = False
    if not ok:
        raise argparse.ArgumentTypeError(f"must be an existing folder, got {text[:80]!r}")
    return text


def _segmenters(text: str) -> str:
    for t in text.split(","):
        if t not in ("colour", "oracle", "hsv", "lab", "learned", "learned+colour") and (
            t.count(":") != 1 or not all(x.strip() for x in t.split(":"))
        ):
            raise argparse.ArgumentTypeError(
                f"must be colour, oracle, learned, learned+colour or module:function "
                f"(comma-separated), got {text!r}"
            )
    return text


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the ``shapeservo`` command.

    Each subcommand registers itself on ``sub`` with ``set_defaults(func=handler)``; the
    handler takes the parsed arguments and returns the exit status.
    """
    from shapeservo.perf import MEASUREMENTS

    parser = _Parser(prog="shapeservo", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"shapeservo {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    fig = sub.add_parser("figure", help="draw a figure of the method")
    fig.add_argument("name", choices=["saturation"], help="which figure")
    fig.add_argument("--out", required=True, help="output image file (.png, .pdf, .svg)")
    fig.set_defaults(func=_figure)

    perf = sub.add_parser("perf", help="micro-benchmarks (print a table, optionally write JSON)")
    perf.add_argument("what", choices=list(dict.fromkeys(k.split()[0] for k in MEASUREMENTS)))
    perf.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    perf.add_argument(
        "--frame",
        action="store_true",
        help="perception: whole RGB frames as the loop perceives them, beside the mask alone",
    )
    perf.add_argument(
        "--multi", action="store_true", help="perception: masks of 2-6 cables crossing each other"
    )
    perf.add_argument(
        "--scenes",
        action="store_true",
        help="perception: RGB scenes (texture, distractors, lighting, colours, blur) per type",
    )
    perf.add_argument(
        "--real",
        default=None,
        type=_real_dir,
        metavar="DIR",
        help="perception: the user's path on labelled real photographs in DIR (mBEST's layout)",
    )
    perf.add_argument(
        "--segmenter",
        default="colour,oracle",
        type=_segmenters,
        help="--real: comma-separated segmenters: colour (calibrated on each cable), oracle "
        "(the labels' all-cables mask), learned+colour (the learned mask, the cable picked by "
        "the colour calibrated on it), or a [perception] segmenter name such as learned or "
        "module:function (default colour,oracle)",
    )
    perf.add_argument(
        "--point", action="store_true", help="--real: calibrate on a point instead of a box"
    )
    perf.add_argument(
        "--limit", type=int_in(1, 10**7), default=None, help="--real: at most this many photos"
    )
    perf.add_argument(
        "--every", type=int_in(1, 10**7), default=1, help="--real: every N-th photo only"
    )
    perf.add_argument(
        "--per-kind",
        type=int_in(1, 10**5),
        default=None,
        help="--scenes: scenes per scene type (default 30)",
    )
    perf.add_argument(
        "--scene-seed",
        type=int_in(0, 2**63 - 1),
        default=None,
        help="--scenes: seed of the generated scenes (default 0)",
    )
    perf.add_argument("--seeds", default="0-4", help="episode: target seeds to time (default 0-4)")
    perf.set_defaults(func=_perf)

    from shapeservo.experiments.perception_cli import add_subcommands as add_perception_subcommands

    add_perception_subcommands(sub)

    from shapeservo.experiments.cli import add_subcommands

    add_subcommands(sub)
    _refuse_repeats(parser)
    return parser


def _os_message(exc: OSError) -> str:
    where = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
    why = exc.strerror or str(exc)
    return f"{where}: {why}" if where else why


@contextmanager
def _own_warnings_only() -> Iterator[None]:
    """:func:`show_own_warnings` for the ``with`` block; the previous settings come back."""
    with warnings.catch_warnings():
        show_own_warnings()
        yield


def _quiet_native_libraries() -> None:
    """OpenCV's and FFmpeg's own log lines (printed by C code, e.g. for a file that is not
    a video) stay off the console: shapeservo says what went wrong itself."""
    os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET
    cv2 = sys.modules.get("cv2")
    if cv2 is not None:
        try:
            cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
        except AttributeError:  # pragma: no cover - an OpenCV without the logging module
            pass


def _closed_pipe() -> int:
    """The reader of our output went away (``| head``): stop quietly, as ``cat`` does."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes at exit
    except (OSError, ValueError):
        pass
    return 141  # 128 + SIGPIPE, what a shell reports for a command its pipe closed


class _Terminated(KeyboardInterrupt):
    """SIGTERM, handled as Ctrl-C is (workers stopped, files closed) so that nothing is
    left for Python's resource tracker to warn about."""


@contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum: int, frame: Any) -> None:
        raise _Terminated

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``shapeservo`` console script; returns the exit status.

    0: done; 1: done, but some episodes failed (``bench``), or the episode could not finish
    (``run``: its world raised; one ``shapeservo: error: ...`` line, the results folder
    marked incomplete); 2: bad input or a file that could not be read or written (one
    ``shapeservo: error: ...`` line, no traceback; a bad command line raises
    ``SystemExit(2)`` after that line, as argparse does); 130: interrupted (Ctrl-C); 141:
    the output's pipe was closed (quietly).
    """
    _quiet_native_libraries()
    parser = build_parser()
    if any("\x00" in a for a in argv or ()):  # only in-process: no OS passes a NUL byte
        parser.error("an argument holds a NUL byte")
    args = parser.parse_args(argv)  # a bad command line: one line and exit 2
    status = 2
    with _own_warnings_only(), _terminate_as_interrupt():
        try:
            return int(args.func(args))
        except ShapeServoError as exc:
            msg, status = str(exc), int(getattr(exc, "exit_status", 2))
        except UnicodeError as exc:
            msg = f"cannot decode a file as text: {exc}"
        except BrokenPipeError:
            return _closed_pipe()
        except OSError as exc:
            msg = _os_message(exc)
        except _Terminated:
            print("shapeservo: terminated", file=sys.stderr)
            return 143  # 128 + SIGTERM
        except KeyboardInterrupt:
            print("shapeservo: interrupted", file=sys.stderr)
            return 130
    try:
        print(f"shapeservo: error: {one_line(msg)}", file=sys.stderr)
    except BrokenPipeError:  # pragma: no cover - stderr closed as well
        pass
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
