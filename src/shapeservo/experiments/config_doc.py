"""The run configuration's key reference and commented template, generated from the code.

Both are built from the configuration dataclasses themselves (their fields, the defaults of
:class:`~shapeservo.experiments.config.RunConfig` and the ``Attributes``/``Parameters``
sections of their docstrings), so they cannot drift from what :func:`load_config` accepts:
``docs/config.md`` is :func:`reference_markdown` and ``examples/run.toml`` is
:func:`template_toml`; a test compares the files with the generated text. Regenerate with::

    shapeservo config reference --out docs/config.md
    shapeservo config template --out examples/run.toml
"""

from __future__ import annotations

import dataclasses
import math
import re
import textwrap
from collections.abc import Iterator
from typing import Any

from shapeservo.experiments.config import (
    DEFAULT_CONTROLLER_PARAMS,
    DEFAULT_ESTIMATOR_PARAMS,
    RunConfig,
)
from shapeservo.experiments.scenario import Scenario
from shapeservo.loop import LoopConfig
from shapeservo.perception.centreline import ExtractorConfig
from shapeservo.perception.config import PerceptionConfig
from shapeservo.sim.config import (
    CableConfig,
    CameraConfig,
    CameraMoveConfig,
    OccluderConfig,
    WorldConfig,
)
from shapeservo.sim.depth_sensor import DepthSensorConfig
from shapeservo.sim.elastica_world import RodConfig

__all__ = ["field_docs", "reference_markdown", "sections", "template_toml"]

_ENTRY = re.compile(r"^(?P<names>[A-Za-z_][\w, ]*?)\s*:\s*(?P<type>.*)$")


def field_docs(cls: type) -> dict[str, tuple[str, str]]:
    """``field -> (type, description)`` from the ``Attributes`` or ``Parameters`` section of
    ``cls``'s numpy-style docstring (an entry ``a, b : type`` documents both fields)."""
    doc = textwrap.dedent("\n".join((cls.__doc__ or "").splitlines()[1:]))
    lines = doc.splitlines()
    out: dict[str, tuple[str, str]] = {}
    start = next(
        (
            i + 2
            for i, ln in enumerate(lines[:-1])
            if ln.strip() in ("Attributes", "Parameters") and set(lines[i + 1].strip()) == {"-"}
        ),
        None,
    )
    if start is None:
        return out
    names: list[str] = []
    typ, desc = "", []

    def flush() -> None:
        text = " ".join(" ".join(desc).split())
        for n in names:
            out[n] = (typ, text)

    for ln in lines[start:]:
        if ln and not ln[0].isspace():
            m = _ENTRY.match(ln)
            if m is None:  # the next section
                break
            flush()
            names = [n.strip() for n in m["names"].split(",")]
            typ, desc = m["type"].strip(), []
        elif ln.strip():
            desc.append(ln.strip())
    flush()
    return out


@dataclasses.dataclass(frozen=True)
class Section:
    """One table of the configuration file: its TOML header, class and default values."""

    header: str  # "" (top level), "loop", "world", "world.cable", "[world.cameras]" ...
    cls: type
    defaults: dict[str, Any]
    skip: tuple[str, ...] = ()  # fields documented in a section of their own
    example_only: bool = False  # an array of tables that is empty by default
    note: str = ""  # what an example-only table is, instead of "an array of tables"
    continues: bool = False  # more keys of the previous section's table (no new header)

    @property
    def title(self) -> str:
        """The header as written in a TOML file."""
        if not self.header:
            return "top level"
        return f"[{self.header}]"


@dataclasses.dataclass(frozen=True)
class WorldSource:
    """Where the world comes from (shapeservo.worlds, docs/world.md).

    Attributes
    ----------
    factory : str
        ``mujoco`` (the built-in MuJoCo cable), ``elastica`` (a PyElastica Cosserat rod,
        ``pip install "shapeservo[elastica]"``) or ``"package.module:callable"``. A scene
        factory gets the keys below as its scene and any other key of ``[world]`` as a
        keyword argument; any other factory gets the whole table as keyword arguments.
        ``--world`` on the command line.
    """

    factory: str = "mujoco"


