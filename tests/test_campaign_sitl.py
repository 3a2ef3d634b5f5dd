"""SITL over DDS: campaign points re-run as the node graph on a Dask cluster agree with the seam.

Three points, 3 s each, on a real two-worker ``LocalCluster``: a ramp whose supervisor
switches the STR to adaptive at V = Vf (sample 75), a stores release with the STR's beta
schedule (the documented one-sample difference of the release), and a full-order open loop
that diverges (sample 227). Each graph run is the real node graph (separate processes,
loopback DDS, lockstep) started by the runner inside a Dask worker, in a domain leased from
the host-wide allocator. Every lessee is told to try the same id first, so only the locks
keep two concurrent graphs apart: a broken allocator puts both on one domain.

A mapping that loses the seed runs another noise sequence: it must not agree. And a bag the
recorder could not complete (it can fall behind a lockstep plant under load) is not compared
but run again.
"""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest

from flutter_analysis.bagdata import load_run
from flutter_analysis.synth import simulate, write_run
from flutter_campaign import sitl
from flutter_campaign.cli import main
from flutter_campaign.engine import evaluate, open_client
from flutter_campaign.points import CampaignPoint
from flutter_campaign.simulate import SIMULATOR
from flutter_campaign.store import ResultStore, StoreIdentity, read_results

pytestmark = pytest.mark.timeout(180)

_RAMP = {"speed_profile": "ramp", "ramp_start_ratio": 0.9, "ramp_end_ratio": 1.3}
RAMP = CampaignPoint(controller="adaptive", seed=1, duration=3.0, ramp_duration=3.0, **_RAMP)
RELEASE = CampaignPoint(
    controller="adaptive",
    seed=4,
    duration=3.0,
    speed_ratio=0.95,
    release_time=1.5,
    adaptive_onset_speed_ratio=0.0,
)
OPEN_LOOP = CampaignPoint(
    plant="full_order", configuration=1, controller="open_loop", seed=1, duration=3.0
)


def test_graph_runs_on_the_cluster_agree_with_the_seam(tmp_path: Path) -> None:
    points = [RAMP, RELEASE, OPEN_LOOP]
    with open_client(workers=2, dashboard_address=":0") as client:
        batch = evaluate(points, client=client)
        with ResultStore(tmp_path) as store:  # the campaign's own rows, as `campaign run` has
            store.bind(StoreIdentity("sitl-test", "points", len(points), SIMULATOR))
            store.write_part(batch)
        table = sitl.run_sitl(
            points, batch, k=3, client=client, results_dir=tmp_path, domain_seed=0
        )
    rows = {r["id"]: r for r in table.to_pylist()}
    assert set(rows) == {p.id for p in points}
    for point in points:
        row = rows[point.id]
        assert row["error"] is None, row["error"]
        assert row["agree"], f"{point.controller}: {row['disagreement']}"
        # Exact: the same float64 operations on the same noise, float64 in the messages.
        assert row["max_abs_dy"] == 0.0 and row["max_abs_du"] == 0.0
        assert row["deadline_misses"] == 0
        print(f"{point.controller}: {row['attempts']} attempt(s), domain {row['domain_id']}")
        assert row["samples_compared"] == (227 if point is OPEN_LOOP else 300)
    ramp, release, open_loop = rows[RAMP.id], rows[RELEASE.id], rows[OPEN_LOOP.id]
    assert ramp["graph_switch_sample"] == ramp["reference_switch_sample"] == 75
    assert open_loop["graph_divergence_sample"] == 227 and open_loop["graph_diverged"]
    assert open_loop["exit_status"] == 0  # the batch verdict (diverged) is the graph's
    for row in (ramp, release, open_loop):  # the seam's protocol exactly: the seam's metrics
        for m in sitl.METRICS:
            assert sitl._same(row[f"graph_{m}"], row[f"reference_{m}"]), m
    # The release: the STR's beta schedule starts on the released wing's first output in
    # the graph as in the seam (sample 151 of a release at 150), so it agrees exactly too.
    assert release["graph_stable"] and release["samples_compared"] == 300
    # Two workers ran graphs at the same time, each in its own domain.
    assert len({r["worker_pid"] for r in rows.values()}) == 2
    spans = sorted((r["started"], r["ended"], r["domain_id"]) for r in rows.values())
    overlapping = [(a, b) for i, a in enumerate(spans) for b in spans[i + 1 :] if b[0] < a[1]]
    assert overlapping, f"no two graph runs overlapped: {spans}"
    for a, b in overlapping:
        assert a[2] != b[2], f"two concurrent graphs on domain {a[2]}"
    # The rows are next to the campaign's, out of the way of its readers.
    written = pq.read_table(tmp_path / sitl.SITL_DIR / "sitl.parquet")
    assert sorted(written.column("id").to_pylist()) == sorted(rows)
    assert Path(ramp["run_dir"], "bag", "metadata.yaml").is_file()
    assert pq.read_table(tmp_path).num_rows == read_results(tmp_path).num_rows == len(points)


