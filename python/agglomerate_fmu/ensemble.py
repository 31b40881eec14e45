"""Ensembles of compressions on a dask.distributed cluster.

A case is a dict of FMU parameters (`structure`, `seed`, `bond_strength_cov`, ...); the run
settings (final displacement, speed, communication step, until failure) are common to an
ensemble. Each case runs as one Dask task in a single-threaded worker (FMU parameter
`threads` = 1) on its own FMU instance; the .fmu travels to the workers once, as a worker
plugin, and is extracted once per worker process.

The table (`runs.csv`) has one row per case, in the order of the case list whatever the
order in which cases finish, with a fixed schema (column order and dtypes do not depend on
the results). With an output folder every finished case is written at once (its curve to
`curves/<case_id>.csv`, then its row appended to `runs.csv` and flushed to disk), so an
interrupted run loses no finished case and a rerun with the same folder skips them.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from . import fmu as _fmu

# Result columns of a row, after the case's own columns, with their dtypes. Units in the
# names: m, N, s; 1 for counts and fractions.
RESULT_COLUMNS = {
    "status": "str",  # ok | error (the FMU or the case refused) | lost (the cluster gave up)
    "error": "str",  # the error message, empty when ok
    "end_displacement_m": "float64",  # applied_displacement at the last point (m)
    "final_force_n": "float64",  # reaction_force at the last point (N)
    "peak_force_n": "float64",  # largest reaction_force (N)
    "peak_displacement_m": "float64",  # applied_displacement at the peak force (m)
    "failure_displacement_m": "float64",  # where the force fell below half its peak (m)
    "broken_bonds": "Int64",  # at the last point
    "fragments": "Int64",  # at the last point
    "largest_fragment_mass_fraction": "float64",  # at the last point (1)
    "steps": "Int64",  # communication steps run
    "wall_time_s": "float64",  # time spent in the case, in its worker (s); not deterministic
}
SETTING_COLUMNS = {
    "final_displacement_m": "float64",
    "speed_m_per_s": "float64",
    "step_s": "float64",
    "until_failure": "bool",
}
#: Columns that differ between two runs of the same ensemble (everything else is bitwise
#: reproducible).
NONDETERMINISTIC_COLUMNS = ("wall_time_s",)
FINISHED = ("ok", "error")  # statuses that a resumed run skips


def sweep(base=None, **values):
    """Cases crossing every value list: `sweep({"structure": "doublet"}, seed=[1, 2],
    bond_strength_cov=[0, 0.2])` gives 4 cases, the first named parameter varying slowest."""
    base = dict(base or {})
    names = list(values)
    lists = [list(v) if isinstance(v, (list, tuple, range, np.ndarray)) else [v] for v in values.values()]
    return [{**base, **dict(zip(names, combo))} for combo in itertools.product(*lists)]


def _plain(value):
    """A case value as a plain Python scalar (numpy scalars converted)."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        return value
    if isinstance(value, (int, float, str)):
        return value
    raise TypeError(f"case value {value!r}: must be a number or a string")