def sections() -> list[Section]:
    """The sections of a run configuration, in file order, with the defaults of a run."""
    run = RunConfig()
    world = run.world.to_dict()
    top = {f.name: getattr(run, f.name) for f in dataclasses.fields(RunConfig)}
    return [
        Section(
            "",
            RunConfig,
            top,
            skip=(
                "world",
                "world_factory",
                "world_params",
                "loop",
                "disturbance",
                "perception",
                "depth_sensor",
            ),
        ),
        Section("loop", LoopConfig, dataclasses.asdict(run.loop)),
        Section(
            "perception",
            PerceptionConfig,
            {f.name: getattr(run.perception, f.name) for f in dataclasses.fields(PerceptionConfig)},
            skip=("extractor",),
        ),
        Section(
            "perception",
            ExtractorConfig,
            dataclasses.asdict(run.perception.extractor),
            continues=True,
        ),
        Section("world", WorldSource, {"factory": run.world_factory}),
        Section(
            "world",
            WorldConfig,
            world,
            skip=("cable", "cameras", "camera_moves", "occluders"),
            continues=True,
        ),
        Section("world.cable", CableConfig, world["cable"]),
        Section("[world.cameras]", CameraConfig, world["cameras"][0]),
        Section(
            "[world.occluders]",
            OccluderConfig,
            dataclasses.asdict(OccluderConfig()),
            example_only=True,
        ),
        Section(
            "[world.camera_moves]",
            CameraMoveConfig,
            dataclasses.asdict(CameraMoveConfig()),
            example_only=True,
        ),
        Section(
            "world.rod",
            RodConfig,
            dataclasses.asdict(RodConfig()),
            example_only=True,
            note='Only with `factory = "elastica"` (the PyElastica rod): its own settings, '
            "passed to the factory as `rod`; the physics is in `[world.cable]`.",
        ),
        Section("disturbance", Scenario, run.disturbance.to_dict()),
        Section("depth_sensor", DepthSensorConfig, run.depth_sensor.to_dict()),
    ]


def _toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML form for {v!r}")


_ROLE = re.compile(r":(?:class|meth|func|data|mod|attr):`~?([^`]+)`")


def _plain(text: str, md: bool) -> str:
    """Docstring markup -> markdown (``x`` -> `x`) or plain text (for TOML comments)."""
    text = _ROLE.sub(lambda m: ("`{}`" if md else "{}").format(m[1].split(".")[-1]), text)
    return text.replace("``", "`" if md else "")


def _keys(sec: Section) -> Iterator[tuple[str, Any, str, str]]:
    docs = field_docs(sec.cls)
    for f in dataclasses.fields(sec.cls):
        if f.name in sec.skip:
            continue
        typ, desc = docs.get(f.name, ("", ""))
        yield f.name, sec.defaults[f.name], typ, desc


_PARAMS_NOTE = {
    "controller_params": "Keyword arguments of the controller, added to the chosen "
    "controller's defaults (see the end of this page).",
    "estimator_params": "Keyword arguments of the estimator; when given, they replace the "
    "chosen estimator's defaults (see the end of this page).",
    "feature_params": "Keyword arguments of the feature map (see `shapeservo.features`).",
}


def _default_cell(name: str, value: Any) -> str:
    if value is None:
        if name == "estimator":
            return "the controller's"
        if name == "estimator_params":
            return "the estimator's"
        return "none"
    if name in _PARAMS_NOTE:
        return "{}" if not value else f"`{_toml(dict(value))}`"
    return f"`{_toml(value)}`"


