"""The ``campaign`` command without a cluster: ``check``, and its exit codes."""

from __future__ import annotations

from pathlib import Path

import pytest

from flutter_campaign import cli, engine, spec
from flutter_campaign.cli import main
from flutter_campaign.simulate import SIMULATOR
from flutter_campaign.store import ResultStore, StoreIdentity

SMOKE = Path(__file__).resolve().parents[1] / "campaigns" / "smoke.yaml"


def test_check_counts_the_runs_and_says_what_is_left_out(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["check", str(SMOKE)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("campaign smoke: 60 runs")
    assert "full-order-ramp (full_order): 20 runs" in out
    assert "left out in reduced-speeds: 4 runs (lqg is defined on the full-order plant only)" in out


def test_an_invalid_file_exits_2_with_the_reason(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(SMOKE.read_text().replace("replicates: 2", "replicate: 2"))
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml: unknown key 'replicate' (did you mean 'replicates'?)" in err
    assert main(["run", str(bad), "--out", str(tmp_path / "r")]) == 2
    assert not (tmp_path / "r").exists()  # refused before anything is written


def test_run_with_everything_written_starts_no_cluster(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    campaign = spec.load_campaign(SMOKE)
    small = campaign.expand()  # 60 runs of 4 s
    out = tmp_path / "r"
    with ResultStore(out) as store:
        store.bind(StoreIdentity("smoke", small.point_set, len(small.points), SIMULATOR))
        store.write_part(engine.run_chunk(small.points))

    def no_cluster(**_kw: object) -> None:
        raise AssertionError("a cluster was started")

    monkeypatch.setattr(cli, "open_client", no_cluster)
    assert main(["run", str(SMOKE), "--out", str(out)]) == 0
    assert "(60 of 60 runs already written)" in capsys.readouterr().out
