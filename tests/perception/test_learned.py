"""The learned cable segmenter: shipped weights, shapes, scores on generated and real scenes."""

from __future__ import annotations

import importlib.util
import socket
from pathlib import Path

import numpy as np
import pytest

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.perception import LearnedSegmenter, extract_centrelines, pick_cable, synth
from shapeservo.perception import learned as learned_mod
from shapeservo.perception.config import PerceptionConfig
from shapeservo.perception.desk import desk_scene
from shapeservo.perception.metrics import evaluate
from shapeservo.perception.types import Status

REPO = Path(__file__).resolve().parents[2]
MBEST = REPO / ".." / "shared" / "data" / "real-cables" / "mbest"


def _iou(pred: np.ndarray, gt: np.ndarray) -> float:
    return float((pred & gt).sum() / max((pred | gt).sum(), 1))


def test_the_shipped_weights_load_offline(monkeypatch: pytest.MonkeyPatch) -> None:
    path = learned_mod.DEFAULT_MODEL
    assert path.is_file() and path.stat().st_size < 5 * 2**20
    monkeypatch.setattr(learned_mod, "_NETS", {})

    def no_network(*a: object, **k: object) -> None:
        raise AssertionError("the segmenter must not open a socket")

    monkeypatch.setattr(socket, "socket", no_network)
    m = LearnedSegmenter()(np.zeros((48, 64, 3), np.uint8))
    assert m.shape == (48, 64) and m.dtype == np.bool_


@pytest.mark.parametrize("shape", [(480, 640), (37, 53), (896, 672)])
def test_mask_shape_and_dtype(shape: tuple[int, int]) -> None:
    rgb = np.random.default_rng(0).integers(0, 256, (*shape, 3), dtype=np.uint8)
    m = LearnedSegmenter()(rgb)
    assert m.shape == shape and m.dtype == np.bool_
    logits = learned_mod.cable_logits(rgb)
    assert logits.shape == shape and logits.dtype == np.float32 and np.isfinite(logits).all()


def test_bad_input_and_settings_are_refused(tmp_path: Path) -> None:
    seg = LearnedSegmenter()
    with pytest.raises(ShapeError, match="uint8"):
        seg(np.zeros((20, 20, 3), np.float32))
    with pytest.raises(ShapeError, match="shape"):
        seg(np.zeros((20, 20), np.uint8))
    with pytest.raises(ConfigError, match="does not exist"):
        LearnedSegmenter(tmp_path / "none.onnx")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(ConfigError, match="cannot read"):
        LearnedSegmenter(bad)
    with pytest.raises(ConfigError, match="threshold"):
        LearnedSegmenter(threshold=float("nan"))


#: Floor of the pooled IoU of the all-cables mask on generated desk scenes it never saw
#: (docs/learned-segmenter.md: 0.53-0.61 over seeds for 6 such scenes; an empty mask
#: scores 0, an all-true one about 0.03).
SYNTH_IOU_FLOOR = 0.45


def test_a_generated_desk_gets_an_iou_above_the_floor() -> None:
    rng = np.random.default_rng(2024)
    seg = LearnedSegmenter()
    inter = union = 0
    for _ in range(6):
        sc = desk_scene(rng, (240, 320), n_cables=3)
        m = seg(sc.rgb)
        inter += int((m & sc.mask).sum())
        union += int((m | sc.mask).sum())
    assert inter / union > SYNTH_IOU_FLOOR


def test_the_mask_does_not_depend_on_the_cable_colour() -> None:
    """The same scenes with their colour channels permuted are segmented about as well
    (measured 0.50, 0.56, 0.55)."""
    rng = np.random.default_rng(11)
    scenes = [desk_scene(rng, (240, 320), n_cables=2) for _ in range(4)]
    seg = LearnedSegmenter()
    ious = []
    for p in ([0, 1, 2], [2, 0, 1], [1, 2, 0]):
        inter = union = 0
        for sc in scenes:
            m = seg(np.ascontiguousarray(sc.rgb[..., p]))
            inter += int((m & sc.mask).sum())
            union += int((m | sc.mask).sum())
        ious.append(inter / union)
    assert min(ious) > 0.4 and max(ious) - min(ious) < 0.15, ious


def test_one_cable_of_any_colour_comes_out_ordered() -> None:
    """Green, blue, black, white and yellow cables (the ``colours`` scenes): the learned mask,
    picked by the hint, gives the whole cable in order."""
    rng = np.random.default_rng(6)
    seg = LearnedSegmenter()
    ordered = 0
    for _ in range(5):
        sc = synth.make_scene(rng, "colours")
        r = pick_cable(extract_centrelines(seg(sc.rgb)), start_hint=sc.centreline[0])
        if r is not None and r.status in (Status.OK, Status.GAP):
            ordered += evaluate(r.points, sc.centreline, sc.width).ordered
    assert ordered >= 4