def reference_markdown() -> str:
    """``docs/config.md``: every key of a run configuration, its default and meaning."""
    out = [
        "# Run configuration reference",
        "",
        "<!-- generated by `shapeservo config reference --out docs/config.md` from the",
        "configuration dataclasses; do not edit by hand (a test compares the two) -->",
        "",
        "`shapeservo run --config F` and `shapeservo bench --config F` read a TOML (`.toml`),",
        "YAML (`.yaml`, `.yml`, needs PyYAML) or JSON (`.json`) file with the keys below; every",
        "key is optional and unknown keys are errors. The `config.json` that `shapeservo run`",
        "writes into its results folder is such a file: `--config results/run/config.json`",
        "replays the run. A commented template with every key and its default:",
        "[examples/run.toml](../examples/run.toml) (`shapeservo config template`). Command-line",
        "options (`--seed`, `--controller`, `--duration`, ...) override the file.",
        "",
        "Types are strict and checked before any work: a *bool* is `true` or `false` (not",
        '`"false"`, `1` or YAML\'s `yes`/`no`), an *int* a whole number, a *float* a number',
        "(not a string), a string is not empty; every number is at most 1e12 in size, and the",
        "sizes and levels have bounds of their own (`loop.duration` at most 3600 s, velocity",
        "limits within +-10 rad/s, `world.reset_noise` at most 0.5 rad, disturbance noise at",
        "most 100 px, a delay at most 1000 frames, a camera move at most 1 m and 180 degrees,",
        "...; `shapeservo.experiments.config.BOUNDS`). A bad value is one error line naming",
        "the key.",
        "",
        "Defaults are those of `shapeservo run` (the world's velocity limits are the demo",
        "scene's tighter, asymmetric ones).",
    ]
    for sec in sections():
        title = f"{sec.title}, continued" if sec.continues else sec.title
        out += ["", f"## {title}", ""]
        doc = (sec.cls.__doc__ or "").strip().splitlines()[0]
        out += [f"{_plain(doc, md=True)} (`{sec.cls.__module__}.{sec.cls.__name__}`)"]
        if sec.example_only:
            out += [
                "",
                sec.note or "An array of tables, empty by default; each entry takes these keys.",
            ]
        out += ["", "| key | default | meaning |", "| --- | --- | --- |"]
        for name, value, typ, desc in _keys(sec):
            meaning = _PARAMS_NOTE.get(name) or _plain(desc, md=True)
            if typ:
                meaning = f"*{typ}*. {meaning}"
            cell = _default_cell(name, value).replace("|", "\\|")
            out.append(f"| `{name}` | {cell} | {meaning.replace('|', chr(92) + '|')} |")
    out += [
        "",
        "## Default controller and estimator parameters",
        "",
        "`[controller_params]` is added to these, per controller; `[estimator_params]`, when",
        "given, replaces these, per estimator (see `shapeservo.control` and",
        "`shapeservo.estimation` for every parameter).",
        "",
        "| controller | default parameters |",
        "| --- | --- |",
    ]
    out += [f"| `{k}` | `{_toml(dict(v))}` |" for k, v in DEFAULT_CONTROLLER_PARAMS.items()]
    out += ["", "| estimator | default parameters |", "| --- | --- |"]
    out += [f"| `{k}` | `{_toml(dict(v))}` |" for k, v in DEFAULT_ESTIMATOR_PARAMS.items()]
    return "\n".join(out) + "\n"


#: Example values for keys whose default is "none" (commented out in the template).
_EXAMPLES: dict[str, Any] = {
    "lower": [0, 120, 80],
    "upper": [12, 255, 255],
    "background": "empty_scene.png",
    "n_elements": 24,
    "rotational_inertia": 2.0e-5,
}


def _comment(text: str, indent: str = "") -> list[str]:
    return [indent + "# " + ln for ln in textwrap.wrap(text, 92 - len(indent))] if text else []


def template_toml() -> str:
    """``examples/run.toml``: every key with its default, each explained by a comment.

    Loading it gives exactly the defaults of ``shapeservo run``.
    """
    out = [
        "# A run configuration with every key at its default (shapeservo run --config F).",
        "# Generated by `shapeservo config template`; the key reference is docs/config.md.",
        "# Every key is optional: delete what you do not change. Command-line options",
        "# (--seed, --controller, --duration, ...) override the file.",
    ]
    run = RunConfig()
    for sec in sections():
        out.append("")
        if sec.continues:
            out += _comment((sec.cls.__doc__ or "").strip().splitlines()[0])
            pre = ""
        elif sec.header:
            head = f"[{sec.header}]"
            doc = (sec.cls.__doc__ or "").strip().splitlines()[0]
            pre = "# " if sec.example_only else ""
            if sec.example_only:
                out += _comment(sec.note or f"{doc} None by default; uncomment to add one.")
            else:
                out += _comment(doc)
            out.append(pre + head)
        else:
            pre = ""
        last = ""
        for name, value, _typ, desc in _keys(sec):
            if name in _PARAMS_NOTE:
                continue  # tables, written at the end
            if desc != last:  # one comment for fields documented together
                out += _comment(_plain(desc, md=False))
            last = desc
            if value is None:
                alt = _EXAMPLES.get(name, 3.0) if name != "estimator" else run.estimator_name
                out.append(f"# {name} = {_toml(alt)}  (default: none)")
            else:
                out.append(f"{pre}{name} = {_toml(value)}")
        if not sec.header:
            top_end = len(out)
    params = [
        "",
        "# Controller parameters, added to the chosen controller's defaults (docs/config.md).",
        "[controller_params]",
        *[f"# {k} = {_toml(v)}" for k, v in run.resolved_controller_params.items()],
        "",
        "# Estimator parameters: when this table is given, it replaces the estimator's defaults.",
        "# [estimator_params]",
        *[f"# {k} = {_toml(v)}" for k, v in run.resolved_estimator_params.items()],
        "",
        "# Keyword arguments of the feature map (see shapeservo.features).",
        "[feature_params]",
    ]
    out[top_end:top_end] = params  # plain keys first, then these tables, then the sections
    return "\n".join(out) + "\n"
