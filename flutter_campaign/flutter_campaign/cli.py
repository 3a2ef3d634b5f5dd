"""``campaign``: check or run a flight-envelope campaign file.

::

    campaign check CAMPAIGN.yaml                 # validate; points per study, what is left out
    campaign run CAMPAIGN.yaml [--out DIR] [--workers N] [--chunk N]
                               [--simulator batch|scalar]
                               [--scheduler ADDRESS] [--dashboard-address ADDR]
                               [--no-progress] [--extend] [--sitl K [--sitl-seed S]]
    campaign report RESULTS_DIR --out DIR [--threshold P] [--bins NAME=EDGES|qN ...]
                               [--axis NAME ...] [--heatmap X[,Y]]
    campaign worst SEARCH.yaml [--check] [--out DIR] [--workers N] [--chunk N]
                               [--scheduler ADDRESS] [--dashboard-address ADDR]
                               [--no-monte-carlo] [--figure PNG] [--confirm N]

``run`` starts an embedded Dask cluster (``--workers`` processes, one thread each) unless
``--scheduler`` names a running one. Rows go to ``--out`` (default
``campaign_results/<name>``); running the same command again resumes: ids already written are
skipped. ``--simulator`` picks the seam's simulator (``batch``, the default, or ``scalar``); a
results directory holds the rows of one only. ``--sitl K`` then re-runs K of the points as
the node graph over DDS and compares (:mod:`flutter_campaign.sitl`, ``docs/sitl.md``). Exit
status: 0 done, 1 runtime failure, 2 invalid campaign file or arguments, 3 a SITL graph run
disagrees with the seam, 130 interrupted (the rows written so far are kept). ``report``
writes the envelope report of a results directory (:mod:`.envelope`,
:mod:`.envelope_report`): exit 1 if it holds no rows.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from . import simulate, worst_case
from .engine import DEFAULT_CHUNK, dashboard_status, open_client, run_campaign
from .envelope import DEFAULT_THRESHOLD, Binning, compute_envelope
from .envelope_report import write_report
from .errors import CampaignError, CampaignFileError
from .spec import Campaign, Expansion, load_campaign
from .store import MANIFEST, ResultStore, StoreIdentity, read_results

if TYPE_CHECKING:
    from distributed import Client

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
    run.add_argument(
        "--sitl",
        type=int,
        default=0,
        metavar="K",
        help="then re-run K points as the node graph over DDS and compare (docs/sitl.md)",
    )
    run.add_argument(
        "--sitl-seed", type=int, default=0, help="seed of the SITL point choice [%(default)s]"
    )
    _add_report(sub)
    _add_worst(sub)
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
    if chunk < 1 or args.workers < 1 or args.sitl < 0:
        print("campaign: --chunk and --workers must be >= 1, --sitl >= 0", file=sys.stderr)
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
            if not args.sitl:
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
                f"done: {result.ran} runs in {result.seconds:.1f} s "
                f"({result.runs_per_second:.1f} runs/s); "
                f"{store.rows} of {result.total} written in {out}",
                flush=True,
            )
            if args.sitl:
                from .sitl import confirm  # noqa: PLC0415 - the DDS path only

                return confirm(
                    expansion.points,
                    store.read(),
                    k=args.sitl,
                    seed=args.sitl_seed,
                    client=client,
                    results_dir=out,
                )
    return 0


def _bins(text: str) -> tuple[str, Binning]:
    name, sep, spec = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected NAME=EDGES or NAME=qN, got {text!r}")
    try:
        return name.strip(), Binning.parse(spec)
    except CampaignError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def _add_report(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    report = sub.add_parser("report", help="envelope report (figures, markdown) of results")
    report.add_argument("results", type=Path, help="results directory (Parquet parts)")
    report.add_argument("--out", type=Path, required=True, help="report directory")
    report.add_argument(
        "--threshold",
        type=float,
        default=DEFAULT_THRESHOLD,
        help="P(stable) below which a level fails [%(default)s]",
    )
    report.add_argument(
        "--bins",
        type=_bins,
        action="append",
        default=[],
        metavar="NAME=EDGES|qN",
        help="bin a factor: edges 0.8,1,1.2 or N quantile bins (repeatable)",
    )
    report.add_argument(
        "--axis", action="append", default=[], help="also a boundary along this factor"
    )
    report.add_argument("--heatmap", metavar="X[,Y]", help="heatmap factors (columns, rows)")
    report.set_defaults(handler=_report)


def _report(args: argparse.Namespace) -> int:
    try:
        rows = read_results(args.results)
        if not rows.num_rows:
            print(f"campaign: no result rows in {args.results}", file=sys.stderr)
            return 1
        envelope = compute_envelope(
            rows,
            threshold=args.threshold,
            bins=dict(args.bins),
            axes=args.axis,
            heatmap=args.heatmap.split(",") if args.heatmap else (),
        )
        manifest = args.results / MANIFEST
        about = json.loads(manifest.read_text()) if manifest.exists() else {}
        name = about.get("campaign") if isinstance(about, dict) else None
        files = write_report(
            envelope, args.out, title=name or args.results.name, source=f" ({args.results})"
        )
    except CampaignError as exc:  # ValueError ones (options) are the user's: exit 2
        print(f"campaign: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, ValueError) else 1
    except (OSError, ValueError) as exc:
        print(f"campaign: {args.results}: {exc}", file=sys.stderr)
        return 1
    print(f"report: {files.markdown} ({len(files.figures)} figures)")
    return 0


def _add_worst(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    w = sub.add_parser(
        "worst",
        help="worst-case search over a box of factors (differential evolution), "
        "compared with Monte Carlo at the same number of simulations",
    )
    w.add_argument("search", type=Path)
    w.add_argument("--check", action="store_true", help="validate and show the plan only")
    w.add_argument("--out", type=Path, help="results directory [campaign_results/worst/<name>]")
    w.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="embedded cluster: worker processes; 0: in this process [%(default)s]",
    )
    w.add_argument("--chunk", type=int, help="points per task [a quarter batch per worker]")
    w.add_argument(
        "--scheduler", metavar="ADDRESS", help="join a running Dask scheduler (tcp://host:8786)"
    )
    w.add_argument(
        "--dashboard-address",
        default=":8787",
        help="embedded cluster: dashboard address, 'none' for none [%(default)s]",
    )
    w.add_argument("--no-monte-carlo", action="store_true", help="skip the Monte Carlo comparison")
    w.add_argument("--figure", type=Path, help="also draw best-so-far vs simulations (PNG)")
    w.add_argument(
        "--confirm",
        type=int,
        default=0,
        metavar="N",
        help="re-run each method's worst case on N fresh seeds (after the search's) [0]",
    )
    w.set_defaults(handler=_worst)


def _worst_plan(search: worst_case.WorstCaseSearch) -> str:
    s = search
    per_gen = s.population * len(s.seeds)
    box = ", ".join(
        f"{d.name} {list(d.values)}"
        if d.categorical
        else f"{d.name} [{d.low:g}, {d.high:g}]" + (" log" if d.scale == "log" else "")
        for d in s.box
    )
    return "\n".join(
        [
            f"search {s.name}: {s.controller} on the {s.plant} plant, {s.duration:g} s runs; "
            f"criterion {s.criterion} ({s.aggregate} over seeds {list(s.seeds)})",
            f"  box: {box}",
            f"  DE: {s.population} candidates x {len(s.seeds)} seeds = {per_gen} runs per "
            f"engine call; 1 + {s.generations} generations = at most "
            f"{per_gen * (s.generations + 1)} of the budget {s.budget} "
            f"(popsize {s.de.popsize}, seed {s.de.seed})",
            "  Monte Carlo: "
            + (
                "none"
                if s.monte_carlo is None
                else f"{s.monte_carlo.method}, seed {s.monte_carlo.seed}, as many runs as DE"
            ),
        ]
    )


def _worst_line(result: worst_case.SearchResult, box: tuple[worst_case.Dimension, ...]) -> str:
    args = ", ".join(f"{d.name}={result.factors[d.name]!r}" for d in box)
    return (
        f"{result.method}: worst {result.criterion} = {result.value:.6g} at {{{args}}}; "
        f"{result.simulations} simulations in {len(result.batch_sizes)} engine calls, "
        f"{result.seconds:.1f} s ({result.detail})"
    )


def _confirm(
    comparison: worst_case.Comparison, n: int, client: Client | None
) -> worst_case.Comparison:
    search = comparison.search
    first = max(search.seeds) + 1
    seeds = range(first, first + n)
    done = []
    for result in (comparison.de, comparison.mc):
        if result is None:
            continue
        c = worst_case.confirm(search, result.factors, seeds=seeds, client=client)
        done.append((result.method, c))
        print(
            f"{result.method} worst case on seeds {first}-{first + n - 1}: {search.criterion} "
            f"mean {c.mean:.6g} +/- {c.standard_error:.2g} (standard error), median "
            f"{c.median:.6g}, worst {c.worst(larger_is_worse=search.larger_is_worse):.6g}",
            flush=True,
        )
    return dataclasses.replace(comparison, confirmations=tuple(done))


def _worst(args: argparse.Namespace) -> int:
    """``campaign worst``: run a search file (exit status as ``run``)."""
    try:
        search = worst_case.load_search(args.search)
        print(_worst_plan(search), flush=True)
        if args.check:
            return 0
        if (args.chunk is not None and args.chunk < 1) or args.workers < 0:
            print("campaign: --chunk must be >= 1 and --workers >= 0", file=sys.stderr)
            return 2
        dashboard = None if args.dashboard_address.lower() == "none" else args.dashboard_address
        in_process = args.workers == 0 and args.scheduler is None
        cluster = (
            contextlib.nullcontext(None)
            if in_process
            else open_client(
                scheduler=args.scheduler, workers=args.workers, dashboard_address=dashboard
            )
        )
        with cluster as client:
            if client is None:
                print("engine: in this process", flush=True)
            else:
                where = args.scheduler or "embedded cluster"
                print(f"cluster: {where}, {len(client.nthreads())} workers", flush=True)
                print(dashboard_status(client), flush=True)
            comparison = worst_case.compare(
                search, client=client, chunk=args.chunk, monte_carlo=not args.no_monte_carlo
            )
            for result in (comparison.de, comparison.mc):
                if result is not None:
                    print(_worst_line(result, search.box), flush=True)
            if args.confirm > 0:
                comparison = _confirm(comparison, args.confirm, client)
        out = args.out or Path("campaign_results") / "worst" / search.name
        parquet, summary = worst_case.write_results(comparison, out)
        print(f"written: {parquet}, {summary}")
        if args.figure is not None:
            panel = worst_case.HistoryPanel.of(comparison)
            print(f"figure: {worst_case.history_figure([panel], args.figure)}")
    except CampaignFileError as exc:
        print(f"campaign: {exc}", file=sys.stderr)
        return 2
    except CampaignError as exc:
        print(f"campaign: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("campaign: interrupted; nothing of this search is written", file=sys.stderr)
        return 130
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``campaign`` console script."""
    args = _parser().parse_args(argv)
    if getattr(args, "handler", None) is not None:
        return int(args.handler(args))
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