def test_the_hint_picks_the_right_cable_from_the_learned_mask() -> None:
    """On cluttered desks (1-4 other cables and distractors of the same colour) the hint
    picks a path lying on the hinted cable (mean error under half a width) in most scenes
    (5 of 6 here). Whole and in order it is not always: other cables crossing it cut it
    short (docs/learned-segmenter.md, the ``clutter`` row)."""
    rng = np.random.default_rng(5)
    seg = LearnedSegmenter()
    on_target = 0
    for _ in range(6):
        sc = synth.make_scene(rng, "clutter")
        r = pick_cable(extract_centrelines(seg(sc.rgb)), start_hint=sc.centreline[0])
        if r is not None:
            on_target += evaluate(r.points, sc.centreline, sc.width).mean_error_px < sc.width / 2
    assert on_target >= 4


def test_the_config_chooses_the_learned_segmenter(tmp_path: Path) -> None:
    seg = PerceptionConfig(segmenter="learned").make_segmenter()
    assert isinstance(seg, LearnedSegmenter) and seg.model == learned_mod.DEFAULT_MODEL
    cfg = PerceptionConfig.from_dict({"segmenter": "learned", "model": str(seg.model)})
    assert Path(cfg.make_segmenter().model) == seg.model
    assert "model" in cfg.to_toml()
    with pytest.raises(ConfigError, match="model"):
        PerceptionConfig(segmenter="hsv", model="x.onnx")
    with pytest.raises(ConfigError, match="does not exist"):
        PerceptionConfig(segmenter="learned", model=str(tmp_path / "no.onnx")).make_segmenter()
    assert PerceptionConfig().segmenter == "hsv"  # the simulator's default is unchanged


def test_the_tracker_runs_it_on_a_region_of_interest() -> None:
    sc = synth.make_scene(np.random.default_rng(3), "plain")
    tr = PerceptionConfig(segmenter="learned").make_tracker(16, start_hint=sc.centreline[0])
    for _ in range(3):
        r = tr.update(sc.rgb)
    assert r.status in (Status.OK, Status.GAP), r.message
    assert evaluate(r.points, sc.centreline, sc.width).ordered


#: Floor of the pooled IoU on the first real photographs of each mBEST set (never trained on).
REAL_IOU_FLOOR = 0.6


@pytest.mark.skipif(not MBEST.is_dir(), reason="../shared/data/real-cables/mbest is absent")
def test_real_photographs_get_an_iou_above_the_floor() -> None:
    import cv2

    seg = LearnedSegmenter()
    inter = union = 0
    for s in ("S1", "S2", "S3"):
        for k in range(3):
            img = cv2.imread(str(MBEST / s / "images" / f"img{k}.jpg"), cv2.IMREAD_COLOR)
            lab = cv2.imread(str(MBEST / s / "labels" / f"img{k}.png"), cv2.IMREAD_UNCHANGED)
            m = seg(np.ascontiguousarray(img[..., ::-1]))
            inter += int((m & (lab > 0)).sum())
            union += int((m | (lab > 0)).sum())
    assert inter / union > REAL_IOU_FLOOR


