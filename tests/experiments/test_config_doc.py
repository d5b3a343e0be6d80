"""The configuration reference and template are generated from the code and do not drift."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from shapeservo.experiments.config import RunConfig, load_config
from shapeservo.experiments.config_doc import (
    field_docs,
    reference_markdown,
    sections,
    template_toml,
)

ROOT = Path(__file__).parents[2]
REGEN = "regenerate with: shapeservo config {} --out {}"


def test_docs_config_md_is_the_generated_reference() -> None:
    assert (ROOT / "docs" / "config.md").read_text() == reference_markdown(), REGEN.format(
        "reference", "docs/config.md"
    )


def test_examples_run_toml_is_the_generated_template() -> None:
    assert (ROOT / "examples" / "run.toml").read_text() == template_toml(), REGEN.format(
        "template", "examples/run.toml"
    )


def test_template_holds_every_key_at_its_default() -> None:
    cfg = load_config(ROOT / "examples" / "run.toml")
    assert cfg.to_dict() == RunConfig().to_dict()
    text = template_toml()
    for sec in sections():
        for f in dataclasses.fields(sec.cls):
            if f.name in sec.skip:  # documented in a section of its own
                continue
            if f.name.endswith("_params"):  # a table of its own
                assert f"[{f.name}]" in text, f.name
            else:
                assert f"{f.name} = " in text, (sec.title, f.name)


def test_every_key_is_documented() -> None:
    for sec in sections():
        docs = field_docs(sec.cls)
        for f in dataclasses.fields(sec.cls):
            assert f.name in docs and docs[f.name][1], f"{sec.cls.__name__}.{f.name}"


def test_field_docs_parses_numpy_sections() -> None:
    class Demo:
        """Title.

        Attributes
        ----------
        a, b : float
            Two numbers,
            in m.
        c : str
            A name.

        Notes
        -----
        d : not a field
        """

    docs = field_docs(Demo)
    assert docs == {
        "a": ("float", "Two numbers, in m."),
        "b": ("float", "Two numbers, in m."),
        "c": ("str", "A name."),
    }


def test_a_runs_config_json_replays_it(tmp_path: Path) -> None:
    cfg = RunConfig().with_overrides(
        seed=7, controller="smc-clip", features="points3", loop_duration=4.0
    )
    p = tmp_path / "config.json"
    p.write_text(json.dumps(cfg.to_dict()))  # what write_run_report writes
    again = load_config(p)
    assert json.loads(json.dumps(again.to_dict())) == json.loads(json.dumps(cfg.to_dict()))
    assert again.seed == 7 and again.controller == "smc-clip" and again.loop.duration == 4.0