def _seed_lost(point: CampaignPoint, *, expect: str | None = None) -> sitl.SitlScenario:
    plan = sitl.scenario_for(point, expect=expect)
    overrides = {k: v for k, v in plan.overrides.items() if k != "seed"}  # the base's seed: 1
    return sitl.SitlScenario(plan.base, overrides)


def test_a_mapping_that_loses_the_seed_does_not_agree(tmp_path: Path) -> None:
    point = CampaignPoint(controller="fixed_gain", seed=5, duration=2.0)
    row = sitl.run_point(point, output_root=tmp_path, mapping=_seed_lost)
    assert row["error"] is None, row["error"]
    assert not row["agree"]
    assert "y/u differ from sample 0" in row["disagreement"]  # y_0 is sensor noise alone
    assert row["max_abs_dy"] > 0.0


def test_a_bag_that_lost_samples_is_not_compared(tmp_path: Path) -> None:
    # A synthetic run folder of the same loop (flutter_analysis.synth; the plant publishes one
    # sample more than the seam records): complete, it agrees; with 50 sensor samples lost
    # (as a recorder behind the plant at its exit loses them), it is not a comparison.
    point = CampaignPoint(controller="fixed_gain", seed=1, duration=2.0)
    sim = simulate(steps=point.steps + 1, seed=1)
    full = load_run(write_run(tmp_path / "full", sim))
    assert sitl._recording_error(full, point, None) is None
    graph = sitl.graph_trajectory(full, point, divergence_sample=None)
    assert sitl.compare(graph, sitl.reference_trajectory(point), point)["agree"]
    lossy = load_run(write_run(tmp_path / "lossy", sim, drop_sequences=frozenset(range(150, 201))))
    assert "lacks 50 sensor samples" in (sitl._recording_error(lossy, point, None) or "")


CAMPAIGN = """
name: sitl-cli
duration: 2.0
seeds: [2]
controllers: [fixed_gain, indirect]
studies:
  - name: above-flutter
    plant: reduced
    factors:
      speed_ratio: 1.2
"""


def test_campaign_run_sitl(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The batch first; then `--sitl` with nothing left to run: it confirms on the cluster.
    # indirect has no node: the one runnable point is taken, the other left out with why.
    file = tmp_path / "c.yaml"
    file.write_text(CAMPAIGN)
    out = tmp_path / "results"
    common = ["run", str(file), "--out", str(out), "--workers", "1", "--no-progress"]
    assert main([*common, "--dashboard-address", ":0"]) == 0
    capsys.readouterr()
    assert main([*common, "--dashboard-address", ":0", "--sitl", "2"]) == 0
    printed = capsys.readouterr().out
    assert "nothing to run" in printed
    assert "sitl: 1 of 1 graph runs agree with the seam" in printed, printed
    assert "fixed_gain/stable" in printed and "max |dy| 0 g, |du| 0 rad over 200 samples" in printed
    assert "indirect has no node" in printed
    rows = pq.read_table(out / sitl.SITL_DIR / "sitl.parquet").to_pylist()
    assert [(r["controller"], r["agree"]) for r in rows] == [("fixed_gain", True)]