def test_the_benchmark_prints_iou_and_time_and_writes_a_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = importlib.util.spec_from_file_location(
        "learned_bench", REPO / "benchmarks" / "learned_segmenter.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = mod.main(["--synthetic", "2", "--max-real", "1", "--out", str(tmp_path / "t")])
    text = capsys.readouterr().out
    assert "IoU pooled" in text and "segmenter median ms" in text
    assert (tmp_path / "t.txt").read_text().startswith("learned segmenter")
    assert (tmp_path / "t.json").is_file()
    assert 0.0 <= out["rows"][0]["IoU pooled"] <= 1.0
    two = mod.main(
        ["--synthetic", "1", "--max-real", "0", "--against", str(out["settings"]["model"])]
    )
    assert [r["set"] for r in two["rows"]] == [
        "synthetic desk 480x640",
        "synthetic desk 480x640 [against]",
    ]
    assert two["rows"][0]["IoU pooled"] == two["rows"][1]["IoU pooled"]  # the same network
    assert "segmenter median ms (CPU time of the thread) [against]" in two["timing"]


def test_perf_scenes_reports_the_clutter_desk_and_the_learned_segmenter() -> None:
    from shapeservo.perf.scenes import perf_scenes

    out = perf_scenes(per_kind=1, verbose=False)
    assert "clutter" in out["per_scene"]
    for kind, per in out["per_scene"].items():
        assert set(per) == {"default", "calibrated", "learned", "learned+colour"}, kind
        assert 0.0 <= per["learned"]["usable_but_wrong_fraction"] <= 1.0


def test_the_reused_input_buffer_follows_the_frame_size() -> None:
    rng = np.random.default_rng(5)
    frames = [synth.make_scene(rng, "plain").rgb, rng.integers(0, 256, (37, 53, 3), np.uint8)]
    net, block = learned_mod._net(learned_mod.DEFAULT_MODEL)
    fresh = []
    for rgb in frames:  # a fresh input array each time, as before the buffer
        img = np.pad(rgb, ((0, (-rgb.shape[0]) % 8), (0, (-rgb.shape[1]) % 8), (0, 0)), "symmetric")
        net.setInput(learned_mod.to_input(img, block=block))
        out = net.forward()[0]
        if len(out) == 16:  # logits of 4 x 4 cells (ONNX DepthToSpace, mode CRD)
            out = out.reshape(4, 4, *out.shape[1:]).transpose(2, 0, 3, 1).reshape(1, *img.shape[:2])
        fresh.append(out[0, : rgb.shape[0], : rgb.shape[1]].copy())
    for _ in range(2):
        for rgb, want in zip(frames, fresh, strict=True):
            assert np.array_equal(learned_mod.cable_logits(rgb), want)


@pytest.mark.parametrize("block", [2, 4])
def test_the_input_is_the_frame_space_to_depth(block: int) -> None:
    rgb = np.random.default_rng(1).integers(0, 256, (16, 24, 3), dtype=np.uint8)
    x = learned_mod.to_input(rgb, block=block)
    b = block
    assert x.shape == (1, 3 * b * b, 16 // b, 24 // b) and x.dtype == np.float32
    for c, dy, dx, y, xx in [(0, 0, 0, 0, 0), (2, b - 1, 1, 3, 5), (1, 1, b - 1, 2, 0)]:
        assert x[0, b * b * c + b * dy + dx, y, xx] == pytest.approx(
            rgb[b * y + dy, b * xx + dx, c] / 255, abs=1e-7
        )


def test_the_depth_to_space_of_cell_logits_is_onnx_crd() -> None:
    cells = np.random.default_rng(2).random((16, 5, 7), np.float32)
    want = cells.reshape(4, 4, 5, 7).transpose(2, 0, 3, 1).reshape(20, 28)
    assert np.array_equal(learned_mod._depth_to_space(cells), want)


def _pb(field: int, payload: bytes | int) -> bytes:
    """One protobuf field: a varint, or a length-delimited payload."""

    def varint(v: int) -> bytes:
        out = b""
        while True:
            out += bytes([(v & 0x7F) | (0x80 if v > 0x7F else 0)])
            v >>= 7
            if not v:
                return out

    if isinstance(payload, int):
        return varint(field << 3) + varint(payload)
    return varint(field << 3 | 2) + varint(len(payload)) + payload


def test_the_input_channels_are_read_from_the_model_file(monkeypatch: pytest.MonkeyPatch) -> None:
    data = learned_mod.DEFAULT_MODEL.read_bytes()
    assert (
        learned_mod._input_channels(data) == 3 * learned_mod._net(learned_mod.DEFAULT_MODEL)[1] ** 2
    )
    # ModelProto.graph.input[0].type.tensor_type.shape = [1, 300, 64, 64], after other fields
    dims = b"".join(_pb(1, _pb(1, v)) for v in (1, 300, 64, 64))
    model = _pb(1, 7) + _pb(
        7, _pb(1, b"node") + _pb(11, _pb(1, b"x") + _pb(2, _pb(1, _pb(2, dims))))
    )
    assert learned_mod._input_channels(model) == 300
    monkeypatch.setattr(learned_mod, "_NETS", {})
    monkeypatch.setattr(learned_mod, "_input_channels", lambda data: 300)
    with pytest.raises(ConfigError, match="300 channels, expected 12"):
        LearnedSegmenter()


def test_the_first_frame_benchmark_times_each_part(capsys: pytest.CaptureFixture[str]) -> None:
    spec = importlib.util.spec_from_file_location(
        "ff_bench", REPO / "benchmarks" / "first_frame.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = mod.main(["--kinds", "plain", "--scenes", "1", "--passes", "1"])
    assert list(out) == ["shipped plain"]
    assert set(out["shipped plain"]) == set(mod.PARTS)
    assert all(0 < v < 10_000 for v in out["shipped plain"].values())
    assert "first frame" in capsys.readouterr().out
