"""``campaign``: check or run a flight-envelope campaign file.

::

    campaign check CAMPAIGN.yaml                 # validate; points per study, what is left out
    campaign run CAMPAIGN.yaml [--out DIR] [--workers N] [--chunk N]
                               [--simulator batch|scalar]
                               [--scheduler ADDRESS] [--dashboard-address ADDR]
                               [--no-progress] [--extend]

``run`` starts an embedded Dask cluster (``--workers`` processes, one thread each) unless
``--scheduler`` names a running one. Rows go to ``--out`` (default
``campaign_results/<name>``); running the same command again resumes: ids already written are
skipped. ``--simulator`` picks the seam's simulator (``batch``, the default, or ``scalar``); a
results directory holds the rows of one only. Exit status: 0 done, 1 runtime failure, 2
invalid campaign file or arguments, 130 interrupted (the rows written so far are kept).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from . import simulate
from .engine import DEFAULT_CHUNK, dashboard_status, open_client, run_campaign
from .errors import CampaignError, CampaignFileError
from .spec import Campaign, Expansion, load_campaign
from .store import ResultStore, StoreIdentity

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="campaign", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="validate a campaign file and count its runs")
    check.add_argument("campaign", type=Path)
    run = sub.add_parser("run", help="run (or resume) a campaign")
    run.add_argument("campaign", type=Path)
    run.add_argument("--out", type=Path, help="results directory [campaign_results/<name>]")
    run.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="embedded cluster: worker processes [%(default)s]",
    )
    run.add_argument(
        "--chunk",
        type=int,
        help=f"points per task [{DEFAULT_CHUNK} batch, {simulate.DEFAULT_CHUNKS['scalar']} scalar]",
    )
    run.add_argument(
        "--simulator",
        choices=simulate.SIMULATORS,
        default=simulate.DEFAULT_SIMULATOR,
        help="the seam's simulator: the batch simulator or the scalar core [%(default)s]",
    )
    run.add_argument(
        "--scheduler", metavar="ADDRESS", help="join a running Dask scheduler (tcp://host:8786)"
    )
    run.add_argument(
        "--dashboard-address",
        default=":8787",
        help="embedded cluster: dashboard address, 'none' for none [%(default)s]",
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument(
        "--extend",
        action="store_true",
        help="accept a results directory of this campaign with another set of points",
    )
    return p


def _summary(campaign: Campaign, expansion: Expansion) -> str:
    lines = [f"campaign {campaign.name}: {len(expansion.points)} runs ({expansion.point_set})"]
    for study in campaign.studies:
        n = expansion.per_study.get(study.name, 0)
        lines.append(
            f"  {study.name} ({study.plant}): {n} runs; {', '.join(study.controllers)}; "
            f"{len(study.seeds)} seeds"
        )
    for (study, reason), n in expansion.skipped.items():
        lines.append(f"  left out in {study}: {n} runs ({reason})")
    if expansion.duplicates:
        lines.append(f"  {expansion.duplicates} duplicate runs merged (same factors)")
    return "\n".join(lines)


def _run(args: argparse.Namespace, campaign: Campaign, expansion: Expansion) -> int:
    chunk = simulate.DEFAULT_CHUNKS[args.simulator] if args.chunk is None else args.chunk
    if chunk < 1 or args.workers < 1:
        print("campaign: --chunk and --workers must be >= 1", file=sys.stderr)
        return 2
    out = args.out or Path("campaign_results") / campaign.name
    simulator = simulate.simulator_id(args.simulator)
    identity = StoreIdentity(campaign.name, expansion.point_set, len(expansion.points), simulator)
    with ResultStore(out) as store:
        old = store.identity
        if old is not None and store.rows and old.simulator != simulator:
            names = [n for n in simulate.SIMULATORS if simulate.simulator_id(n) == old.simulator]
            hint = f"rerun with --simulator {names[0]}, or " if names else ""
            print(
                f"campaign: {out} holds rows of simulator {old.simulator!r}; "
                f"{hint}use a new results directory",
                file=sys.stderr,
            )
            return 2
        done = len({p.id for p in expansion.points} & store.done_ids())
        print(f"results: {out} ({done} of {len(expansion.points)} runs already written)")
        if done == len(expansion.points):
            store.bind(identity, extend=args.extend)
            print("nothing to run")
            return 0
        dashboard = None if args.dashboard_address.lower() == "none" else args.dashboard_address
        with open_client(
            scheduler=args.scheduler, workers=args.workers, dashboard_address=dashboard
        ) as client:
            workers = len(client.nthreads())
            where = args.scheduler or "embedded cluster"
            print(
                f"cluster: {where}, {workers} workers; chunks of {chunk} runs; "
                f"simulator {args.simulator} ({simulator})"
            )
            print(dashboard_status(client), flush=True)
            result = run_campaign(
                expansion.points,
                store,
                identity=identity,
                client=client,
                chunk=chunk,
                extend=args.extend,
                progress=not args.no_progress,
                simulator=args.simulator,
            )
    print(
        f"done: {result.ran} runs in {result.seconds:.1f} s ({result.runs_per_second:.1f} runs/s); "
        f"{store.rows} of {result.total} written in {out}"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``campaign`` console script."""
    args = _parser().parse_args(argv)
    try:
        campaign = load_campaign(args.campaign)
        expansion = campaign.expand()
        print(_summary(campaign, expansion), flush=True)
        if args.command == "check":
            return 0
        return _run(args, campaign, expansion)
    except CampaignFileError as exc:
        print(f"campaign: {exc}", file=sys.stderr)
        return 2
    except CampaignError as exc:
        print(f"campaign: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("campaign: interrupted; the rows written are kept, rerun to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
