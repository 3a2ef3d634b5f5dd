"""Campaign points as batch lanes: :func:`lane_spec` (CampaignPoint -> LaneSpec) and routing.

The batch seam (:mod:`flutter_campaign.simulate`) runs a point as one lane of
:func:`flutter_core.batch.simulate_batch`. :func:`lane_spec` gives the lane that runs the
point's protocol, the one the scalar seam builds (``simulate._simulate_one``), factor by factor:

==============================  ==============================================================
point factor                    :class:`~flutter_core.batch_spec.LaneSpec`
==============================  ==============================================================
``plant``, ``configuration``    ``plant``, ``configuration`` (1 on the reduced plant)
``controller``                  ``controller`` (``lqg``: none, see :func:`scalar_reason`)
``speed_profile`` constant      ``speed = SpeedProfile.constant(speed_ratio)``
``speed_profile`` ramp          ``speed = SpeedProfile.ramp(start, end, duration, t0)``
``release_time``                ``release_time`` (on the sample grid already);
                                ``signal_release`` only for ``adaptive`` (its beta schedule;
                                the scalar seam signals no other controller)
``adaptive_onset_speed_ratio``  ``adapt_from = onset_index * dt`` for ``adaptive`` and
                                ``indirect``; ``= duration`` (the switch sample ``steps``
                                never comes) when the run never reaches the onset speed
``variation_*`` (reduced)       ``variation = ParameterVariation(frequency, damping, gain)``
``flutter_speed_error`` (full)  ``variation = flutter_speed_error``
``gust_intensity``,             ``noise``; ``design_noise`` stays the default, as the scalar
``sensor_noise_intensity``      seam's ``StrConfig``
``beta``, ``lambda_prime``,     ``beta``, ``lambda_prime`` (resolved by the point),
``p0_choice``, ``trace_limit``  ``p0_choice``, ``trace_limit``
``seed``, ``duration``, ``dt``, the same fields
``divergence_limit``
(none)                          ``b0_bar = None``, ``actuator_limit = 0.1``,
                                ``release_beta_min = 0.5``: the scalar seam's ``StrConfig``
                                defaults (0.1 rad is also the full-order study's limit)
==============================  ==============================================================

What a lane cannot express, and what therefore runs on the scalar path:

* **the LQG reference** (``lqg``): the batch simulator has no LQG controller;
* **a point the lane refuses** (:class:`~flutter_core.errors.ConfigurationError` from
  ``LaneSpec``, or from ``simulate_batch`` when it builds the lane, e.g. a flight condition
  of the run that is not oscillatory): the scalar path reports the core's own refusal as the
  row's ``error``;
* **an RLS breakdown** (a lane that ends ``ESTIMATOR_FAILED``): the batch freezes the lane,
  the scalar STR's health monitor carries on and the scalar indirect controller raises (the
  row's ``error``), so the seam reruns the point on the scalar path;
* **the STR's safeguards** (plausibility gate, Huber-weighted update with gross-error
  exclusion, health monitor; ``docs/str-safety.md``) are in the lanes: ``LaneSpec``'s
  defaults are :class:`~flutter_core.selftuner.StrConfig`'s, so a ``fixed_gain`` or
  ``adaptive`` lane is the scalar STR of the same point, gate, robust update, health
  monitor and fallback included (``docs/batch-simulator.md``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flutter_core.errors import FlutterCoreError
from flutter_core.flight import ParameterVariation
from flutter_core.selftuner import P0Choice

from .points import CampaignPoint

if TYPE_CHECKING:
    from flutter_core.batch_spec import LaneSpec

__all__ = ["BATCH_CONTROLLERS", "lane_spec", "scalar_reason", "try_lane_spec"]

#: Controllers the batch simulator has (``lqg`` runs on the scalar path).
BATCH_CONTROLLERS = ("open_loop", "fixed_gain", "adaptive", "indirect")


def scalar_reason(point: CampaignPoint) -> str | None:
    """Why ``point`` runs on the scalar path before any lane is tried, or ``None``."""
    if point.controller not in BATCH_CONTROLLERS:
        return f"the batch simulator has no {point.controller} controller"
    return None


def lane_spec(point: CampaignPoint) -> LaneSpec:
    """The batch lane of ``point`` (module docstring).

    Raises
    ------
    flutter_core.errors.ConfigurationError
        If the lane refuses the point (then run it on the scalar path).
    ValueError
        If ``point``'s controller has no lane (:func:`scalar_reason`).
    """
    from flutter_core.batch_spec import LaneSpec, SpeedProfile  # noqa: PLC0415 - loads numba

    reason = scalar_reason(point)
    if reason is not None:
        raise ValueError(reason)
    if point.speed_ratio is not None:
        speed = SpeedProfile.constant(point.speed_ratio)
    else:
        speed = SpeedProfile.ramp(
            start=float(point.ramp_start_ratio),  # type: ignore[arg-type]
            end=float(point.ramp_end_ratio),  # type: ignore[arg-type]
            duration=float(point.ramp_duration),  # type: ignore[arg-type]
            t0=float(point.ramp_start_time),  # type: ignore[arg-type]
        )
    adapt_from = None
    if point.controller in ("adaptive", "indirect"):
        onset = point.onset_index
        adapt_from = point.duration if onset is None else onset * point.dt
    variation: float | ParameterVariation = point.variation
    full = point.plant == "full_order"
    return LaneSpec(
        plant=point.plant,
        configuration=int(point.configuration or 1) if full else 1,
        controller=point.controller,
        speed=speed,
        release_time=point.release_time,
        signal_release=point.controller == "adaptive",
        adapt_from=adapt_from,
        variation=variation,
        noise=point.noise,
        beta=point.beta,
        lambda_prime=point.lambda_prime,
        p0_choice=P0Choice(point.p0_choice),
        trace_limit=point.trace_limit,
        seed=point.seed,
        duration=point.duration,
        dt=point.dt,
        divergence_limit=point.divergence_limit,
    )


def try_lane_spec(point: CampaignPoint) -> LaneSpec | None:
    """:func:`lane_spec`, or ``None`` where the point must run on the scalar path."""
    if scalar_reason(point) is not None:
        return None
    try:
        return lane_spec(point)
    except FlutterCoreError:
        return None
