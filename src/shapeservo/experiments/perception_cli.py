"""Subcommands ``shapeservo perception calibrate`` and ``shapeservo track``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from shapeservo.errors import ConfigError
from shapeservo.experiments.cli_args import int_in, number_in


def _ints(text: str, n: int, what: str) -> tuple[int, ...]:
    try:
        v = tuple(int(x) for x in text.split(","))
    except ValueError:
        v = ()
    if len(v) != n:
        raise argparse.ArgumentTypeError(f"{what} must be {n} integers separated by commas")
    return v


def _perception_from(path: str | None) -> Any:
    """The ``[perception]`` section of a run configuration file (defaults without a file)."""
    from shapeservo.perception.config import PerceptionConfig

    if path is None:
        return PerceptionConfig()
    from shapeservo.experiments.config import load_config

    return load_config(path).perception


def _calibrate(args: argparse.Namespace) -> int:
    from shapeservo.io import atomic_write_text, check_out_file
    from shapeservo.perception.calibrate import CalibrationRefused
    from shapeservo.perception.config import learn_colour_range, read_image

    out = check_out_file(args.out, "--out")  # both outputs are checked before any work
    if out.suffix.lower() != ".toml":
        raise ConfigError(f"--out must be a .toml file, got {out.name!r}")
    if args.preview is not None:
        preview = check_out_file(args.preview, "--preview")
        if preview.suffix.lower() != ".png":
            raise ConfigError(f"--preview must be a .png file, got {preview.name!r}")
    if (args.roi is None) == (args.point is None):
        raise ConfigError("give the cable as --roi X,Y,W,H or as --point X,Y (one of them)")
    img = read_image(args.image)
    try:
        lower, upper, rep = learn_colour_range(img, args.roi, args.space, point=args.point)
    except CalibrationRefused as exc:
        if args.preview and exc.candidate is not None:
            space, lo, hi, rep = exc.candidate
            _preview(args.preview, img, _perception_from(None).with_colour(space, lo, hi), rep)
        raise
    space = rep["space"]
    cfg = _perception_from(None).with_colour(space, lower, upper)
    where = (
        f"--roi {','.join(map(str, args.roi))}"
        if args.roi
        else (f"--point {','.join(map(str, args.point))}")
    )
    header = (
        f"# learned by `shapeservo perception calibrate {args.image} {where} --space "
        f"{args.space}`\n"
    )
    atomic_write_text(out, header + cfg.to_toml())
    print(f"{space} range: lower {list(lower)}, upper {list(upper)}")
    print(
        f"cable is {100 * rep['cable_fraction']:.1f} % of the region; {100 * rep['recall']:.1f} "
        f"% of it inside the range; {100 * rep['border_leak']:.1f} % of the background around "
        f"the region and {100 * rep['image_fraction']:.2f} % of the whole image inside the range"
    )
    if args.preview:
        _preview(args.preview, img, cfg, rep)
    print(f"wrote {out} (use it with --config)")
    return 0


def _preview(path: str, img: Any, cfg: Any, rep: dict) -> None:
    """Write the image with what the range keeps in magenta and the region in cyan (PNG)."""
    import cv2
    import numpy as np

    from shapeservo.io import atomic_write_bytes

    m = cfg.make_segmenter()(img)
    vis = img[..., ::-1].copy()
    vis[m] = (0.4 * vis[m] + 0.6 * np.array([255, 0, 255])).astype(np.uint8)
    x, y, w, h = rep["region"]
    cv2.rectangle(vis, (x, y), (x + w - 1, y + h - 1), (255, 255, 0), 1)
    ok, png = cv2.imencode(".png", vis)
    if ok:
        atomic_write_bytes(Path(path), png.tobytes())
        print(f"wrote {path} (what the range keeps in magenta, the region in cyan)")


def _track(args: argparse.Namespace) -> int:
    from contextlib import nullcontext

    from shapeservo.io import check_out_dir_name
    from shapeservo.perception.track import track

    if args.config is None:  # a real camera: the learned segmenter marks any cable colour
        from shapeservo.perception.config import PerceptionConfig

        perception = PerceptionConfig(segmenter="learned")
    else:
        perception = _perception_from(args.config)
    check_out_dir_name(args.out, "--out")  # made by track() once the source opens
    recorder: Any = None
    if args.record is not None:
        from shapeservo.record import BagRecorder
        from shapeservo.ros2bag import check_bag_path

        check_bag_path(args.record)  # before any work
        recorder = BagRecorder(args.record, info={"source": str(args.source)})
    with recorder if recorder is not None else nullcontext():
        table = track(
            args.source,
            Path(args.out),
            perception,
            n_points=args.n_points,
            start_hint=args.start_hint,
            max_frames=args.max_frames,
            fps=args.fps,
            overlay=not args.no_overlay,
            progress=not args.no_progress,
            recorder=recorder,
        )
    n = len(table)
    counts = table["status"].value_counts().to_dict() if n else {}
    usable = int(table["usable"].sum()) if n else 0
    print(
        f"{n} frames, {usable} usable by the controller ({100 * usable / max(n, 1):.0f} %); "
        + ", ".join(f"{k} {v}" for k, v in counts.items())
    )
    if n:
        print(f"perception time median {table['ms'].median():.2f} ms per frame")
    failed = table.loc[table["status"] == "bad_input", "message"] if n else []
    if len(failed):
        why = failed.value_counts()
        print(
            f"shapeservo: warning: {int(why.iloc[0])} of {n} frames: {why.index[0]}",
            file=sys.stderr,
        )
    print(f"results in {args.out}/ (track.csv, centrelines.npz, overlay video)")
    if recorder is not None:
        ms = sorted(recorder.step_ms)
        cost = f"; {ms[len(ms) // 2]:.2f} ms per frame (median)" if ms else ""
        print(f"recorded {len(ms)} frames into {recorder.path}{cost}")
    return 0


def add_subcommands(sub: Any) -> None:
    """Register ``perception`` (``calibrate``) and ``track`` on the CLI's subparsers."""
    p = sub.add_parser("perception", help="set up the camera perception (calibrate colours)")
    psub = p.add_subparsers(dest="perception_command", required=True)
    c = psub.add_parser(
        "calibrate",
        help="learn the cable's colour range from a sample image and a region around the cable",
    )
    c.add_argument("image", help="sample image (PNG, JPEG, ...) with the cable in view")
    where = c.add_mutually_exclusive_group(required=True)
    where.add_argument(
        "--roi",
        default=None,
        type=lambda s: _ints(s, 4, "--roi"),
        metavar="X,Y,W,H",
        help="region (px) holding a stretch of the cable, background on every side",
    )
    where.add_argument(
        "--point",
        default=None,
        type=lambda s: _ints(s, 2, "--point"),
        metavar="X,Y",
        help="instead of --roi: a pixel on the cable (the cable's colour there, in a 61 px window)",
    )
    c.add_argument("--out", required=True, help="configuration file to write (.toml)")
    c.add_argument(
        "--space",
        choices=["auto", "hsv", "lab"],
        default="auto",
        help="colour space (auto: the one separating the cable from its surroundings best)",
    )
    c.add_argument(
        "--preview",
        default=None,
        help="also write the image with what the range keeps (PNG), written even when the "
        "calibration refuses",
    )
    c.set_defaults(func=_calibrate)

    t = sub.add_parser(
        "track", help="the ordered centreline of every frame of a video, image folder or camera"
    )
    t.add_argument(
        "source",
        help="camera index (0, 1, ...), realsense or realsense:SERIAL, video file, folder of "
        "images, ROS 2 bag (.mcap, e.g. from --record) or RealSense recording (.db3, .bag)",
    )
    t.add_argument(
        "--config",
        default=None,
        help="run configuration with a [perception] section (default: the learned segmenter)",
    )
    t.add_argument("--out", required=True, help="results folder")
    t.add_argument(
        "--n-points", type=int_in(4, 1000), default=32, help="points per centreline (4-1000)"
    )
    t.add_argument(
        "--start-hint",
        type=lambda s: _ints(s, 2, "--start-hint"),
        default=None,
        metavar="X,Y",
        help="pixel near the gripper end (orients the first frame)",
    )
    t.add_argument(
        "--max-frames",
        type=int_in(1, 10**8),
        default=None,
        help="stop after this many frames",
    )
    t.add_argument(
        "--fps",
        type=number_in(0.0, 1000.0, low_open=True),
        default=30.0,
        help="frame rate of an image folder (> 0, at most 1000)",
    )
    t.add_argument("--no-overlay", action="store_true", help="do not write the overlay video")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument(
        "--record",
        default=None,
        metavar="FILE.mcap",
        help="also record the frames and centrelines into a ROS 2 bag (MCAP)",
    )
    t.set_defaults(func=_track)
