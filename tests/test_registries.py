"""One registry per pluggable kind: every entry builds, an unknown name is one clear error,
and whatever lists names (CLI choices, defaults, the configuration reference) reads the
registry."""

from __future__ import annotations

import argparse

import cv2
import numpy as np
import pytest

from shapeservo.control import CONTROLLERS, make_controller
from shapeservo.errors import ConfigError
from shapeservo.estimation import ESTIMATORS, make_estimator
from shapeservo.features import FEATURES, make_features
from shapeservo.perception.config import SEGMENTERS, PerceptionConfig
from shapeservo.saturation import SATURATIONS, make_saturation
from shapeservo.worlds import WORLDS, load_factory

LIMITS = {"u_min": (-0.1,) * 6, "u_max": (0.2,) * 6}


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_registered_controller_builds(name: str) -> None:
    ctl = make_controller(name, n_features=4, n_joints=6, dt=1 / 30, **LIMITS)
    assert ctl.label == name
    assert ctl.estimator.name == CONTROLLERS[name][1]  # the registry's default estimator


@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_every_registered_estimator_builds(name: str) -> None:
    est = make_estimator(name, 4, 6, dt=1 / 30)
    assert est.name == name and est.J.shape == (4, 6)


@pytest.mark.parametrize("name", list(FEATURES))
def test_every_registered_feature_map_builds(name: str) -> None:
    fmap = make_features(name)
    n = 32
    c = np.stack([np.linspace(0.0, 100.0, n), np.linspace(0.0, 50.0, n)], axis=1)
    if fmap.three_d:
        c = np.column_stack([c, np.linspace(0.5, 0.6, n)])
    assert fmap(c).shape == (fmap.dim,)


@pytest.mark.parametrize("name", list(SATURATIONS))
def test_every_registered_saturation_builds(name: str) -> None:
    g = make_saturation(name, np.array(LIMITS["u_min"]), np.array(LIMITS["u_max"]))
    u = g(np.full(6, 10.0))
    assert np.all(u <= np.array(LIMITS["u_max"]) + 1e-12)


@pytest.mark.parametrize("name", list(WORLDS))
def test_every_registered_world_resolves_when_its_engine_is_installed(name: str) -> None:
    try:
        factory = load_factory(name)
    except ConfigError as exc:  # an optional engine (PyElastica) that is not installed
        pytest.skip(str(exc))
    assert factory.spec == name
    # a simulated world is built from the scene; a real arm (ur) from its own table
    assert factory.takes_scene == (name != "ur")


@pytest.mark.parametrize("name", list(SEGMENTERS))
def test_every_registered_segmenter_builds(name: str, tmp_path) -> None:
    kw: dict[str, object] = {}
    if name == "lab":
        kw.update(lower=(0, 140, 140), upper=(255, 200, 200))
    if name == "background":
        path = tmp_path / "empty.png"
        cv2.imwrite(str(path), np.full((40, 60, 3), 100, np.uint8))
        kw["background"] = str(path)
    seg = PerceptionConfig(segmenter=name, **kw).make_segmenter()
    assert seg(np.full((40, 60, 3), 100, np.uint8)).shape == (40, 60)


@pytest.mark.parametrize(
    ("build", "kind", "names"),
    [
        (
            lambda: make_controller("lqr", n_features=4, n_joints=6, dt=0.1, **LIMITS),
            "controller",
            CONTROLLERS,
        ),
        (lambda: make_estimator("lms", 4, 6, dt=0.1), "estimator", ESTIMATORS),
        (lambda: make_features("spline9"), "feature map", FEATURES),
        (
            lambda: make_saturation("cubic", LIMITS["u_min"], LIMITS["u_max"]),
            "saturation",
            SATURATIONS,
        ),
    ],
)
def test_an_unknown_name_is_one_error_listing_the_registry(build, kind, names) -> None:
    with pytest.raises(ConfigError, match=f"unknown {kind}") as info:
        build()
    assert str(sorted(names)) in str(info.value)


def _choices(parser: argparse.ArgumentParser, command: str, option: str) -> list[str] | str:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    actions = sub.choices[command]._actions
    action = next(a for a in actions if option in a.option_strings or a.dest == option)
    return list(action.choices) if action.choices is not None else action.default


def test_what_lists_names_reads_the_registries() -> None:
    from shapeservo.bench.config import BENCH_CONTROLLER_PARAMS, BENCH_CONTROLLERS, BENCH_ESTIMATORS
    from shapeservo.cli import build_parser
    from shapeservo.experiments.config import DEFAULT_CONTROLLER_PARAMS, DEFAULT_ESTIMATOR_PARAMS
    from shapeservo.experiments.config_doc import reference_markdown

    parser = build_parser()
    assert _choices(parser, "run", "--controller") == sorted(CONTROLLERS)
    assert _choices(parser, "run", "--estimator") == sorted(ESTIMATORS)
    assert _choices(parser, "run", "--features") == sorted(FEATURES)
    assert _choices(parser, "bench", "--controllers") == ",".join(CONTROLLERS)
    assert BENCH_CONTROLLERS == tuple(CONTROLLERS) == tuple(BENCH_CONTROLLER_PARAMS)
    assert {c: e for c, (_, e, _) in CONTROLLERS.items()} == dict(BENCH_ESTIMATORS)
    assert list(DEFAULT_CONTROLLER_PARAMS) == list(CONTROLLERS)
    assert list(DEFAULT_ESTIMATOR_PARAMS) == list(ESTIMATORS)
    ref = reference_markdown()
    assert all(f"| `{name}` |" in ref for name in (*CONTROLLERS, *ESTIMATORS))


def test_every_perf_measurement_resolves_and_the_cli_offers_each() -> None:
    import inspect

    from shapeservo.cli import build_parser
    from shapeservo.perf import MEASUREMENTS, measurement
    from shapeservo.perf.multi import perf_multi

    for key in MEASUREMENTS:
        what, *flags = key.split()
        fn = measurement(what, tuple(flags))
        assert fn.__name__ == MEASUREMENTS[key].split(":")[1]
        assert "json_path" in inspect.signature(fn).parameters
    assert measurement("perception", ("--multi", "--frame")) is perf_multi  # the first one
    assert measurement("control", ("--multi",)).__name__ == "perf_control"  # no such variant
    offered = _choices(build_parser(), "perf", "what")
    assert offered == list(dict.fromkeys(k.split()[0] for k in MEASUREMENTS))
