r"""Stochastic reduced-order flutter plant with time-varying coefficients.

.. math::

    A_t(z^{-1}) y_t = z^{-1} B_t(z^{-1}) (u_t + v_t) + w_t

i.e. ``y_{t+1} = -a1 y_t - a2 y_{t-1} + b0 (u_t + v_t) + b1 (u_{t-1} + v_{t-1}) + w_{t+1}``.
The gust ``v`` enters through ``C1 = z^-1 B`` (``H2 = H1`` in (2.1); at the reference speed
this is the paper's ``C1 = 0.271 z^-1 (1 - z^-1)``) and the sensor noise through ``C2 = 1``
as printed in (2.4). ``v_t`` and ``w_t`` are independent white Gaussian sequences with
variances ``V / dt`` and ``W / dt``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.random import PCG64, Generator

from .errors import ConfigurationError, NonFiniteInputError
from .flight import (
    FlightCondition,
    ParameterVariation,
    StoresConfiguration,
    modal_parameters_at,
    reduced_model_at,
)
from .models import DEFAULT_NOISE, ArmaxModel, NoiseIntensities, discrete_intensities
from .sampled_plant import SampledPlant, check_sample_interval

__all__ = ["ReducedOrderPlant"]

_BLOCK = 4096


class ReducedOrderPlant(SampledPlant):
    """Simulated plant; ``output`` is ``y_t``, :meth:`advance` applies ``u_t``.

    Parameters
    ----------
    condition : FlightCondition
        Initial flight condition.
    noise : NoiseIntensities
        Continuous gust and sensor-noise intensities.
    seed : int
        Seed of the ``Generator(PCG64(seed))`` noise source.
    variation : float or ParameterVariation
        Fractional modal-parameter variation passed to
        :func:`~flutter_core.flight.reduced_model_at`.
    dt : float
        Sampling interval in seconds. The model (:func:`~flutter_core.flight.reduced_model_at`)
        and the noise variances ``V / dt``, ``W / dt`` follow it, so the continuous physics
        is the same at every ``dt``; it must give at least
        :data:`~flutter_core.sampled_plant.MIN_SAMPLES_PER_FLUTTER_PERIOD` samples per
        period of the flutter mode (carried or released, at the initial speed).

    Raises
    ------
    ConfigurationError
        On invalid arguments, or a ``dt`` too long for the flutter mode.
    """

    def __init__(
        self,
        *,
        condition: FlightCondition,
        noise: NoiseIntensities = DEFAULT_NOISE,
        seed: int = 0,
        variation: float | ParameterVariation = 0.0,
        dt: float = 0.01,
    ) -> None:
        if not isinstance(noise, NoiseIntensities):
            raise ConfigurationError("noise must be NoiseIntensities")
        self._variation = variation
        self._dt = float(dt)
        # The released wing's mode is the faster one (RELEASED_FREQUENCY_RATIO).
        fastest = max(
            modal_parameters_at(
                FlightCondition(condition.speed_ratio, stores), variation=variation
            ).natural_frequency
            for stores in StoresConfiguration
        )
        check_sample_interval(self._dt, fastest, "reduced-order plant")
        self._condition = condition
        self._model = reduced_model_at(condition, variation=variation, dt=self._dt)
        self._noise = noise
        v_var, w_var = discrete_intensities(noise, self._dt)
        self._v_std, self._w_std = math.sqrt(v_var), math.sqrt(w_var)
        self._rng = Generator(PCG64(seed))
        self._buffer = np.empty((0, 2))
        self._pos = 0
        v0, w0 = self._draw()
        self._y = w0  # y_0: only sensor noise, the mode starts at rest
        self._y1 = 0.0
        self._u1 = 0.0
        self._v1 = v0
        self._index = 0

    def _draw(self) -> tuple[float, float]:
        # Block draws: same stream as one-at-a-time draws, ~50x cheaper per step.
        if self._pos >= self._buffer.shape[0]:
            self._buffer = self._rng.standard_normal((_BLOCK, 2))
            self._pos = 0
        v, w = self._buffer[self._pos]
        self._pos += 1
        return float(v) * self._v_std, float(w) * self._w_std

    @property
    def model(self) -> ArmaxModel:
        """True ARMAX coefficients used for the next step."""
        return self._model

    @property
    def variation(self) -> float | ParameterVariation:
        """Parameter variation applied to every condition."""
        return self._variation

    def set_condition(self, condition: FlightCondition) -> None:
        """Change the coefficients from the next :meth:`advance` on; the state carries over."""
        self._model = reduced_model_at(condition, variation=self._variation, dt=self._dt)
        self._condition = condition

    def advance(self, u_applied: float) -> float:
        """Apply ``u_t`` and return ``y_{t+1}``.

        Raises
        ------
        NonFiniteInputError
            If ``u_applied`` is NaN or infinite; the plant does not move.
        """
        u = float(u_applied)
        if not math.isfinite(u):
            raise NonFiniteInputError(f"plant rejected non-finite control u={u}")
        m = self._model
        v, w = self._draw()
        y_next = (
            -m.a1 * self._y - m.a2 * self._y1 + m.b0 * (u + v) + m.b1 * (self._u1 + self._v1) + w
        )
        self._y1, self._y = self._y, y_next
        self._u1, self._v1 = u, v
        self._index += 1
        return y_next
