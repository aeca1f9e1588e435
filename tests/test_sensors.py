"""Sensors: ideal by default, per-sensor Gaussian noise, bias and quantisation, seeding."""

from __future__ import annotations

import numpy as np
import pytest

from planar_sim import Noise, SensorModel, Simulator
from qprover.errors import ParameterError
from qprover.measurement import Measurement
from qprover.terramechanics import Soil
from qprover.vehicle import VehicleParams

VEH = VehicleParams.paper()
SAND = Soil.paper_dry_sand()
TRUTH = dict(t=0.5, x=1.0, y=-2.0, psi=0.3, vx=1.2, vy=-0.05, yaw_rate=0.4,
             wheel_speeds=(12.0, 12.5, 11.0, 11.5))


class NoDraws:
    """A stand-in generator that fails if anything draws from it."""

    def standard_normal(self, *args, **kwargs):
        raise AssertionError("an ideal sensor drew a random number")


def _read(model: SensorModel, rng) -> Measurement:
    return model.read(rng, **TRUTH)  # type: ignore[arg-type]


def test_ideal_sensors_report_the_exact_state_without_drawing() -> None:
    m = _read(SensorModel.ideal(), NoDraws())
    assert (m.t, m.x, m.y, m.psi, m.vx, m.vy, m.yaw_rate) == (
        0.5, 1.0, -2.0, 0.3, 1.2, -0.05, 0.4)
    assert m.wheel_speeds.tolist() == [12.0, 12.5, 11.0, 11.5]
    assert SensorModel.ideal().is_ideal and SensorModel() == SensorModel.ideal()


def test_bias_and_quantisation_without_noise_draw_nothing() -> None:
    model = SensorModel(encoders=Noise(bias=0.5, quantum=1.0), heading=Noise(bias=-0.1))
    assert not model.is_ideal
    m = _read(model, NoDraws())
    assert m.wheel_speeds.tolist() == [13.0, 13.0, 12.0, 12.0]  # round(x + 0.5)
    assert m.psi == pytest.approx(0.2)
    assert m.vx == 1.2 and m.x == 1.0  # other sensors untouched


def test_gaussian_noise_statistics_per_sensor() -> None:
    """Mean = truth + bias and standard deviation = sigma, each within 5 standard
    errors over 4000 readings; the sensors' channels are independent."""
    model = SensorModel(
        encoders=Noise(sigma=0.2, bias=0.1),
        ground_velocity=Noise(sigma=0.05),
        yaw_rate=Noise(sigma=0.01, bias=-0.02),
        position=Noise(sigma=0.03),
        heading=Noise(sigma=0.002),
    )
    rng = np.random.default_rng(3)
    n = 4000
    rows = np.array([
        [*m.wheel_speeds, m.vx, m.vy, m.yaw_rate, m.x, m.y, m.psi]
        for m in (_read(model, rng) for _ in range(n))
    ])
    truth = np.array([*TRUTH["wheel_speeds"], 1.2, -0.05, 0.4, 1.0, -2.0, 0.3])
    bias = np.array([0.1] * 4 + [0, 0, -0.02, 0, 0, 0])
    sigma = np.array([0.2] * 4 + [0.05, 0.05, 0.01, 0.03, 0.03, 0.002])
    mean_err = np.abs(rows.mean(axis=0) - truth - bias) / (sigma / np.sqrt(n))
    assert np.all(mean_err < 5.0)
    assert np.allclose(rows.std(axis=0, ddof=1), sigma, rtol=5.0 / np.sqrt(2 * n))
    corr = np.corrcoef(rows.T)
    assert np.max(np.abs(corr - np.eye(10))) < 5.0 / np.sqrt(n)


def test_quantised_noisy_readings_are_on_the_grid() -> None:
    model = SensorModel(encoders=Noise(sigma=0.3, quantum=0.25))
    rng = np.random.default_rng(0)
    for _ in range(50):
        w = _read(model, rng).wheel_speeds
        assert np.allclose(w / 0.25, np.round(w / 0.25), atol=1e-9)


@pytest.mark.parametrize("quantum, value, level", [
    (0.25, 0.3, 0.25), (0.25, 0.62, 0.5), (0.25, 0.375, 0.5), (0.25, -0.375, -0.25),
    (0.25, -0.3, -0.25), (0.05, 0.12, 0.1), (2.0, 2.9, 2.0), (2.0, 3.0, 4.0)])
