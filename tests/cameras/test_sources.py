"""Camera sources: every frame time-stamped, pixel-exact from files, folders and bags;
RealSense recordings synthesised with the software device play back pixel-exact."""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from shapeservo import ros2bag as rb
from shapeservo.cameras import CameraSource, ImageFolder, open_source
from shapeservo.errors import ConfigError

RNG = np.random.default_rng(1)


def _images(n: int, h: int = 48, w: int = 64) -> list[np.ndarray]:
    return [RNG.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(n)]


def test_a_folder_gives_its_images_in_name_order_stamped_by_index(tmp_path: Path) -> None:
    imgs = _images(3)
    for i, img in enumerate(imgs):
        cv2.imwrite(str(tmp_path / f"f{i:02d}.png"), img[..., ::-1])
    (tmp_path / "notes.txt").write_text("not an image")
    src = open_source(tmp_path, fps=10)
    assert isinstance(src, ImageFolder) and isinstance(src, CameraSource)
    assert src.n_frames == 3 and src.fps == 10 and src.intrinsics is None
    frames = list(src)
    assert [f.index for f in frames] == [0, 1, 2]
    assert [f.t for f in frames] == pytest.approx([0.0, 0.1, 0.2])
    assert all(np.array_equal(f.rgb, img) for f, img in zip(frames, imgs, strict=True))
    assert all(a.host_t <= b.host_t for a, b in itertools.pairwise(frames))
    assert src.read() is None


def test_a_video_is_stamped_by_its_position(tmp_path: Path) -> None:
    path = tmp_path / "v.avi"
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 20, (64, 48))
    for img in _images(6):
        vw.write(img)
    vw.release()
    with open_source(path) as src:
        assert src.n_frames == 6 and src.fps == pytest.approx(20)
        frames = list(src)
    assert len(frames) == 6 and frames[0].rgb.shape == (48, 64, 3)
    assert np.allclose(np.diff([f.t for f in frames]), 0.05, atol=0.01)


