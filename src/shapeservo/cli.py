"""The ``shapeservo`` command line.

Subcommands::

    shapeservo run        one closed-loop episode on the default scene, with a report
    shapeservo figure     figures of the method (``saturation``: the paper's Fig. 1)
    shapeservo perf       micro-benchmarks: ``control``, ``world``, ``perception``, ``episode``
    shapeservo bench      controllers side by side over many targets
    shapeservo perception calibrate   learn the cable's colour range from a sample image
    shapeservo track      the centreline of every frame of a video, image folder or camera
    shapeservo config     the run configuration: a commented template or the key reference

Every bad input (an unknown option value, a bad configuration file, an output path that
cannot be written, ...) is one ``shapeservo: error: ...`` line on stderr and exit status 2,
reported before any work starts.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Any

from shapeservo import __version__
from shapeservo.errors import ConfigError, ShapeServoError


def _perf(args: argparse.Namespace) -> int:
    from shapeservo.io import check_out_file

    json_path = None if args.json is None else check_out_file(args.json, "--json")
    runners: dict[str, Callable[..., Any]] = {}
    if args.what == "control":
        from shapeservo.perf.control import perf_control

        runners["control"] = perf_control
    elif args.what == "world":
        from shapeservo.perf.world import perf_world

        runners["world"] = perf_world
    elif args.what == "perception" and getattr(args, "real", None):
        from shapeservo.perf.real import perf_real

        segs = tuple(s for s in args.segmenter.split(",") if s)
        runners["perception"] = lambda json_path: perf_real(
            args.real, json_path, segs, point=args.point, limit=args.limit, every=args.every
        )
    elif args.what == "perception" and getattr(args, "scenes", False):
        from shapeservo.perf.scenes import perf_scenes

        runners["perception"] = perf_scenes
    elif args.what == "perception" and getattr(args, "multi", False):
        from shapeservo.perf.multi import perf_multi

        runners["perception"] = perf_multi
    elif args.what == "perception" and getattr(args, "frame", False):
        from shapeservo.perf.frame import perf_frame

        runners["perception"] = perf_frame
    elif args.what == "perception":
        from shapeservo.perf.perception import perf_perception

        runners["perception"] = perf_perception
    elif args.what == "episode":
        from shapeservo.bench.driver import parse_seeds
        from shapeservo.perf.episode import perf_episode

        perf_episode(parse_seeds(args.seeds), json_path=json_path)
        return 0
    runners[args.what](json_path=json_path)
    return 0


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


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the ``shapeservo`` command.

    Each subcommand registers itself on ``sub`` with ``set_defaults(func=handler)``; the
    handler takes the parsed arguments and returns the exit status.
    """
    parser = argparse.ArgumentParser(prog="shapeservo", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"shapeservo {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    fig = sub.add_parser("figure", help="draw a figure of the method")
    fig.add_argument("name", choices=["saturation"], help="which figure")
    fig.add_argument("--out", required=True, help="output image file (.png, .pdf, .svg)")
    fig.set_defaults(func=_figure)

    perf = sub.add_parser("perf", help="micro-benchmarks (print a table, optionally write JSON)")
    perf.add_argument("what", choices=["control", "world", "perception", "episode"])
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
        metavar="DIR",
        help="perception: the user's path on labelled real photographs in DIR (mBEST's layout)",
    )
    perf.add_argument(
        "--segmenter",
        default="colour,oracle",
        help="--real: comma-separated segmenters: colour (calibrated on each cable), oracle "
        "(the labels' all-cables mask), or module:function (default colour,oracle)",
    )
    perf.add_argument(
        "--point", action="store_true", help="--real: calibrate on a point instead of a box"
    )
    perf.add_argument("--limit", type=int, default=None, help="--real: at most this many photos")
    perf.add_argument("--every", type=int, default=1, help="--real: every N-th photo only")
    perf.add_argument("--seeds", default="0-4", help="episode: target seeds to time (default 0-4)")
    perf.set_defaults(func=_perf)

    from shapeservo.experiments.perception_cli import add_subcommands as add_perception_subcommands

    add_perception_subcommands(sub)

    try:
        from shapeservo.experiments.cli import add_subcommands
    except ImportError:  # pragma: no cover - only while the closed loop is being built
        pass
    else:
        add_subcommands(sub)
    return parser


def _os_message(exc: OSError) -> str:
    where = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
    why = exc.strerror or str(exc)
    return f"{where}: {why}" if where else why


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``shapeservo`` console script; returns the exit status.

    0: done; 1: done, but some episodes failed (``bench``); 2: bad input or a file that
    could not be read or written (one ``shapeservo: error: ...`` line, no traceback);
    130: interrupted (Ctrl-C).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ShapeServoError as exc:
        msg = str(exc)
    except UnicodeError as exc:
        msg = f"cannot decode a file as text: {exc}"
    except OSError as exc:
        msg = _os_message(exc)
    except KeyboardInterrupt:
        print("shapeservo: interrupted", file=sys.stderr)
        return 130
    print(f"shapeservo: error: {msg}", file=sys.stderr)
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
