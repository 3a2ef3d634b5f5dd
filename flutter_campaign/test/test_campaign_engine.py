"""The engine on real clusters: determinism, a worker killed mid-campaign, and resume after
the campaign process itself is killed (SIGKILL).

Each test compares with the rows of the same points computed in this process in one chunk
(:func:`run_chunk`), i.e. an uninterrupted run of the same seam. Runs are short (2-3 s of
simulated time) and clusters small (1-2 workers), so the module takes well under a minute.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow as pa
import pytest

import flutter_campaign
import flutter_core
from flutter_campaign.engine import (
    dashboard_status,
    evaluate,
    open_client,
    run_campaign,
    run_chunk,
)
from flutter_campaign.points import CampaignPoint
from flutter_campaign.rows import canonical_rows
from flutter_campaign.simulate import SIMULATOR
from flutter_campaign.spec import load_campaign
from flutter_campaign.store import ResultStore, StoreIdentity

if TYPE_CHECKING:
    from distributed import Client

pytestmark = pytest.mark.timeout(120)


def _points() -> list[CampaignPoint]:
    """A mix of plants, controllers, profiles and seeds; about 40 ms of work each."""
    pts = [
        CampaignPoint(controller=c, seed=s, duration=3.0, speed_ratio=r, variation_gain=g)
        for c in ("open_loop", "fixed_gain", "adaptive", "indirect")
        for s in (0, 1)
        for r, g in ((1.3, 0.0), (1.1, -0.2))
    ]
    pts += [
        CampaignPoint(
            plant="full_order",
            configuration=k,
            controller=c,
            seed=s,
            duration=3.0,
            speed_profile="ramp",
            ramp_duration=3.0,
        )
        for k in (1, 2)
        for c in ("fixed_gain", "adaptive", "indirect")
        for s in (0, 1)
    ]
    return pts


POINTS = _points()


@pytest.fixture(scope="module")
def reference() -> list[tuple[object, ...]]:
    """The rows of POINTS in one in-process chunk."""
    return canonical_rows(run_chunk(POINTS))


@pytest.fixture(scope="module")
def client() -> Iterator[Client]:
    with open_client(workers=2, dashboard_address=":0") as c:
        yield c


def test_rows_depend_only_on_the_points(
    client: Client, reference: list[tuple[object, ...]]
) -> None:
    # Two worker processes, chunks of 3 and of 7 (reversed order), against one chunk in this
    # process. (The resume test adds a one-worker cluster.)
    by3 = evaluate(POINTS, client=client, chunk=3)
    assert by3.column("id").to_pylist() == [p.id for p in POINTS]  # in the points' order
    by7 = evaluate(POINTS[::-1], client=client, chunk=7)
    assert canonical_rows(by3) == reference
    assert canonical_rows(by7) == reference


def test_a_worker_killed_mid_campaign_loses_no_result(
    client: Client, reference: list[tuple[object, ...]], tmp_path: Path
) -> None:
    killed: list[tuple[str, tuple[str, ...]]] = []

    def kill_a_busy_worker(_table: pa.Table) -> None:
        if killed:
            return
        busy = {w: keys for w, keys in client.processing().items() if keys}
        if not busy:
            return
        worker, keys = next(iter(busy.items()))
        pid = client.run(os.getpid, workers=[worker])[worker]
        os.kill(pid, signal.SIGKILL)
        killed.append((worker, tuple(keys)))

    identity = StoreIdentity("kill", "x", len(POINTS), SIMULATOR)
    with ResultStore(tmp_path) as store:
        run = run_campaign(
            POINTS,
            store,
            identity=identity,
            client=client,
            chunk=4,
            progress=False,
            on_part=kill_a_busy_worker,
        )
        rows = store.read()
    assert killed, "no worker was busy when the first chunk finished: nothing was tested"
    assert run.ran == len(POINTS)
    ids = rows.column("id").to_pylist()
    assert len(ids) == len(set(ids)) == len(POINTS)
    assert canonical_rows(rows) == reference


CAMPAIGN = """\
name: resume
duration: 3.0
replicates: 3
controllers: [fixed_gain, adaptive, indirect]
studies:
  - name: reduced
    plant: reduced
    factors:
      speed_ratio: {values: [0.95, 1.1, 1.3]}
  - name: full
    plant: full_order
    factors:
      configuration: {values: [1, 2]}
      speed_profile: ramp
      ramp_duration: 3.0
"""


def _cli(campaign: Path, out: Path, log: Path, *cluster: str) -> subprocess.Popen[bytes]:
    """``campaign run`` in its own process group, output to ``log``."""
    paths = [str(Path(m.__file__).resolve().parents[1]) for m in (flutter_campaign, flutter_core)]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([*paths, os.environ.get("PYTHONPATH", "")]))
    argv = [sys.executable, "-m", "flutter_campaign.cli", "run", str(campaign), "--out", str(out)]
    argv += ["--chunk", "2", "--no-progress", *cluster]
    with log.open("wb") as f:
        return subprocess.Popen(
            argv, stdout=f, stderr=subprocess.STDOUT, env=env, start_new_session=True
        )


def _kill_group(proc: subprocess.Popen[bytes]) -> None:
    """SIGKILL what is left of the campaign's process group (its orphaned workers)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)


def test_a_killed_campaign_resumes_without_losing_or_repeating_a_run(
    client: Client, tmp_path: Path
) -> None:
    # First run: the default embedded cluster (one worker), SIGKILLed mid-way with it. Resume:
    # the same command joined to a running cluster (--scheduler), as on a shared cluster.
    campaign = tmp_path / "resume.yaml"
    campaign.write_text(CAMPAIGN)
    points = load_campaign(campaign).expand().points  # 27 reduced + 18 full order
    out = tmp_path / "results"
    first = _cli(campaign, out, tmp_path / "first.log", "--workers", "1")
    try:
        deadline = time.monotonic() + 90.0
        while len(list(out.glob("part-*.parquet"))) < 3 and time.monotonic() < deadline:
            assert first.poll() is None, (tmp_path / "first.log").read_text()
            time.sleep(0.01)
        first.send_signal(signal.SIGKILL)  # the campaign process, mid-way
        assert first.wait(timeout=30) == -signal.SIGKILL
    finally:
        _kill_group(first)
    with ResultStore(out) as store:
        at_kill = store.rows
    assert 0 < at_kill < len(points), f"{at_kill} of {len(points)}: the kill was not mid-way"

    second = _cli(campaign, out, tmp_path / "second.log", "--scheduler", client.scheduler.address)
    try:
        assert second.wait(timeout=90) == 0, (tmp_path / "second.log").read_text()
    finally:
        _kill_group(second)
    log = (tmp_path / "second.log").read_text()
    assert f"({at_kill} of {len(points)} runs already written)" in log

    with ResultStore(out) as store:
        rows = store.read()
    ids = rows.column("id").to_pylist()
    assert len(ids) == len(set(ids)), "a run was written twice"
    assert set(ids) == {p.id for p in points}, "a run was lost"
    assert canonical_rows(rows) == canonical_rows(run_chunk(points))


def test_the_dashboard_line_says_why_there_is_none(client: Client) -> None:
    line = dashboard_status(client)
    if importlib.util.find_spec("bokeh") is None:
        assert "not available (bokeh is not installed" in line
        assert "/info/main/workers.html" in line
    else:
        assert line.startswith("dashboard: http")
