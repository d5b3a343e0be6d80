"""The RGB-D sensor model: noise growing with distance, quantisation, missing edges, seeds."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.sim.depth_sensor import DepthSensor, DepthSensorConfig


def plane(z: float, shape: tuple[int, int] = (120, 160)) -> np.ndarray:
    return np.full(shape, z, np.float32)


def test_noise_grows_as_the_square_of_the_distance() -> None:
    cfg = DepthSensorConfig(depth_unit=0.0, edge_px=0, dropout=0.0, noise_corr_px=1)
    sensor = DepthSensor(cfg, seed=1)
    s1 = (sensor.apply(plane(1.0)) - 1.0).std()
    s2 = (sensor.apply(plane(2.0)) - 2.0).std()
    assert s1 == pytest.approx(cfg.noise_at_1m, rel=0.05)
    assert s2 / s1 == pytest.approx(4.0, rel=0.08)


def test_correlated_noise_keeps_its_level() -> None:
    cfg = DepthSensorConfig(depth_unit=0.0, edge_px=0, dropout=0.0, noise_corr_px=4)
    d = DepthSensor(cfg, seed=2).apply(plane(1.0, (240, 320))) - 1.0
    assert d.std() == pytest.approx(cfg.noise_at_1m, rel=0.15)
    # neighbours are correlated, unlike white noise
    assert np.corrcoef(d[:, :-1].ravel(), d[:, 1:].ravel())[0, 1] > 0.5


def test_quantised_to_the_depth_unit() -> None:
    cfg = DepthSensorConfig(noise_at_1m=0.0, edge_px=0, dropout=0.0, depth_unit=0.001)
    out = DepthSensor(cfg).apply(plane(0.7123))
    assert np.allclose(out, 0.712, atol=1e-6)


def test_edges_of_a_thin_object_lose_their_readings() -> None:
    depth = plane(1.3, (60, 80))
    depth[:, 30:43] = 0.7  # a 13 px wide "cable" in front of the floor
    cfg = DepthSensorConfig(noise_at_1m=0.0, depth_unit=0.0, dropout=0.0, edge_px=2)
    out = DepthSensor(cfg).apply(depth)
    row = out[30]
    assert np.all(row[30:32] == 0) and np.all(row[41:43] == 0)  # 2 px each side of the cable
    assert np.all(row[32:41] == pytest.approx(0.7))  # the core keeps its depth
    assert np.all(row[28:30] == 0) and row[10] == pytest.approx(1.3)  # and the floor's edge


def test_dropouts_range_and_invalid_input_are_missing() -> None:
    depth = plane(1.0)
    depth[0, 0] = np.nan
    depth[1, 1] = 0.1  # closer than min_range
    cfg = DepthSensorConfig(noise_at_1m=0.0, edge_px=0, dropout=0.1)
    out = DepthSensor(cfg, seed=3).apply(depth)
    assert out[0, 0] == 0 and out[1, 1] == 0
    assert (out == 0).mean() == pytest.approx(0.1, abs=0.02)
    assert out.dtype == np.float32


def test_seeded_and_ideal() -> None:
    d = plane(0.8)
    a = DepthSensor(DepthSensorConfig(), seed=[0, 5]).apply(d)
    b = DepthSensor(DepthSensorConfig(), seed=[0, 5]).apply(d)
    c = DepthSensor(DepthSensorConfig(), seed=[0, 6]).apply(d)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    ideal = DepthSensorConfig.ideal()
    assert ideal.is_ideal and not DepthSensorConfig().is_ideal
    assert np.array_equal(DepthSensor(ideal).apply(d), d)


def test_config_validation_and_round_trip() -> None:
    cfg = DepthSensorConfig(noise_at_1m=0.003, seed=4)
    assert DepthSensorConfig.from_dict(cfg.to_dict()) == cfg
    for bad in (
        {"noise_at_1m": -1.0},
        {"dropout": 0.9},
        {"edge_px": 1.5},
        {"min_range": 2.0, "max_range": 1.0},
        {"depth_unit": 0.5},
    ):
        with pytest.raises(ConfigError):
            DepthSensorConfig(**bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="unknown key"):
        DepthSensorConfig.from_dict({"noise": 1.0})
    with pytest.raises(ShapeError):
        DepthSensor().apply(np.zeros(5, np.float32))