def test_a_bag_plays_its_images_and_the_depth_of_the_same_stamp(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    imgs = _images(4)
    with rb.BagWriter(path) as bag:
        for k, img in enumerate(imgs):
            ns = 5_000_000_000 + k * 100_000_000
            if k % 2:  # depth before or after its colour image: both are paired
                bag.write(rb.DEPTH, ns, rb.depth_msg(np.full((48, 64), k, np.float32), ns))
            bag.write(rb.IMAGE, ns, rb.image_msg(img, ns))
            if not k % 2:
                bag.write(rb.DEPTH, ns, rb.depth_msg(np.full((48, 64), k, np.float32), ns))
    src = open_source(path)
    assert src.n_frames == 4 and src.fps == pytest.approx(10)
    frames = list(src)
    assert [f.t for f in frames] == pytest.approx([5.0, 5.1, 5.2, 5.3])
    assert all(np.array_equal(f.rgb, img) for f, img in zip(frames, imgs, strict=True))
    assert [float(f.depth[0, 0]) for f in frames] == [0.0, 1.0, 2.0, 3.0]


def test_a_bag_without_images_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "j.mcap"
    with rb.BagWriter(path) as bag:
        bag.write(rb.JOINTS, 1, rb.joint_state(1, ["a"], position=np.zeros(1)))
    with pytest.raises(ConfigError, match="no /camera/color/image_raw"):
        open_source(path)
    with pytest.raises(ConfigError, match="no image topic"):
        open_source(path, topic="/other")


def test_bad_sources_are_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not a camera source"):
        open_source(tmp_path / "missing.mp4")
    with pytest.raises(ConfigError, match="no images"):
        open_source(tmp_path)
    with pytest.raises(ConfigError, match="fps"):
        ImageFolder(tmp_path, fps=0)
    (tmp_path / "x.txt").write_text("text")
    with pytest.raises(ConfigError, match="cannot open the video"):
        open_source(tmp_path / "x.txt")


# ------------------------------------------------------------------ RealSense
def _rs():  # type: ignore[no-untyped-def]
    from shapeservo.cameras.realsense import load_pyrealsense2

    try:
        return load_pyrealsense2()
    except ConfigError as exc:  # no pyrealsense2, or no system libusb
        pytest.skip(str(exc))


def _synthesise(rs, path: Path, colour, depth_mm, fx: float = 50.0) -> None:  # type: ignore[no-untyped-def]
    """A RealSense recording made with the software device: colour rgb8 + depth z16."""
    h, w = colour[0].shape[:2]
    dev = rs.software_device()
    cs, ds = dev.add_sensor("Color"), dev.add_sensor("Depth")

    def stream(kind, fmt, bpp, uid):  # type: ignore[no-untyped-def]
        intr = rs.intrinsics()
        intr.width, intr.height, intr.ppx, intr.ppy = w, h, w / 2, h / 2
        intr.fx = intr.fy = fx
        intr.model, intr.coeffs = rs.distortion.none, [0.0] * 5
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid, vs.width, vs.height = kind, 0, uid, w, h
        vs.fps, vs.bpp, vs.fmt, vs.intrinsics = 30, bpp, fmt, intr
        return vs

    cp = cs.add_video_stream(stream(rs.stream.color, rs.format.rgb8, 3, 0))
    dp = ds.add_video_stream(stream(rs.stream.depth, rs.format.z16, 2, 1))
    ds.add_read_only_option(rs.option.depth_units, 0.001)
    ex = rs.extrinsics()
    ex.rotation, ex.translation = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], [0.0, 0.0, 0.0]
    dp.register_extrinsics_to(cp, ex)
    recorder = rs.recorder(str(path), dev)
    q = rs.frame_queue(100)
    cs.open(cp)
    ds.open(dp)
    cs.start(q)
    ds.start(q)
    for k, (rgb, z) in enumerate(zip(colour, depth_mm, strict=True)):
        for sensor, prof, pixels, bpp in ((cs, cp, rgb, 3), (ds, dp, z, 2)):
            f = rs.software_video_frame()
            f.pixels, f.bpp, f.stride = pixels, bpp, w * bpp
            f.timestamp, f.frame_number = 1000.0 + k * 100.0 / 3.0, k
            f.domain = rs.timestamp_domain.hardware_clock
            f.profile = prof.as_video_stream_profile()
            if sensor is ds:
                f.depth_units = 0.001
            sensor.on_video_frame(f)
    time.sleep(0.3)  # the recorder writes from its own thread
    for s in (cs, ds):
        s.stop()
        s.close()
    del recorder  # flushes the file


@pytest.mark.parametrize("n", [5, 120])
def test_a_synthesised_realsense_recording_replays_pixel_exact(tmp_path: Path, n: int) -> None:
    rs = _rs()
    path = tmp_path / "rs.db3"
    colour = _images(n)
    depth = [np.full((48, 64), 400 + k, np.uint16) for k in range(n)]
    depth[2][:5, :5] = 0  # no reading
    _synthesise(rs, path, colour, depth)
    with open_source(path) as src:
        assert src.fps == 30
        K = src.intrinsics
        frames = list(src)
    np.testing.assert_allclose(K, [[50, 0, 32], [0, 50, 24], [0, 0, 1]])
    assert len(frames) == n
    assert all(np.array_equal(f.rgb, c) for f, c in zip(frames, colour, strict=True))
    assert [f.t for f in frames] == pytest.approx([1.0 + k / 30 for k in range(n)])
    d = frames[2].depth
    assert d is not None and d.shape == (48, 64) and d.dtype == np.float32
    assert np.isnan(d[:4, :4]).all()  # no reading there
    # aligned to the colour image (the same view here): each frame has its own recorded
    # depth, in m, all over (but the last row and column, whose far corners fall outside)
    for k, f in enumerate(frames):
        assert f.depth is not None
        seen = f.depth[:-1, :-1][np.isfinite(f.depth[:-1, :-1])]
        assert seen.size >= 0.95 * 47 * 63 and np.all(seen == np.float32(400 + k) * 0.001)


def test_a_realsense_that_is_not_there_is_one_clear_error(tmp_path: Path) -> None:
    _rs()
    with pytest.raises(ConfigError, match="no RealSense recording"):
        from shapeservo.cameras.realsense import RealSenseCamera

        RealSenseCamera(recording=tmp_path / "missing.db3")