def case_id(case: dict, settings: dict) -> str:
    """12 hex digits of the SHA-256 of the case and the run settings (canonical JSON)."""
    text = json.dumps(
        {"case": {k: _plain(v) for k, v in case.items()}, "settings": settings},
        sort_keys=True,
        allow_nan=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _column_dtype(values):
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "int64"
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return "float64"
    return "str"


class Schema:
    """Columns and dtypes of the table of one ensemble, from its case list alone."""

    def __init__(self, cases):
        names = []
        for c in cases:
            for k in c:
                if k not in names:
                    names.append(k)
        self.parameters = {}
        for name in names:
            values = [_plain(c[name]) for c in cases if name in c]
            dtype = _column_dtype(values)
            if len(values) < len(cases) and dtype == "int64":
                dtype = "Int64"
            if len(values) < len(cases) and dtype == "bool":
                dtype = "boolean"
            self.parameters[name] = dtype
        self.dtypes = {"case": "int64", "case_id": "str"}
        for name, dtype in self.parameters.items():
            if name in self.dtypes or name in SETTING_COLUMNS or name in RESULT_COLUMNS:
                raise ValueError(f"case parameter {name!r} clashes with a column of the table")
            self.dtypes[name] = dtype
        self.dtypes.update(SETTING_COLUMNS)
        self.dtypes.update(RESULT_COLUMNS)
        self.columns = list(self.dtypes)

    # -- text form (runs.csv) -------------------------------------------------------------
    @staticmethod
    def format(value) -> str:
        if value is None or value is pd.NA:
            return ""
        if isinstance(value, (bool, np.bool_)):
            return "True" if value else "False"
        if isinstance(value, (float, np.floating)):
            return repr(float(value))  # shortest text that reads back to the same bits
        return str(value)

    def parse(self, name, text):
        dtype = self.dtypes[name]
        if dtype in ("float64",):
            return float(text) if text != "" else math.nan
        if dtype in ("int64", "Int64"):
            return int(text) if text != "" else None
        if dtype in ("bool", "boolean"):
            return {"True": True, "False": False}.get(text)
        return text

    def line(self, row: dict) -> str:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(
            [self.format(row.get(c)) for c in self.columns]
        )
        return buf.getvalue()

    def header(self) -> str:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(self.columns)
        return buf.getvalue()

    def frame(self, rows) -> pd.DataFrame:
        """The table of `rows` (dicts), sorted by case, with this schema's dtypes."""
        rows = sorted(rows, key=lambda r: r["case"])
        data = {}
        for c in self.columns:
            values = [r.get(c) for r in rows]
            dtype = self.dtypes[c]
            if dtype == "float64":
                values = [math.nan if v is None else float(v) for v in values]
            data[c] = pd.array(values, dtype=dtype) if dtype != "str" else pd.Series(
                ["" if v is None else str(v) for v in values], dtype="str"
            ).array
        return pd.DataFrame(data, columns=self.columns)


def read_runs(path, schema: Schema | None = None):
    """Rows of a runs.csv as dicts (typed by `schema` when given, else as pandas reads it);
    a cut last line (an interrupted write) is ignored."""
    path = Path(path)
    if schema is None:
        return pd.read_csv(path)
    with open(path, newline="") as f:
        text = f.read()
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines = lines[:-1]  # cut by an interruption
    reader = csv.reader(lines)
    header = next(reader, None)
    if header is None:
        return []
    if header != schema.columns:
        raise ValueError(
            f"{path} holds another ensemble (columns {header}, expected {schema.columns}); "
            "use another output folder"
        )
    rows = []
    for fields in reader:
        if len(fields) != len(header):
            continue
        rows.append({c: schema.parse(c, t) for c, t in zip(header, fields)})
    return rows


def read_curve(out, case_id_: str) -> pd.DataFrame:
    """The curve of one case from an output folder (`curves/<case_id>.csv`)."""
    return pd.read_csv(Path(out) / "curves" / f"{case_id_}.csv")


def _summary(curve: pd.DataFrame, failure_m: float) -> dict:
    force = curve["reaction_force"].to_numpy()
    u = curve["applied_displacement"].to_numpy()
    i_peak = int(np.argmax(force))
    last = curve.iloc[-1]
    return {
        "status": "ok",
        "error": "",
        "end_displacement_m": float(u[-1]),
        "final_force_n": float(force[-1]),
        "peak_force_n": float(force[i_peak]),
        "peak_displacement_m": float(u[i_peak]),
        "failure_displacement_m": float(failure_m),
        "broken_bonds": int(last["broken_bonds"]),
        "fragments": int(last["fragments"]),
        "largest_fragment_mass_fraction": float(last["largest_fragment_mass_fraction"]),
        "steps": len(curve) - 1,
    }


def run_case(case: dict, settings: dict, fmu_sha256: str, threads: int = 1):
    """Runs one case in this process (what each Dask task does): returns (result columns
    as a dict, curve DataFrame or None). Errors of the case are values: status "error" and
    the message, never an exception."""
    start = time.perf_counter()
    curve = None
    try:
        prepared = _fmu.prepared(fmu_sha256)
        if prepared is None:
            raise RuntimeError(
                f"the FMU {fmu_sha256[:16]} is not prepared in this process "
                "(register it with agglomerate_fmu.fmu.prepare or the worker plugin)"
            )
        params = {k: _plain(v) for k, v in case.items()}
        params.setdefault("threads", threads)
        curve, failure_m = _fmu.run_compression(
            prepared,
            params,
            settings["final_displacement_m"],
            settings["speed_m_per_s"],
            settings["step_s"],
            settings["until_failure"],
            settings["after_failure_m"],
        )
        result = _summary(curve, failure_m)
    except Exception as e:  # noqa: BLE001 - every failure of a case goes into its row
        result = {"status": "error", "error": f"{type(e).__name__}: {e}"}
        curve = None
    result["wall_time_s"] = time.perf_counter() - start
    return result, curve


try:
    from distributed.diagnostics.plugin import WorkerPlugin
except ImportError:  # pragma: no cover - distributed is a dependency
    WorkerPlugin = object


class FmuPlugin(WorkerPlugin):
    """Ships the .fmu to every worker (present and future) and extracts it there once."""

    def __init__(self, data: bytes):
        self.data = data
        self.sha256 = hashlib.sha256(data).hexdigest()

    def setup(self, worker):
        _fmu.prepare_bytes(self.data, worker.local_directory)


def _write_atomic(path: Path, text: str):
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _write_curve(out: Path, cid: str, curve: pd.DataFrame):
    # Floats as repr: pandas writes the shortest round-trip text by default.
    _write_atomic(out / "curves" / f"{cid}.csv", curve.to_csv(index=False))


def _connect(client, workers):
    """(client, owned): the Client to use and whether this call must close it."""
    from distributed import Client, LocalCluster

    if isinstance(client, Client):
        return client, None
    if client is None:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        )
        return Client(cluster), cluster
    if isinstance(client, str):
        return Client(client, timeout="30s"), "client"
    raise TypeError(f"client = {client!r}: a distributed.Client, an address, None or 'in-process'")


