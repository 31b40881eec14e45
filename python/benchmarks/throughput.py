"""Throughput of agglomerate_fmu.ensemble: cases per minute on 1 and 2 local workers and the
scheduler overhead per case (the worker time not spent inside a case).

    python python/benchmarks/throughput.py [--cases 8] [--final-displacement 1e-3]
        [--structure cubic_tetrahedral] [--tiny 100]

Every case is the same compression with another seed (the cube has no random part at
COV 0, so every case costs the same). `--tiny N` also runs N doublets to 0.05 mm (a few
milliseconds each), where the overhead dominates. Numbers for notes, not for tests.
"""

from __future__ import annotations

import argparse
import math

from distributed import Client, LocalCluster

import agglomerate_fmu as af
from agglomerate_fmu.report import throughput


def measure(cases, workers, **settings):
    if workers == 0:
        table = af.ensemble(cases, "in-process", keep_curves=False, **settings)
    else:
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address=None) as cluster, Client(cluster) as client:
            client.wait_for_workers(workers)
            # A first task on each worker: the FMU plugin's extraction and the imports
            # are start-up, not throughput.
            af.ensemble(cases[:workers], client, keep_curves=False, **settings)
            table = af.ensemble(cases, client, keep_curves=False, **settings)
    assert (table["status"] == "ok").all(), table[["status", "error"]]
    per_min, overhead = throughput(table)
    mean = table["wall_time_s"].mean()
    return per_min, overhead, mean, table.attrs["elapsed_s"]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--cases", type=int, default=8)
    p.add_argument("--structure", default="cubic_tetrahedral")
    p.add_argument("--final-displacement", type=float, default=1e-3)
    p.add_argument("--tiny", type=int, default=0)
    a = p.parse_args()
    rows = []
    cases = [{"structure": a.structure, "seed": s} for s in range(1, a.cases + 1)]
    for workers in (0, 1, 2) if a.cases else ():
        rows.append((f"{a.structure} to {a.final_displacement * 1e3:g} mm", workers,
                     *measure(cases, workers, final_displacement=a.final_displacement)))
    if a.tiny:
        tiny = [{"structure": "doublet", "seed": s} for s in range(1, a.tiny + 1)]
        for workers in (1, 2):
            rows.append(("doublet to 0.05 mm", workers,
                         *measure(tiny, workers, final_displacement=0.05e-3)))
    print("| cases | workers | cases per minute | scheduler overhead per case | mean case wall time | elapsed |")
    print("|---|---|---|---|---|---|")
    for name, workers, per_min, overhead, mean, elapsed in rows:
        ov = "-" if math.isnan(overhead) else f"{overhead * 1e3:.0f} ms"
        print(f"| {name} | {workers or 'in-process'} | {per_min:.1f} | {ov} | {mean:.2f} s | {elapsed:.1f} s |")


if __name__ == "__main__":
    main()
