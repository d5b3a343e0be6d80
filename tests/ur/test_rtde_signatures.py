"""The RTDE double and the adapter's protocols match the installed ur-rtde, method by method.

ur-rtde's classes are pybind11 extensions: their signatures are the first line of each
method's docstring (``name(self: cls, arg: type = default, ...) -> ret``), one per
overload. An upstream rename, a new required argument or a changed default fails here.
"""

from __future__ import annotations

import inspect
import re
from typing import Any

import pytest

from shapeservo.sim.rtde_double import RTDEControlDouble, RTDEReceiveDouble
from shapeservo.ur.rtde import RTDEControl, RTDEReceive

rtde_control = pytest.importorskip(
    "rtde_control", reason="ur-rtde is not installed (pip install 'shapeservo[ur]')"
)
rtde_receive = pytest.importorskip("rtde_receive", reason="ur-rtde is not installed")

_SIG = re.compile(r"^(?:\d+\. )?(\w+)\((.*)\) -> (.+)$")


def _split(params: str) -> list[str]:
    """Top-level comma split (types hold brackets: ``list[list[float]]``)."""
    out, depth, cur = [], 0, ""
    for ch in params:
        depth += ch in "[(<"
        depth -= ch in "])>"
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    return [*out, cur.strip()] if cur.strip() else out


def upstream(cls: type, name: str) -> list[list[tuple[str, str | None]]]:
    """Each overload of ``cls.name`` as ``[(parameter, default repr or None), ...]``."""
    doc = getattr(cls, name).__doc__ or ""
    out = []
    for line in doc.splitlines():
        m = _SIG.match(line.strip())
        if m is None or m.group(1) != name:
            continue
        params = []
        for p in _split(m.group(2))[1:]:  # without self
            head, _, default = p.partition(" = ")
            params.append((head.split(":")[0].strip(), default.strip() or None))
        out.append(params)
    return out


def ours(fn: Any) -> list[tuple[str, str | None]]:
    sig = inspect.signature(fn)
    return [
        (p.name, None if p.default is inspect.Parameter.empty else repr(p.default))
        for p in list(sig.parameters.values())[1:]
    ]


def _methods(cls: type) -> list[str]:
    return [n for n, v in vars(cls).items() if callable(v) and not n.startswith("_")]


PAIRS = [
    (RTDEControlDouble, "RTDEControlInterface", rtde_control),
    (RTDEReceiveDouble, "RTDEReceiveInterface", rtde_receive),
    (RTDEControl, "RTDEControlInterface", rtde_control),
    (RTDEReceive, "RTDEReceiveInterface", rtde_receive),
]


@pytest.mark.parametrize(
    ("ours_cls", "name", "name_space"), PAIRS, ids=lambda x: getattr(x, "__name__", str(x))
)
def test_every_method_has_ur_rtdes_signature(ours_cls: type, name: str, name_space: Any) -> None:
    real = getattr(name_space, name)
    methods = _methods(ours_cls)
    assert methods
    for m in methods:
        assert hasattr(real, m), f"ur-rtde's {name} has no {m}"
        overloads = upstream(real, m)
        assert overloads, f"no signature in the docstring of {name}.{m}"
        mine = ours(getattr(ours_cls, m))
        assert mine in overloads, f"{m}{mine} is none of ur-rtde's {overloads}"


def test_the_double_offers_what_the_adapter_calls() -> None:
    for proto, double in ((RTDEControl, RTDEControlDouble), (RTDEReceive, RTDEReceiveDouble)):
        missing = [m for m in _methods(proto) if not hasattr(double, m)]
        assert missing == []


def test_the_parser_reads_an_overloaded_method() -> None:
    overloads = upstream(rtde_control.RTDEControlInterface, "moveJ")
    assert [("q", None), ("speed", "1.05"), ("acceleration", "1.4"), ("asynchronous", "False")] in (
        overloads
    )


def test_connecting_to_nothing_fails_at_once_with_runtime_error() -> None:
    """What :func:`shapeservo.ur.rtde.connect` relies on (no controller on localhost)."""
    import time

    t0 = time.monotonic()
    with pytest.raises(RuntimeError):
        rtde_receive.RTDEReceiveInterface("127.0.0.1")
    assert time.monotonic() - t0 < 5.0
