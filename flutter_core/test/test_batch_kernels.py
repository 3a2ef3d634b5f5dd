"""Tests of the batch stages against the scalar functions they repeat, and of the lane spec."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flutter_core.batch_kernels import full_order_matrices, reduced_coefficients, rls_update
from flutter_core.batch_noise import NoiseStreams
from flutter_core.batch_spec import PAPER_ALGORITHM, LaneSpec, SpeedProfile
from flutter_core.errors import ConfigurationError, FlutterCoreError
from flutter_core.flight import (
    FlightCondition,
    ParameterVariation,
    StoresConfiguration,
    reduced_model_at,
)
from flutter_core.full_order import FullOrderPlant, full_order_model
from flutter_core.plant import ReducedOrderPlant
from flutter_core.rls import RecursiveLeastSquares
from flutter_core.selftuner import StrConfig
from flutter_core.str_health import HealthLimits


def _lanes_rls(n: int, lanes: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((lanes, n, n))
    p = np.einsum("kij,klj->kil", a, a) + np.eye(n)
    theta = rng.standard_normal((lanes, n))
    return p, theta, rng


def _update(
    theta: np.ndarray,
    p: np.ndarray,
    x: np.ndarray,
    target: np.ndarray,
    *,
    beta: float,
    weight: np.ndarray,
    limit: float,
) -> tuple[np.ndarray, np.ndarray]:
    lanes, n = theta.shape
    err = np.empty(lanes)
    ok = np.ones(lanes, dtype=bool)
    rls_update(
        0,
        lanes,
        theta,
        p,
        x,
        target,
        np.full(lanes, beta),
        weight,
        np.full(lanes, limit),
        np.ones(lanes, dtype=bool),
        err,
        ok,
        np.empty((2, n, n)),
    )
    return err, ok


@pytest.mark.parametrize(("n", "limit"), [(4, math.inf), (4, 5.0), (6, math.inf)])
def test_rls_update_is_recursive_least_squares(n: int, limit: float) -> None:
    """Unit weight: the update of RecursiveLeastSquares (wind-up bound included)."""
    p, theta, rng = _lanes_rls(n, 8, 1)
    refs = [
        RecursiveLeastSquares(
            n,
            forgetting_factor=0.97,
            p0=p[k],
            theta0=theta[k],
            trace_limit=None if math.isinf(limit) else limit,
        )
        for k in range(8)
    ]
    for _ in range(50):
        x = rng.standard_normal((8, n))
        y = rng.standard_normal(8)
        err, ok = _update(theta, p, x, y, beta=0.97, weight=np.ones(8), limit=limit)
        assert ok.all()
        for k, ref in enumerate(refs):
            assert err[k] == pytest.approx(ref.update(x[k], y[k]), rel=1e-12, abs=1e-12)
    for k, ref in enumerate(refs):
        np.testing.assert_allclose(theta[k], ref.theta, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(p[k], ref.covariance, rtol=1e-10, atol=1e-12)
        if not math.isinf(limit):
            assert np.trace(p[k]) <= limit * (1 + 1e-12)


@pytest.mark.parametrize("n", [4, 6])
def test_weighted_update_is_recursive_least_squares(n: int) -> None:
    """Weight q < 1: RecursiveLeastSquares.update(x, y, q), in its operations' order."""
    p, theta, rng = _lanes_rls(n, 5, 8)
    q = np.array([1.0, 0.5, 0.1, 1e-6, 0.9])
    refs = [
        RecursiveLeastSquares(
            n, forgetting_factor=0.985, p0=p[k], theta0=theta[k], trace_limit=50.0
        )
        for k in range(5)
    ]
    for _ in range(50):
        x = rng.standard_normal((5, n))
        y = rng.standard_normal(5)
        err, ok = _update(theta, p, x, y, beta=0.985, weight=q, limit=50.0)
        assert ok.all()
        for k, ref in enumerate(refs):
            assert err[k] == pytest.approx(
                ref.update(x[k], y[k], float(q[k])), rel=1e-12, abs=1e-12
            )
    for k, ref in enumerate(refs):
        np.testing.assert_allclose(theta[k], ref.theta, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(p[k], ref.covariance, rtol=1e-10, atol=1e-12)


def test_update_refuses_what_the_scalar_class_refuses() -> None:
    """A non-finite datum or a weight outside (0, 1]: the lane is left as it was (ok False)."""
    p, theta, rng = _lanes_rls(4, 5, 9)
    p0, th0 = p.copy(), theta.copy()
    x = rng.standard_normal((5, 4))
    y = rng.standard_normal(5)
    x[0, 2] = math.nan
    y[1] = math.inf
    q = np.array([1.0, 1.0, 0.0, 1.5, 1.0])
    _, ok = _update(theta, p, x, y, beta=0.985, weight=q, limit=math.inf)
    assert list(ok) == [False, False, False, False, True]
    np.testing.assert_array_equal(p[:4], p0[:4])
    np.testing.assert_array_equal(theta[:4], th0[:4])
    for k in range(4):
        ref = RecursiveLeastSquares(4, forgetting_factor=0.985, p0=p0[k], theta0=th0[k])
        with pytest.raises(FlutterCoreError):
            ref.update(x[k], y[k], float(q[k]))


def test_weighted_update_is_rls_on_scaled_data() -> None:
    """Weight q is the update with regressor and target scaled by sqrt(q) (Huber's form)."""
    p, theta, rng = _lanes_rls(4, 5, 2)
    q = np.array([1.0, 0.5, 0.1, 1e-3, 0.9])
    refs = [
        RecursiveLeastSquares(4, forgetting_factor=0.985, p0=p[k], theta0=theta[k])
        for k in range(5)
    ]
    for _ in range(20):
        x = rng.standard_normal((5, 4))
        y = rng.standard_normal(5)
        _update(theta, p, x, y, beta=0.985, weight=q, limit=math.inf)
        for k, ref in enumerate(refs):
            ref.update(math.sqrt(q[k]) * x[k], math.sqrt(q[k]) * y[k])
    for k, ref in enumerate(refs):
        np.testing.assert_allclose(theta[k], ref.theta, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(p[k], ref.covariance, rtol=1e-9, atol=1e-12)


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning", "ignore:invalid:RuntimeWarning")
def test_overflowing_update_leaves_the_lane_unchanged() -> None:
    p, theta, _ = _lanes_rls(4, 2, 3)
    p[1] *= 1e306
    p0, th0 = p.copy(), theta.copy()
    x = np.full((2, 4), 1e10)
    _, ok = _update(theta, p, x, np.ones(2), beta=0.5, weight=np.ones(2), limit=math.inf)
    assert ok[0] and not ok[1]
    np.testing.assert_array_equal(p[1], p0[1])
    np.testing.assert_array_equal(theta[1], th0[1])
    with pytest.raises(FlutterCoreError):  # what the scalar class does with the same datum
        RecursiveLeastSquares(4, forgetting_factor=0.5, p0=p0[1], theta0=th0[1]).update(x[1], 1.0)


def test_reduced_map_is_reduced_model_at() -> None:
    """Same operations; ``x ** 2`` is libm's pow in Python and x * x compiled: <= 1 ulp apart."""
    rng = np.random.default_rng(4)
    exact = 0
    for _ in range(300):
        r = float(rng.uniform(0.5, 1.6))
        rel = bool(rng.integers(2))
        v = ParameterVariation(*(float(x) for x in rng.uniform(-0.5, 0.5, 3)))
        m = reduced_model_at(
            FlightCondition(
                r, StoresConfiguration.RELEASED if rel else StoresConfiguration.CARRIED
            ),
            variation=v,
        )
        got = reduced_coefficients(r, rel, v.frequency, v.damping, v.gain, 0.01)
        want = (m.a1, m.a2, m.b0, m.b1)
        np.testing.assert_allclose(got, want, rtol=2.3e-16, atol=0.0)
        exact += got == want
    assert exact > 200


@pytest.mark.parametrize("released", [False, True])
def test_full_order_matrices_are_the_plants(released: bool) -> None:
    """Interpolated matrices and gust filter of FullOrderPlant._set, clamp included."""
    cond_stores = StoresConfiguration.RELEASED if released else StoresConfiguration.CARRIED
    full = full_order_model(2)
    from flutter_core.full_order import released_model  # noqa: PLC0415

    model = released_model(2) if released else full
    grid = [model]
    ratios = np.array(full.speed_ratios)
    a = np.array([[g.a for g in m.grid] for m in grid])
    b1 = np.array([[g.b1[:, 0] for g in m.grid] for m in grid])
    d1 = np.array([[g.d1[:, 0] for g in m.grid] for m in grid])
    c = np.array([[g.c[0] for g in m.grid] for m in grid])
    d2 = np.array([[g.d2[0, 0] for g in m.grid] for m in grid])
    fs = np.array([model.flutter.speed])
    nx = a.shape[-1]
    for r in (0.85, 0.9, 0.97, 1.0, 1.234, 1.3, 1.4):
        plant = FullOrderPlant(
            condition=FlightCondition(r, cond_stores), configuration=2, variation=0.03
        )
        mat, vec, scal = np.empty((1, nx, nx)), np.empty((1, 3, nx)), np.empty((1, 3))
        full_order_matrices(0, r, released, 0.03, 0, ratios, fs, a, b1, d1, c, d2, 1.0, 0.01,
                            mat, vec, scal)  # fmt: skip
        ref = model.at(plant.effective_speed_ratio)
        np.testing.assert_array_equal(mat[0], ref.a)
        np.testing.assert_array_equal(vec[0, 0], ref.b1[:, 0])
        np.testing.assert_array_equal(vec[0, 2], ref.c[0])
        gust_rms = 1.0
        phi = math.exp(-0.01 * r * 1.03 * model.flutter.speed / 100.0)
        assert scal[0, 1] == phi
        assert scal[0, 2] == gust_rms * math.sqrt(1.0 - phi**2)


def test_compiled_streams_are_numpys_generator() -> None:
    """PCG64 + ziggurat compiled: numpy's ``standard_normal`` element for element.

    4 x 10^5 normals per seed pass through the ziggurat's wedge (~1 %) and tail (~0.03 %)
    branches many times.
    """
    from numpy.random import PCG64, Generator  # noqa: PLC0415

    seeds = [0, 1, 17, 2**40 + 3, 2**63 - 1]
    streams = NoiseStreams(seeds, chunk=200_000)
    streams.fill()
    for k, seed in enumerate(seeds):
        ref = Generator(PCG64(seed)).standard_normal((200_000, 2))
        np.testing.assert_array_equal(streams.buffer[k], ref)


def test_noise_streams_are_the_plants_stream() -> None:
    """Blocks of any size give the scalar plant's draws (its output with u = 0, no dynamics)."""
    streams = NoiseStreams([7, 8], chunk=3)
    draws = []
    for _ in range(4):
        streams.fill()
        draws.append(streams.buffer.copy())
    seq = np.concatenate(draws, axis=1)  # (2, 12, 2)
    plant = ReducedOrderPlant(condition=FlightCondition(1.0), seed=8)
    w_std = plant.output / seq[1, 0, 1]
    assert w_std == pytest.approx(math.sqrt(5e-8 / 0.01), rel=1e-15)


def test_lane_spec_events_and_validation() -> None:
    assert LaneSpec(speed=SpeedProfile.ramp()).switch_index == 500  # V = Vf at 5 s
    assert LaneSpec().switch_index == 0  # 1.3 Vf: adaptive from the start
    assert LaneSpec(speed=SpeedProfile.constant(0.95)).switch_index == 0
    assert LaneSpec(adapt_from=2.5).switch_index == 250
    assert LaneSpec(controller="fixed_gain").switch_index is None
    assert LaneSpec(release_time=10.0).release_index == 1000
    spec = LaneSpec(speed=SpeedProfile.ramp(0.9, 1.3, 20.0, 2.0), release_time=1.0)
    assert spec.condition_at(99).stores is StoresConfiguration.CARRIED
    assert spec.condition_at(100).stores is StoresConfiguration.RELEASED
    assert spec.condition_at(200).speed_ratio == 0.9
    assert spec.final_condition.speed_ratio == 1.3
    bad = [
        {"plant": "wing"},
        {"controller": "pid"},
        {"plant": "full_order", "configuration": 1, "release_time": 5.0},
        {"plant": "full_order", "variation": ParameterVariation(0.1, 0.0, 0.0)},
        {"configuration": 2},
        {"duration": 0.0},
        {"seed": -1},
        {"beta": 1.5},
        {"release_beta_min": 0.99},
        {"actuator_limit": 0.0},
    ]
    for kwargs in bad:
        with pytest.raises(ConfigurationError):
            LaneSpec(**kwargs)  # type: ignore[arg-type]


def test_lane_spec_safeguards_are_the_str_configs() -> None:
    """Defaults are StrConfig's; paper_algorithm is StrConfig.paper_algorithm; spikes checked."""
    names = ("y_limit", "rate_limit", "huber_k", "reject_k", "scale_window", "health")
    default, paper = StrConfig(), StrConfig.paper_algorithm()
    lane = LaneSpec().str_config()
    raw = LaneSpec.paper_algorithm().str_config()
    for name in (*names, "trace_limit", "dt"):
        assert getattr(lane, name) == getattr(default, name), name
        assert getattr(raw, name) == getattr(paper, name), name
    assert LaneSpec(**PAPER_ALGORITHM).str_config() == raw  # type: ignore[arg-type]
    limits = HealthLimits(good_dwell=7)
    assert LaneSpec(health=limits, scale_window=9).str_config().health is limits
    assert LaneSpec(dt=0.02).str_config().dt == 0.02  # the gate's rate bound is per second
    assert LaneSpec(sensor_spike=[5, 1]).sensor_spike == (5, 1.0)  # type: ignore[arg-type]
    bad = [
        {"sensor_spike": (5,)},
        {"sensor_spike": (-1, 1.0)},
        {"sensor_spike": (2.5, 1.0)},
        {"sensor_spike": (5, 1.0), "controller": "indirect"},
        {"scale_window": 2},
        {"huber_k": -1.0},
        {"y_limit": 0.0},
        {"health": "on"},
    ]
    for kwargs in bad:
        with pytest.raises(ConfigurationError):
            LaneSpec(**kwargs)  # type: ignore[arg-type]