def ensemble(
    cases,
    client=None,
    *,
    fmu=None,
    workers=None,
    final_displacement=_fmu.DEFAULT_FINAL_DISPLACEMENT_M,
    speed=_fmu.DEFAULT_SPEED_M_PER_S,
    step=_fmu.DEFAULT_STEP_S,
    until_failure=False,
    after_failure=_fmu.DEFAULT_AFTER_FAILURE_M,
    out=None,
    progress=False,
    keep_curves=True,
    threads=1,
    on_result=None,
) -> pd.DataFrame:
    """Runs every case and returns the table, one row per case in the order of `cases`.

    cases: list of dicts of FMU parameters (see `sweep`), or a DataFrame (one case a row).
    client: None starts a LocalCluster on 127.0.0.1 with `workers` single-threaded worker
        processes (default: one per core) and closes it at the end; a distributed.Client
        or a scheduler address ("tcp://host:8786") runs on that cluster; "in-process" runs
        the cases one after the other in this process, without Dask.
    fmu: path of the .fmu (default `agglomerate_fmu.fmu.default_fmu_path()`).
    final_displacement (m), speed (m/s), step (s), until_failure, after_failure (m): the
        run settings of every case, as in `compress`.
    out: folder for runs.csv and curves/; finished cases are written as they finish and a
        rerun with the same folder skips them (cases with status "lost" are rerun).
    progress: show a progress bar (tqdm) on stderr.
    keep_curves: keep each case's curve in `table.attrs["curves"]` ({case_id: DataFrame}).
    threads: the FMU's `threads` parameter of every case that does not set it.
    on_result: called as on_result(row_dict) after each case is recorded (from this thread).

    Columns: case (position in `cases`), case_id, the parameters, the run settings
    (final_displacement_m, speed_m_per_s, step_s, until_failure) and RESULT_COLUMNS.
    `table.attrs["elapsed_s"]` is the wall time from the first submitted case to the last
    result (`startup_s` before it: cluster start, reading a previous run), `workers` the
    number of worker threads (0 in-process), `skipped` the cases taken from a previous run,
    `ran` and `ran_wall_time_s` the cases run by this call and their summed wall time.
    """
    started = time.perf_counter()
    if isinstance(cases, pd.DataFrame):
        cases = cases.to_dict("records")
    cases = [dict(c) for c in cases]
    if not cases:
        raise ValueError("no cases")
    settings = {
        "final_displacement_m": float(final_displacement),
        "speed_m_per_s": float(speed),
        "step_s": float(step),
        "until_failure": bool(until_failure),
        "after_failure_m": float(after_failure),
    }
    schema = Schema(cases)
    ids = [case_id(c, settings) for c in cases]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise ValueError(f"duplicate cases (case_id {dup}): {cases[ids.index(dup)]}")
    index_of = {cid: i for i, cid in enumerate(ids)}

    def base_row(i):
        row = {"case": i, "case_id": ids[i]}
        row.update({k: _plain(v) for k, v in cases[i].items()})
        row.update({k: settings[k] for k in SETTING_COLUMNS})
        return row

    rows = {}
    curves = {}
    out_dir = Path(out) if out is not None else None
    runs_path = None
    if out_dir is not None:
        (out_dir / "curves").mkdir(parents=True, exist_ok=True)
        runs_path = out_dir / "runs.csv"
        if runs_path.exists():
            for r in read_runs(runs_path, schema):
                cid = r["case_id"]
                if cid not in index_of:
                    raise ValueError(
                        f"{runs_path} holds case {cid} that is not in this ensemble; "
                        "use another output folder"
                    )
                if r["status"] in FINISHED:
                    r["case"] = index_of[cid]
                    rows[cid] = r
        # Start the file anew with the rows kept: a clean header and no cut lines.
        _write_atomic(runs_path, schema.header() + "".join(schema.line(r) for r in rows.values()))
        if keep_curves:
            for cid, r in rows.items():
                if r["status"] == "ok":
                    curves[cid] = read_curve(out_dir, cid)
    todo = [i for i, cid in enumerate(ids) if cid not in rows]
    skipped = len(rows)
    ran_ids = {ids[i] for i in todo}

    def record(i, result, curve):
        row = base_row(i)
        row.update(result)
        cid = ids[i]
        if out_dir is not None:
            if curve is not None:
                _write_curve(out_dir, cid, curve)
            with open(runs_path, "a", newline="") as f:
                f.write(schema.line(row))
                f.flush()
                os.fsync(f.fileno())
        if keep_curves and curve is not None:
            curves[cid] = curve
        rows[cid] = row
        if on_result is not None:
            on_result(row)

    data = _fmu.fmu_bytes(fmu)
    from tqdm import tqdm

    bar = tqdm(total=len(cases), initial=skipped, disable=not progress, unit="case",
               dynamic_ncols=True)
    n_workers = 0
    submitted = time.perf_counter()
    try:
        if client == "in-process":
            sha = _fmu.prepare_bytes(data).sha256
            for i in todo:
                record(i, *run_case(cases[i], settings, sha, threads))
                bar.update(1)
        elif todo:
            dask_client, owned = _connect(client, workers)
            futures = {}
            try:
                plugin = FmuPlugin(data)
                dask_client.register_plugin(plugin, name=f"agglomerate-fmu-{plugin.sha256[:16]}")
                n_workers = sum(dask_client.nthreads().values())
                submitted = time.perf_counter()
                from distributed import as_completed

                for i in todo:
                    key = f"agglomerate-case-{ids[i]}"
                    fut = dask_client.submit(
                        run_case, cases[i], settings, plugin.sha256, threads, key=key, pure=False
                    )
                    futures[fut.key] = (i, fut)
                for fut in as_completed([f for _, f in futures.values()]):
                    i, _ = futures.pop(fut.key)
                    if fut.status == "finished":
                        result, curve = fut.result()
                    else:
                        exc = fut.exception()
                        result = {
                            "status": "lost",
                            "error": f"{type(exc).__name__}: {exc}",
                            "wall_time_s": math.nan,
                        }
                        curve = None
                    fut.release()
                    record(i, result, curve)
                    bar.update(1)
            finally:
                for _, f in futures.values():
                    f.cancel()
                if owned is not None:
                    dask_client.close()
                    if owned != "client":
                        owned.close()
    finally:
        bar.close()

    table = schema.frame(rows.values())
    if out_dir is not None:
        _write_atomic(runs_path, schema.header() + "".join(schema.line(r) for r in
                                                           sorted(rows.values(), key=lambda r: r["case"])))
    finished = time.perf_counter()
    table.attrs["elapsed_s"] = finished - submitted
    table.attrs["startup_s"] = submitted - started
    table.attrs["workers"] = n_workers
    table.attrs["skipped"] = skipped
    ran = [r for cid, r in rows.items() if cid in ran_ids]
    table.attrs["ran"] = len(ran)
    table.attrs["ran_wall_time_s"] = float(np.nansum([r["wall_time_s"] for r in ran]))
    table.attrs["swept"] = [
        k for k in schema.parameters if len({_plain(c[k]) if k in c else None for c in cases}) > 1
    ]
    if keep_curves:
        table.attrs["curves"] = curves
    return table