def test_quantisation_is_to_the_nearest_level_with_halves_up(
        quantum: float, value: float, level: float) -> None:
    """``q floor(u / q + 1/2)``: the nearest multiple of q, a half rounded up (towards
    +inf, so -0.375 goes to -0.25 on a 0.25 grid), for steps below and above 1."""
    assert Noise(quantum=quantum).apply(value) == pytest.approx(level, abs=1e-12)


def test_a_reading_is_the_quantised_sum_of_truth_bias_and_scaled_draw() -> None:
    """u = value + bias + sigma draw, then quantised: 1.0 + 0.1 + 0.2 * 1.0 = 1.3 on a
    0.25 grid reads 1.25; without a draw (its default 0) a reading has only the bias."""
    n = Noise(sigma=0.2, bias=0.1, quantum=0.25)
    assert n.apply(1.0, 1.0) == pytest.approx(1.25, abs=1e-12)
    assert Noise(sigma=0.3, bias=0.1).apply(2.0) == pytest.approx(2.1, abs=1e-12)


def test_noisy_model_without_a_generator_raises() -> None:
    with pytest.raises(ParameterError, match="rng"):
        _read(SensorModel(yaw_rate=Noise(sigma=0.1)), None)


@pytest.mark.parametrize(
    "kw", [dict(sigma=-1.0), dict(quantum=-0.1), dict(bias=float("nan")), dict(sigma="a")]
)
def test_bad_noise_raises(kw) -> None:
    with pytest.raises(ParameterError, match=next(iter(kw))):
        Noise(**kw)


def test_bad_sensor_model_raises() -> None:
    with pytest.raises(ParameterError, match="encoders"):
        SensorModel(encoders=0.1)  # type: ignore[arg-type]


NOISY = SensorModel(encoders=Noise(sigma=0.1), ground_velocity=Noise(sigma=0.02),
                    yaw_rate=Noise(sigma=0.01), position=Noise(sigma=0.01),
                    heading=Noise(sigma=0.001))


def _measurements(sim: Simulator, n: int = 50) -> np.ndarray:
    out = []
    for _ in range(n):
        sim.step((1.0, 1.0, 1.0, 1.0))
        m = sim.measure()
        out.append([m.t, m.x, m.y, m.psi, m.vx, m.vy, m.yaw_rate, *m.wheel_speeds])
    return np.array(out)


def test_simulator_measure_ideal_is_the_state() -> None:
    sim = Simulator(VEH, SAND)
    sim.reset(x=1.0, y=2.0, psi=0.5, vx=1.0, vy=0.1, yaw_rate=0.2,
              wheel_speeds=(10.0, 10.0, 10.0, 10.0))
    for _ in range(20):
        sim.step((1.0, 1.0, 0.5, 0.5))
    m, s = sim.measure(), sim.state
    assert isinstance(m, Measurement)
    assert (m.t, m.x, m.y, m.psi, m.vx, m.vy, m.yaw_rate) == (
        s.t, s.x, s.y, s.psi, s.vx, s.vy, s.yaw_rate)
    assert np.array_equal(m.wheel_speeds, s.wheel_speeds)


def test_seeded_noise_is_repeatable_and_reset_replays_it() -> None:
    a = Simulator(VEH, SAND, sensors=NOISY, seed=42)
    b = Simulator(VEH, SAND, sensors=NOISY, seed=42)
    c = Simulator(VEH, SAND, sensors=NOISY, seed=43)
    ma, mb, mc = _measurements(a), _measurements(b), _measurements(c)
    assert ma.tobytes() == mb.tobytes()
    assert not np.array_equal(ma, mc)
    a.reset()
    assert _measurements(a).tobytes() == ma.tobytes()
    # The noise does not touch the plant: the true states agree.
    assert a.state == b.state
    quiet = Simulator(VEH, SAND)
    _measurements(quiet)
    assert quiet.state == b.state


def test_a_generator_seed_is_used_as_given() -> None:
    rng = np.random.default_rng(5)
    sim = Simulator(VEH, SAND, sensors=NOISY, seed=rng)
    first = _measurements(sim, 5)
    ref = np.random.default_rng(5).standard_normal(10)
    # The first draw of the stream went to encoder 1 of the first reading.
    s0 = Simulator(VEH, SAND)
    s0.step((1.0, 1.0, 1.0, 1.0))
    assert first[0, 7] == pytest.approx(s0.state.wheel_speeds[0] + 0.1 * ref[0], rel=1e-12)
