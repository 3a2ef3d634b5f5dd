"""``campaign report``: end to end on the smoke campaign, and its exit statuses."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import flutter_campaign
import flutter_core
from flutter_campaign.cli import main

SMOKE = Path(__file__).resolve().parents[1] / "campaigns" / "smoke.yaml"


@pytest.fixture(scope="module")
def smoke_results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``campaign run campaigns/smoke.yaml`` (60 runs, 2 workers) into a temporary directory."""
    out = tmp_path_factory.mktemp("smoke") / "results"
    paths = [str(Path(m.__file__).resolve().parents[1]) for m in (flutter_campaign, flutter_core)]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([*paths, os.environ.get("PYTHONPATH", "")]))
    argv = [sys.executable, "-m", "flutter_campaign.cli", "run", str(SMOKE), "--out", str(out)]
    argv += ["--workers", "2", "--no-progress", "--dashboard-address", "none"]
    done = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=240, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    return out


def test_report_of_the_smoke_campaign_has_the_tables_and_figures(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "report"
    assert main(["report", str(smoke_results), "--out", str(out)]) == 0
    assert f"report: {out / 'report.md'}" in capsys.readouterr().out
    text = (out / "report.md").read_text()
    assert text.startswith("# Flight-envelope report: smoke")
    assert "60 runs in 4 studies" in text
    for study in ("reduced-speeds", "reduced-errors", "reduced-release", "full-order-ramp"):
        assert f"## Study `{study}`" in text
    # The speed grid of reduced-speeds: every controller stable at 0.95 (2 seeds); open loop
    # diverges at 1.3 Vf (flutter), so its boundary is 1.3 and the last passing 0.95.
    assert "| V/Vf [-] | open loop | fixed gain (GMV) | STR (adaptive) | indirect STR |" in text
    assert "| 1.3 | **0.00** [0.00, 0.66] 0/2 | " in text
    assert (
        "| `reduced-speeds` | open loop | speed_ratio | all | 1.3 | **0.00** [0.00, 0.66] 0/2 "
        in (text)
    )
    # lqg is not defined on the reduced plant: its column exists only in the full-order study.
    assert "| stores configuration | λ′ [g/rad] | open loop |" in text
    assert "## Stability boundaries (P(stable) < 0.95)" in text
    assert "## Cost of the stable runs" in text
    assert "J/J* is NaN by definition" in text
    assert "| `full-order-ramp` | full_order | STR (adaptive) | rms y / rms y(LQG) |" in text
    assert "| `reduced-speeds` | reduced | fixed gain (GMV) | J/J* | 4 | 4 |" in text
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert "reduced-speeds-speed_ratio.png" in figures
    assert "full-order-ramp-heatmap.png" in figures
    for name in figures:
        assert f"(figures/{name})" in text


def test_report_options_and_exit_statuses(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r"
    assert main(["report", str(tmp_path / "nothing"), "--out", str(out)]) == 1
    assert "no result rows" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # argparse: a bad --bins is a usage error
        main(["report", str(smoke_results), "--out", str(out), "--bins", "speed_ratio=1,0"])
    assert exc.value.code == 2
    assert main(["report", str(smoke_results), "--out", str(out), "--axis", "speed"]) == 2
    assert "not a factor column" in capsys.readouterr().err
    args = ["report", str(smoke_results), "--out", str(out), "--threshold", "0.4"]
    assert main([*args, "--bins", "speed_ratio=0.9,1.0,1.4"]) == 0
    text = (out / "report.md").read_text()
    assert "| [0.9, 1) | 1.00 [0.34, 1.00] 2/2 |" in text
    assert "P(stable) < 0.4" in text
