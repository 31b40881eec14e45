"""The command line: `python -m agglomerate_fmu ensemble ...` (see `--help`)."""

from __future__ import annotations

import argparse
import difflib
import sys
from pathlib import Path

from . import fmu as _fmu
from .ensemble import ensemble, sweep
from .report import figures, summary


def parse_seeds(text: str) -> list[int]:
    """`1-200`, `1,4,9` or `1-10,20-25`."""
    seeds = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part:
            a, b = part.split("-", 1)
            lo, hi = int(a), int(b)
            if hi < lo:
                raise ValueError(f"seed range {part}: the end is before the start")
            seeds.extend(range(lo, hi + 1))
        else:
            seeds.append(int(part))
    if not seeds:
        raise ValueError(f"no seeds in {text!r}")
    return seeds


def typed_values(md, name: str, text: str) -> list:
    """The comma-separated values of `--set NAME=V1,V2`, typed from the model description."""
    params = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
    if name not in params:
        near = difflib.get_close_matches(name, list(params), n=3)
        hint = f" (did you mean {', '.join(near)}?)" if near else ""
        raise ValueError(f"--set {name}: the FMU has no parameter {name!r}{hint}")
    kind = params[name].type
    convert = {"Real": float, "Integer": int, "Boolean": lambda s: s.lower() in ("1", "true")}
    values = [v.strip() for v in text.split(",")]
    try:
        return [convert.get(kind, str)(v) for v in values]
    except ValueError as e:
        raise ValueError(f"--set {name}={text}: not a {kind}: {e}") from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m agglomerate_fmu")
    sub = parser.add_subparsers(dest="command", required=True)
    e = sub.add_parser(
        "ensemble",
        help="run an ensemble of compressions on Dask",
        description="Runs one compression per case (seeds x every --set value list) on a "
        "dask.distributed cluster, writing OUT/runs.csv (one row per case), OUT/curves/ "
        "(every output at every communication point, one CSV per case) and OUT/figures/; "
        "a rerun with the same --out skips the finished cases. Exit code 0 when every case "
        "is ok, 1 when some are not (see the status and error columns).",
    )
    e.add_argument("--fmu", default=None, help=f"the .fmu (default {_fmu.DEFAULT_FMU})")
    e.add_argument("--structure", default=None, help="structure parameter (default: the FMU's)")
    e.add_argument("--seeds", default="1", help="seeds: 1-200, 1,4,9 or 1-10,20 (default 1)")
    e.add_argument(
        "--set", action="append", default=[], metavar="NAME=V1,V2,...",
        help="an FMU parameter; several values are crossed with the seeds and other --set",
    )
    e.add_argument("--final-displacement", type=float, default=_fmu.DEFAULT_FINAL_DISPLACEMENT_M,
                   metavar="M", help="final (with --until-failure: largest) platen displacement (m)")
    e.add_argument("--speed", type=float, default=_fmu.DEFAULT_SPEED_M_PER_S, metavar="M_PER_S",
                   help="platen speed (m/s)")
    e.add_argument("--step", type=float, default=_fmu.DEFAULT_STEP_S, metavar="S",
                   help="communication step (s)")
    e.add_argument("--until-failure", action="store_true",
                   help="stop each case once the force fell below half its peak with bonds broken")
    e.add_argument("--after-failure", type=float, default=_fmu.DEFAULT_AFTER_FAILURE_M, metavar="M",
                   help="displacement run on after the failure (m)")
    where = e.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None,
                       help="start a local cluster with this many single-threaded worker "
                       "processes (default: one per core)")
    where.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                       help="run on the cluster of this dask scheduler")
    where.add_argument("--in-process", action="store_true", help="run the cases here, one after the other")
    e.add_argument("--out", required=True, type=Path, help="output folder")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.add_argument("--no-figures", action="store_true", help="no figures")
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        fmu_path = Path(args.fmu) if args.fmu else _fmu.default_fmu_path()
        from fmpy import read_model_description

        if not fmu_path.is_file():
            raise ValueError(f"{fmu_path}: no such FMU; build it with `bash build/package.sh`")
        md = read_model_description(str(fmu_path))
        swept = {"seed": parse_seeds(args.seeds)}
        for item in args.set:
            name, sep, text = item.partition("=")
            if not sep or not name:
                raise ValueError(f"--set {item}: expected NAME=V1,V2,...")
            if name in ("seed", "structure"):
                raise ValueError(f"--set {name}: use --{name}s" if name == "seed" else "--set structure: use --structure")
            swept[name] = typed_values(md, name, text)
        base = {"structure": args.structure} if args.structure else {}
        cases = sweep(base, **swept)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    client = args.scheduler if args.scheduler else ("in-process" if args.in_process else None)
    where = (f"the cluster at {args.scheduler}" if args.scheduler else "this process" if
             args.in_process else f"a local cluster of {args.workers or 'one worker per core'} worker(s)")
    print(f"{len(cases)} cases on {where}; results in {args.out}", file=sys.stderr)
    try:
        table = _run(args, cases, client, fmu_path)
    except KeyboardInterrupt:
        print(f"\ninterrupted: the finished cases are in {args.out / 'runs.csv'}; the same "
              "command resumes", file=sys.stderr)
        return 130
    print(summary(table))
    if not args.no_figures:
        paths = figures(table, table.attrs.get("curves", {}), args.out / "figures")
        print("figures: " + ", ".join(str(p) for p in paths))
    print(f"table: {args.out / 'runs.csv'}; curves: {args.out / 'curves'}")
    return 0 if (table["status"] == "ok").all() else 1


def _run(args, cases, client, fmu_path):
    return ensemble(
        cases,
        client=client,
        fmu=fmu_path,
        workers=args.workers,
        final_displacement=args.final_displacement,
        speed=args.speed,
        step=args.step,
        until_failure=args.until_failure,
        after_failure=args.after_failure,
        out=args.out,
        progress=not args.no_progress,
    )
