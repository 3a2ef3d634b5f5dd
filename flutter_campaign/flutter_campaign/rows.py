"""The result row: its columns, and the table of a chunk of points.

A row is the point's ``id``, its factors (every :class:`~flutter_campaign.points.CampaignPoint`
field, ``study`` included) and the result columns of :data:`RESULT_SCHEMA`. A simulator (the
seam :func:`flutter_campaign.simulate.simulate_points`) returns only the result columns, one
row per point in the order of the points; :func:`to_table` joins them to the factors, so that
no simulator can mangle a factor or an id.

Result columns (definitions in ``flutter_campaign/README.md``):

========================  =====  ==========================================================
column                    unit   meaning
========================  =====  ==========================================================
``stable``                       no divergence, no error, and the run is not growing or
                                 saturating at its end
``diverged``                     ``|y|`` exceeded ``divergence_limit`` (the run stopped)
``divergence_time``       s      when it did (NaN if it did not)
``rms_y``                 g      over the run (inf if diverged)
``rms_u``                 rad    applied control, over the run (inf if diverged)
``saturated_pct``         %      samples with a saturated command (up to the divergence)
``max_abs_u``             rad    largest applied ``|u|`` (up to the divergence)
``cost_ratio``                   ``J/J*``: mean ``phi^2`` over the final window / ``Xi``
``settling_time``         s      after the last event (adaptive switch or release)
``adaptive_from``         s      when the controller began to adapt (NaN: never)
``error``                        why the run could not finish (null if it did)
========================  =====  ==========================================================
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import pyarrow as pa

from .errors import CampaignError
from .points import CampaignPoint

__all__ = [
    "POINT_SCHEMA",
    "RESULT_SCHEMA",
    "ROW_SCHEMA",
    "SimulatorOutput",
    "canonical_rows",
    "to_table",
]

#: The factor columns, in :class:`CampaignPoint` field order, after ``id``.
POINT_SCHEMA = pa.schema(
    [
        ("id", pa.string()),
        ("plant", pa.string()),
        ("configuration", pa.int64()),
        ("controller", pa.string()),
        ("seed", pa.int64()),
        ("duration", pa.float64()),
        ("dt", pa.float64()),
        ("speed_profile", pa.string()),
        ("speed_ratio", pa.float64()),
        ("ramp_start_ratio", pa.float64()),
        ("ramp_end_ratio", pa.float64()),
        ("ramp_duration", pa.float64()),
        ("ramp_start_time", pa.float64()),
        ("release_time", pa.float64()),
        ("variation_frequency", pa.float64()),
        ("variation_damping", pa.float64()),
        ("variation_gain", pa.float64()),
        ("flutter_speed_error", pa.float64()),
        ("gust_intensity", pa.float64()),
        ("sensor_noise_intensity", pa.float64()),
        ("beta", pa.float64()),
        ("lambda_prime", pa.float64()),
        ("p0_choice", pa.string()),
        ("trace_limit", pa.float64()),
        ("adaptive_onset_speed_ratio", pa.float64()),
        ("divergence_limit", pa.float64()),
        ("study", pa.string()),
    ]
)

#: The columns a simulator returns, per point.
RESULT_SCHEMA = pa.schema(
    [
        ("stable", pa.bool_()),
        ("diverged", pa.bool_()),
        ("divergence_time", pa.float64()),
        ("rms_y", pa.float64()),
        ("rms_u", pa.float64()),
        ("saturated_pct", pa.float64()),
        ("max_abs_u", pa.float64()),
        ("cost_ratio", pa.float64()),
        ("settling_time", pa.float64()),
        ("adaptive_from", pa.float64()),
        ("error", pa.string()),
    ]
)

#: A written row: id, factors, results.
ROW_SCHEMA = pa.schema([*POINT_SCHEMA, *RESULT_SCHEMA])

#: What a simulator may return: a table or a list of mappings with the result columns.
SimulatorOutput = pa.Table | Sequence[Mapping[str, Any]]

_FLOAT_RESULTS = tuple(f.name for f in RESULT_SCHEMA if pa.types.is_floating(f.type))


def _result_columns(output: SimulatorOutput, n: int) -> dict[str, list[Any]]:
    if isinstance(output, pa.Table):
        missing = [f.name for f in RESULT_SCHEMA if f.name not in output.column_names]
        if missing:
            raise CampaignError(f"simulator output lacks the columns {missing}")
        cols = {f.name: output.column(f.name).to_pylist() for f in RESULT_SCHEMA}
        ids = output.column("id").to_pylist() if "id" in output.column_names else None
    else:
        rows = list(output)
        missing = sorted({f.name for f in RESULT_SCHEMA} - set().union(*map(set, rows or [{}])))
        if rows and missing:
            raise CampaignError(f"simulator output lacks the columns {missing}")
        cols = {f.name: [r[f.name] for r in rows] for f in RESULT_SCHEMA}
        ids = [r["id"] for r in rows] if rows and all("id" in r for r in rows) else None
    if len(cols["stable"]) != n:
        raise CampaignError(f"simulator returned {len(cols['stable'])} rows for {n} points")
    cols["_ids"] = ids  # type: ignore[assignment]
    return cols


def to_table(points: Sequence[CampaignPoint], output: SimulatorOutput) -> pa.Table:
    """The rows (:data:`ROW_SCHEMA`) of ``points`` and a simulator's ``output`` for them.

    Raises
    ------
    CampaignError
        If the output has a different number of rows, lacks a result column, or carries ids
        that are not the points' ids in order.
    """
    cols = _result_columns(output, len(points))
    ids = [p.id for p in points]
    given = cols.pop("_ids")
    if given is not None and list(given) != ids:
        raise CampaignError("simulator output rows are not in the order of the points")
    data: dict[str, list[Any]] = {"id": ids}
    dicts = [p.to_dict() for p in points]
    for f in POINT_SCHEMA:
        if f.name != "id":
            data[f.name] = [d[f.name] for d in dicts]
    for name in _FLOAT_RESULTS:
        data[name] = [math.nan if v is None else float(v) for v in cols[name]]
    for f in RESULT_SCHEMA:
        if f.name not in _FLOAT_RESULTS:
            data[f.name] = cols[f.name]
    return pa.Table.from_pydict(data, schema=ROW_SCHEMA)


def canonical_rows(table: pa.Table) -> list[tuple[Any, ...]]:
    """The rows as tuples sorted by id, NaN replaced by the string ``"nan"``.

    Two tables hold the same results exactly when their canonical rows are equal (Arrow's
    own equality holds NaN unequal to itself). The ``study`` label is left out: it does not
    enter a run.
    """
    names = [n for n in table.column_names if n != "study"]
    rows = table.select(names).sort_by("id").to_pylist()
    return [
        tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in r.values())
        for r in rows
    ]
