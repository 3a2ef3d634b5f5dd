"""Flight-envelope campaigns of flutter-str on Dask (ROS-free; depends on flutter_core only).

A campaign file (:mod:`.spec`) declares factors as grids or Latin-hypercube / random samples
and the controllers to compare; it expands into :class:`CampaignPoint` runs with stable ids.
The engine (:mod:`.engine`) runs them in chunks on a Dask cluster through the simulator seam
(:func:`.simulate.simulate_points`: the batch simulator by default, or the scalar core;
:mod:`.lanes` turns points into batch lanes) and writes one Parquet part per finished chunk
(:mod:`.store`), so that a campaign resumes where it stopped. ``campaign`` is the command
(:mod:`.cli`); ``flutter_campaign/README.md`` documents the file format and the rows.
"""

from __future__ import annotations

from .engine import (
    DEFAULT_CHUNK,
    CampaignRun,
    chunked,
    dashboard_status,
    evaluate,
    evaluate_chunks,
    open_client,
    run_campaign,
    run_chunk,
)
from .errors import CampaignError, CampaignFileError, EngineError, PointError, ResultsError
from .lanes import lane_spec
from .points import CONTROLLERS, PLANTS, CampaignPoint, design_lambda_prime, undefined_reason
from .rows import POINT_SCHEMA, RESULT_SCHEMA, ROW_SCHEMA, canonical_rows, to_table
from .simulate import SIMULATOR, SIMULATORS, simulate_points, simulator_id
from .spec import FACTORS, Campaign, Expansion, Study, load_campaign, parse_campaign
from .store import ResultStore, StoreIdentity, read_results

__all__ = [
    "CONTROLLERS",
    "DEFAULT_CHUNK",
    "FACTORS",
    "PLANTS",
    "POINT_SCHEMA",
    "RESULT_SCHEMA",
    "ROW_SCHEMA",
    "SIMULATOR",
    "SIMULATORS",
    "Campaign",
    "CampaignError",
    "CampaignFileError",
    "CampaignPoint",
    "CampaignRun",
    "EngineError",
    "Expansion",
    "PointError",
    "ResultStore",
    "ResultsError",
    "StoreIdentity",
    "Study",
    "canonical_rows",
    "chunked",
    "dashboard_status",
    "design_lambda_prime",
    "evaluate",
    "evaluate_chunks",
    "lane_spec",
    "load_campaign",
    "open_client",
    "parse_campaign",
    "read_results",
    "run_campaign",
    "run_chunk",
    "simulate_points",
    "simulator_id",
    "to_table",
    "undefined_reason",
]
