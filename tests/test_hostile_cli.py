"""Hostile input, generated from the CLI itself: every flag of every subcommand (read from
the argparse parser) and every key of a configuration file (read from the configuration's
schema, ``config_doc.sections()``) with wrong types, empty, negative, huge, NaN and inf
values. Each must give one ``shapeservo: error:`` line, exit status 2, no traceback and
nothing written, before any work. A flag or key added later is covered without editing this
file: if one of these values is legitimately accepted by a new flag, add it to
:data:`ACCEPTED` with the reason.

The CLI runs in-process (``cli.main(argv)``) with every entry point of real work replaced by
a function that raises :class:`_Work`; a few checks run the console script in a subprocess.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import types
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from shapeservo.cli import build_parser, main
from shapeservo.errors import ConfigError


class _Work(Exception):
    """Raised where real work would start: the inputs were accepted."""


def _work(*a: object, **k: object) -> None:
    raise _Work


#: Entry points of the work each subcommand does, ``module: attribute``.
WORK = [
    ("shapeservo.episode.run", "run_configured"),
    ("shapeservo.episode.run", "compile_phase"),
    ("shapeservo.bench.driver", "_run_bench"),
    ("shapeservo.perf.control", "perf_control"),
    ("shapeservo.perf.world", "perf_world"),
    ("shapeservo.perf.scenes", "perf_scenes"),
    ("shapeservo.perf.multi", "perf_multi"),
    ("shapeservo.perf.frame", "perf_frame"),
    ("shapeservo.perf.perception", "perf_perception"),
    ("shapeservo.perf.episode", "perf_episode"),
    ("shapeservo.report.figures", "saturation_figure"),
    ("shapeservo.perception.config", "PerceptionConfig.make_tracker"),  # track's frames
    ("shapeservo.perception.config", "learn_colour_range"),
    ("shapeservo.episode.replay", "replay"),
]

#: Destinations of options that name a file or folder: any name is a valid one, so only
#: empty, unwritable and NUL-holding names are hostile there.
PATH_DESTS = {"out", "json", "config", "preview", "record"}

#: Values every option that takes a number or a word is given.
HOSTILE = [
    "",
    " ",
    "-1",
    "0",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "99999999999999999999999999",
    "x",
    "1" * 400,
    "a\x00b",
    "true",
]
HOSTILE_PATHS = ["", " ", "/proc/shapeservo/x", "a\x00b"]

#: (subcommand, option) -> hostile values it legitimately accepts, with the reason.
ACCEPTED: dict[tuple[str, str], set[str]] = {
    # a timing run of 0 steps skips the micro-benchmark (documented)
    ("bench", "--timing-steps"): {"0"},
    # 0 is a seed, and --target-seed takes any seed
    ("run", "--seed"): {"0"},
    ("bench", "--target-seed"): {"0"},
    # --seeds 0 is the default list; the reset noise 0 is "none"
    ("bench", "--seeds"): {"0"},
    ("perf", "--seeds"): {"0"},
    ("bench", "--reset-noise"): {"0"},
    # a replay that must match exactly
    ("replay", "--tolerance"): {"0"},
}

#: Positional arguments and required options of each subcommand's valid command line.
#: ``{tmp}`` is the test's folder.
BASE_VALUES = {
    "source": "{tmp}/frames",
    "image": "{tmp}/frames/000.png",
    "--roi": "0,0,4,4",
}
BASE_OUT = {"figure": "{tmp}/fig.png", "perception calibrate": "{tmp}/cal.toml"}
#: Options a subcommand's valid line needs although argparse does not require them.
BASE_EXTRA = {"perception calibrate": ["--roi", "0,0,4,4"]}


def _subcommands(
    parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()
) -> Iterator[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield prefix, parser
        return
    for name, sub in subs[0].choices.items():
        yield from _subcommands(sub, (*prefix, name))


def _options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [
        a
        for a in parser._actions
        if a.option_strings
        and a.nargs != 0
        and not isinstance(a, argparse._HelpAction | argparse._VersionAction)
    ]


def _base(path: tuple[str, ...], parser: argparse.ArgumentParser, tmp: Path) -> list[str]:
    """A command line of ``path`` that the CLI accepts (it reaches the work)."""
    name = " ".join(path)
    argv = list(path)
    for a in parser._actions:
        if a.option_strings or isinstance(a, argparse._HelpAction):
            continue
        value = next(iter(a.choices)) if a.choices else BASE_VALUES.get(a.dest, "x")
        argv.append(str(value))
    for a in _options(parser):
        if a.required:
            flag = a.option_strings[0]
            if a.dest == "out":
                value = BASE_OUT.get(name, "{tmp}/out")
            else:
                value = BASE_VALUES.get(flag, "x")
            argv += [flag, value]
    argv += BASE_EXTRA.get(name, [])
    return [v.format(tmp=tmp) for v in argv]


def _with(argv: list[str], flag: str, value: str) -> list[str]:
    """``argv`` with ``flag`` set to ``value`` (replacing a required one)."""
    if flag in argv:
        i = argv.index(flag)
        return [*argv[:i], flag, value, *argv[i + 2 :]]
    return [*argv, flag, value]


def _cases() -> list[tuple[tuple[str, ...], str, str]]:
    out = []
    for path, parser in _subcommands(build_parser()):
        for a in _options(parser):
            flag = (
                a.option_strings[-1]
                if a.option_strings[-1].startswith("--")
                else a.option_strings[0]
            )
            values = HOSTILE_PATHS if a.dest in PATH_DESTS else HOSTILE
            accepted = ACCEPTED.get((" ".join(path), flag), set())
            out += [(path, flag, v) for v in values if v not in accepted]
    return out


@pytest.fixture
def sandbox(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A working folder with a few frames; the work is replaced by :class:`_Work`."""
    import importlib

    import imageio.v3 as iio

    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(2):
        iio.imwrite(frames / f"{i:03d}.png", np.full((24, 32, 3), 100, np.uint8))
    for module, attr in WORK:
        owner: Any = importlib.import_module(module)
        *path, name = attr.split(".")
        for part in path:
            owner = getattr(owner, part)
        monkeypatch.setattr(owner, name, _work)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _listing(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def _outcome(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[Any, str]:
    try:
        code: Any = main(argv)
    except SystemExit as exc:
        code = exc.code
    except _Work:
        code = "work"
    except Exception as exc:  # a crash: reported with the others
        code = f"crash {type(exc).__name__}: {exc}"
    return code, capsys.readouterr().err


def test_every_subcommand_has_a_valid_command_line(sandbox: Path, capsys) -> None:
    """The base lines are accepted, so a refusal below is the hostile value's."""
    for path, parser in _subcommands(build_parser()):
        before = _listing(sandbox)
        code, err = _outcome(_base(path, parser, sandbox), capsys)
        assert code in ("work", 0), (path, err)
        for p in _listing(sandbox) - before:  # a run claims its folder: clear it
            target = sandbox / p
            if target.is_file():
                target.unlink()
        for p in sorted(_listing(sandbox) - before, reverse=True):
            (sandbox / p).rmdir()


def _assert_one_clean_line(code: Any, err: str, what: object) -> None:
    assert code == 2, f"{what}: accepted (exit {code!r}); {err}"
    assert "Traceback" not in err, (what, err)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("shapeservo: error: "), (what, err)
    assert len(lines[0]) <= 400, (what, len(lines[0]))


def test_every_flag_refuses_hostile_values(sandbox: Path, capsys) -> None:
    parsers = dict(_subcommands(build_parser()))
    cases = _cases()
    assert len(cases) > 200  # the parser was read
    failures = []
    for path, flag, value in cases:
        argv = _with(_base(path, parsers[path], sandbox), flag, value)
        before = _listing(sandbox)
        code, err = _outcome(argv, capsys)
        try:
            _assert_one_clean_line(code, err, (path, flag, value))
            assert _listing(sandbox) == before, f"{(path, flag, value)} wrote files"
        except AssertionError as exc:
            failures.append(str(exc).splitlines()[0][:300])
    assert not failures, f"{len(failures)} of {len(cases)}:\n" + "\n".join(failures)


def test_an_option_given_twice_is_refused(sandbox: Path, capsys) -> None:
    code, err = _outcome(["run", "--disturbance", "noise=1", "--disturbance", "delay=2"], capsys)
    _assert_one_clean_line(code, err, "twice")
    assert "--disturbance is given twice" in err


# ------------------------------------------------------------------- configuration keys
def _kind(hint: Any) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        return _kind(rest[0]) if len(rest) == 1 else "union"
    if origin is typing.Literal:
        return "literal"
    if origin in (tuple, list):
        return "list"
    return {bool: "bool", int: "int", float: "float", str: "str"}.get(hint, "other")


#: Values of the wrong type (or out of every range) for each kind of key.
WRONG: dict[str, list[Any]] = {
    "bool": ["false", "yes", "no", 1, 0, None, [], 1.0],
    "int": ["1", 1.5, True, [], {}, 10**30, -(10**30), float("nan")],
    "float": ["1", True, [], {}, float("nan"), 1e308, -1e308, 10**30],
    "str": [1, True, [], {}, "", "   ", 1.5],
    "literal": [1, True, [], "", "nope"],
    "list": ["x", 1, True, {}, [float("nan")] * 3, [1e308] * 3, [[]] * 3],
    "union": [True, [], {}, 1.5, ""],
}
#: A JSON or YAML integer that float() cannot convert (OverflowError), for the file's keys.
HUGE: dict[str, list[Any]] = {"int": [10**400], "float": [10**400]}
#: Keys of the file that a wrong-type value cannot reach (tables of their own kind).
SKIP_KEYS = {"factory"}  # tested below: any string names a factory


def _place(header: str, key: str, value: Any) -> dict[str, Any]:
    parts = header.strip("[]").split(".") if header else []
    inner: Any = {key: value}
    if header.startswith("["):
        inner = [inner]
    for p in reversed(parts):
        inner = {p: inner}
    return inner


def _config_cases() -> list[tuple[str, str, str, Any]]:
    from shapeservo.experiments.config_doc import sections

    out = []
    for sec in sections():
        if sec.header == "world.rod":  # only with the elastica factory
            continue
        hints = typing.get_type_hints(sec.cls)
        for f in dataclasses.fields(sec.cls):
            if f.name in sec.skip or f.name in SKIP_KEYS or f.name.endswith("_params"):
                continue
            kind = _kind(hints[f.name])
            wrong = [*WRONG.get(kind, []), *HUGE.get(kind, [])]
            out += [(sec.header, f.name, kind, v) for v in wrong]
    return out


def test_every_config_key_refuses_wrong_types_and_sizes() -> None:
    from shapeservo.experiments.config import RunConfig

    cases = _config_cases()
    assert len(cases) > 500  # the schema was read
    failures = []
    for header, key, kind, value in cases:
        try:
            RunConfig.from_dict(_place(header, key, value))
        except ConfigError as exc:
            msg = str(exc)
            if "\n" in msg or len(msg) > 300 or key not in msg:
                failures.append(f"{header}.{key} = {value!r}: unclear message {msg[:120]!r}")
        except Exception as exc:  # a crash instead of a ConfigError
            failures.append(f"{header}.{key} = {value!r}: {type(exc).__name__}: {exc}"[:200])
        else:
            failures.append(f"{header}.{key} ({kind}) = {value!r}: accepted"[:200])
    assert not failures, f"{len(failures)} of {len(cases)}:\n" + "\n".join(failures)


@pytest.mark.parametrize("fmt", ["json", "toml", "yaml"])
def test_config_files_with_wrong_types_are_one_line_before_any_work(
    fmt: str, sandbox: Path, capsys
) -> None:
    """One wrong value per key kind, through every file format and the CLI."""
    pytest.importorskip("yaml") if fmt == "yaml" else None
    samples = {
        "json": [{"loop": {"explore": "no"}}, {"seed": 1.5}, {"world": {"cable": {"length": "1"}}}],
        "toml": [
            '[loop]\nperfect_perception = "false"\n',
            "loop = 5\n",
            "[loop]\nduration = nan\n",
        ],
        "yaml": ["loop:\n  explore: no\n", "loop:\n  perfect_perception: yes\n", "seed: off\n"],
    }[fmt]
    for i, sample in enumerate(samples):
        path = sandbox / f"c{i}.{fmt}"
        path.write_text(sample if isinstance(sample, str) else json.dumps(sample))
        before = _listing(sandbox)
        for command in (["run"], ["bench", "--targets", "1"]):
            code, err = _outcome([*command, "--config", str(path), "--out", "o"], capsys)
            _assert_one_clean_line(code, err, (fmt, sample))
            assert _listing(sandbox) == before


# ------------------------------------------------------------ what else the user sees
def test_a_closed_pipe_ends_quietly(tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("shapeservo")
    if not exe.exists():
        pytest.skip("console script not installed beside the interpreter")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    res = subprocess.run(
        ["bash", "-c", f"set -o pipefail; '{exe}' config reference | head -n 1"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env=env,
    )
    assert res.stdout.startswith("# Run configuration reference")
    assert res.stderr == "", res.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_bad_flag_through_the_console_script_is_one_line(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    res = subprocess.run(
        [sys.executable, "-m", "shapeservo.cli", "track", "v.mp4", "--out", "o", "--fps", "0"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env=env,
    )
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.count("\n") == 1 and "--fps: must be a positive number" in res.stderr
    assert list(tmp_path.iterdir()) == []


def test_mujoco_writes_no_log_into_the_working_folder(tmp_path: Path, monkeypatch) -> None:
    import mujoco

    import shapeservo.sim.world  # noqa: F401 - quiets MuJoCo's log on import

    monkeypatch.chdir(tmp_path)
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    data = mujoco.MjData(model)
    data.qvel[:] = np.nan  # MuJoCo warns: unstable simulation
    mujoco.mj_step(model, data)
    assert data.warning[mujoco.mjtWarning.mjWARN_BADQVEL].number > 0
    assert list(tmp_path.iterdir()) == []


def test_only_own_warnings_are_shown_as_one_line(capsys) -> None:
    import warnings

    import shapeservo
    from shapeservo.cli import _own_warnings_only

    ours = str(Path(shapeservo.__file__).parent / "episode" / "assemble.py")
    with _own_warnings_only():
        warnings.warn_explicit("cache entry ignored\n(damaged)", RuntimeWarning, ours, 1)
        warnings.warn_explicit("cache entry ignored\n(damaged)", RuntimeWarning, ours, 1)
        warnings.warn_explicit("invalid value encountered in divide", RuntimeWarning, ours, 2)
        warnings.warn_explicit("some library's deprecation", DeprecationWarning, "/lib/x.py", 3)
        np.log(np.zeros(1))  # numpy's own floating-point warning
    err = capsys.readouterr().err
    assert err == "shapeservo: warning: cache entry ignored (damaged)\n"


def _param_cases() -> list[tuple[str, str, str, Any]]:
    """Every parameter of the default controller's config and of its estimator."""
    import inspect

    from shapeservo.experiments.config import RunConfig

    run = RunConfig()
    ctl = __import__("shapeservo.control", fromlist=["make_controller"]).make_controller(
        run.controller,
        n_features=6,
        n_joints=6,
        dt=1 / 30,
        u_min=(-0.1,) * 6,
        u_max=(0.1,) * 6,
        estimator=run.estimator_name,
    )
    set_by_the_run = {"u_min", "u_max", "dt", "n_features", "n_joints", "self"}
    out = []
    hints = typing.get_type_hints(type(ctl.config))
    for f in dataclasses.fields(ctl.config):
        if f.name not in set_by_the_run:
            out += [
                ("controller_params", f.name, _kind(hints[f.name]), v)
                for v in WRONG.get(_kind(hints[f.name]), [])
            ]
    init = type(ctl.estimator).__init__
    hints = typing.get_type_hints(init)
    for name in inspect.signature(init).parameters:
        if name not in set_by_the_run and name in hints:
            kind = _kind(hints[name])
            out += [("estimator_params", name, kind, v) for v in WRONG.get(kind, [])]
    return out


def test_a_number_too_large_for_a_float_is_refused_not_an_overflow() -> None:
    from shapeservo._validate import check_positive
    from shapeservo.experiments.config import RunConfig

    with pytest.raises(ConfigError, match="x must be finite and > 0"):
        check_positive(10**400, "x")
    with pytest.raises(ConfigError, match="k1 must be finite"):
        RunConfig.from_dict({"controller_params": {"k1": 10**400}})


def test_every_controller_and_estimator_parameter_refuses_wrong_types() -> None:
    from shapeservo.experiments.config import RunConfig

    cases = _param_cases()
    assert len(cases) > 50  # the parameters were read
    failures = []
    for table, key, kind, value in cases:
        try:
            RunConfig.from_dict({table: {key: value}})
        except ConfigError as exc:
            if "\n" in str(exc) or len(str(exc)) > 300:
                failures.append(f"{table}.{key} = {value!r}: unclear message")
        except Exception as exc:
            failures.append(f"{table}.{key} = {value!r}: {type(exc).__name__}: {exc}"[:200])
        else:
            failures.append(f"{table}.{key} ({kind}) = {value!r}: accepted"[:200])
    assert not failures, f"{len(failures)} of {len(cases)}:\n" + "\n".join(failures)


def test_sigterm_ends_like_ctrl_c(tmp_path: Path, monkeypatch, capsys) -> None:
    import signal

    import shapeservo.report.figures as figures

    def killed(out: Path) -> Path:
        os.kill(os.getpid(), signal.SIGTERM)
        raise AssertionError("SIGTERM did not stop the command")

    monkeypatch.setattr(figures, "saturation_figure", killed)
    before = signal.getsignal(signal.SIGTERM)
    assert main(["figure", "saturation", "--out", str(tmp_path / "f.png")]) == 143
    assert capsys.readouterr().err == "shapeservo: terminated\n"
    assert signal.getsignal(signal.SIGTERM) == before  # the process's handler comes back
