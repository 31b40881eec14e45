"""Wall time of the quasi-static solver against the explicit one through the .fmu (issue 11):
a compression 0 -> 1 mm in 500 communication steps, both solvers in the same run, one after
the other, for the cube, spherical_random (seed 1) and a diamond block of at least 10^4
particles; with the quasi-static solver's Newton iterations per step and time per
factorisation (from the counters it logs at fmi2Terminate).

    .venv/bin/python python/benchmarks/quasi_static.py [--cases cube,sphere,diamond]
        [--diamond-cells 11] [--diamond-explicit-steps 5] [--threads 1] [--fmu PATH]

The explicit runs use the reference speed, 2 mm/s (1 ms communication steps, 0.5 s of
simulated time): their cost is per simulated second, so at the experiments' 0.02 mm/s it
would be 100 times more, while the quasi-static cost is per communication step whatever the
speed. The diamond block's explicit run would take about ten minutes: only its first
`--diamond-explicit-steps` communication steps are run and the time is scaled to 500 steps
(marked "extrapolated"; the explicit cost per step is the same along the ramp to a few
per cent, set by the bond and contact counts). Only the `fmi2DoStep` loop is timed
(instantiation and initialisation are not). Numbers for notes, not for tests; not in CI.

The diamond block is `diamond_block_N` if the FMU knows that structure name; otherwise it is
written as a structure file with the lattice rule of the cube (SPEC.md section 7, as in
`agglomerate_fmu::structure::diamond_block`): N x N x N diamond-cubic unit cells, 4.25 mm
nearest-neighbour distance, bonds by the cube's contact radius 2.15 mm.
"""

from __future__ import annotations

import argparse
import math
import re
import shutil
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    calloc,
    free,
)

REPO = Path(__file__).resolve().parents[2]
FMU = REPO / "target" / "fmu" / "AgglomerateCompression.fmu"
STEPS = 500
FINAL_M = 1e-3
EXPLICIT_STEP_S = 1e-3  # 2 mm/s
NN_M = 4.25e-3
SUMMARY = re.compile(
    r"quasi_static solver: (\d+) steps, (\d+) Newton iterations .*?, (\d+) factorisations "
    r".*?, (\S+) s per factorisation"
)


class Instance:
    """One FMU2Slave with its log messages collected."""

    def __init__(self, fmu, unzip_dir, start_values):
        md = read_model_description(str(fmu))
        self.vrs = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
        self.fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzip_dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="benchmark",
        )
        self.messages = []

        def logger(env, name, status, category, message):
            self.messages.append(message.decode(errors="replace"))

        self._logger = fmi2CallbackLoggerTYPE(logger)
        cb = fmi2CallbackFunctions()
        cb.logger = self._logger
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = cb
        self.fmu.instantiate(callbacks=cb, loggingOn=True)
        self.fmu.setupExperiment(startTime=0.0)
        for name, value in start_values.items():
            vr, ty = self.vrs[name]
            {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
             "String": self.fmu.setString}[ty]([vr], [value])
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def get(self, name):
        vr, ty = self.vrs[name]
        return {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger}[ty]([vr])[0]

    def run(self, steps, step_s):
        """`steps` communication steps of `step_s` on the ramp to FINAL_M in STEPS steps;
        the wall time of the fmi2DoStep loop (s)."""
        vr_u = self.vrs["platen_displacement"][0]
        started = time.perf_counter()
        for k in range(steps):
            self.fmu.setReal([vr_u], [(k + 1) * FINAL_M / STEPS])
            self.fmu.doStep(currentCommunicationPoint=k * step_s, communicationStepSize=step_s)
        return time.perf_counter() - started

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def diamond_block_csv(cells, path):
    """The cube's lattice rule for `cells` unit cells (SPEC.md section 7), as a structure
    file; the number of particles."""
    a = 4.0 * NN_M / math.sqrt(3.0)
    half, n2 = 0.5 * a, 2 * cells
    sites = [(i * half, j * half, k * half) for i in range(n2 + 1) for j in range(n2 + 1)
             for k in range(n2 + 1) if (i + j + k) % 2 == 0]
    sites += [(i * half + a / 4, j * half + a / 4, k * half + a / 4) for i in range(n2)
              for j in range(n2) for k in range(n2) if (i + j + k) % 2 == 0]
    # A site with no neighbour at nn (a corner of the block) is removed: the neighbours of a
    # lattice site are on the grid of a/4, found through a dictionary of rounded positions.
    key = {tuple(round(c / (a / 4)) for c in s): s for s in sites}
    steps = [(1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)]
    kept = [s for g, s in key.items()
            if any((g[0] + d * e[0], g[1] + d * e[1], g[2] + d * e[2]) in key
                   for e in steps for d in (1, -1))]
    centre = cells * half
    with open(path, "w") as f:
        f.write(f"# diamond block of {cells}^3 cells (SPEC.md section 7 lattice rule)\nx,y,z\n")
        for x, y, z in kept:
            f.write(f"{x - centre!r},{y - centre!r},{z - centre!r}\n")
    return len(kept)


def measure(fmu, unzip_dir, name, start_values, explicit_steps, threads):
    start_values = {**start_values, "threads": threads}
    ex = Instance(fmu, unzip_dir, start_values)
    try:
        particles = None
        wall_ex = ex.run(explicit_steps, EXPLICIT_STEP_S)
        bonds = ex.get("intact_bonds") + ex.get("broken_bonds")
        force_ex = ex.get("reaction_force") if explicit_steps == STEPS else math.nan
    finally:
        ex.close()
    qs = Instance(fmu, unzip_dir, {**start_values, "solver": "quasi_static"})
    try:
        wall_qs = qs.run(STEPS, EXPLICIT_STEP_S)
        force_qs = qs.get("reaction_force")
        broken = qs.get("broken_bonds")
        qs.close()
        summary = next((m for m in qs.messages if SUMMARY.search(m)), None)
        for m in qs.messages:
            if m.startswith("world built"):
                particles = int(re.search(r"(\d+) particles", m).group(1))
    except FMICallException:
        print("\n".join(qs.messages[-5:]))
        raise
    steps, newton, factorizations, per_fact = SUMMARY.search(summary).groups()
    wall_ex_500 = wall_ex * STEPS / explicit_steps
    return {
        "case": name,
        "particles": particles,
        "bonds": bonds,
        "explicit_s": wall_ex_500,
        "extrapolated": explicit_steps != STEPS,
        "quasi_static_s": wall_qs,
        "speed_up": wall_ex_500 / wall_qs,
        "newton_per_step": int(newton) / int(steps),
        "factorizations_per_step": int(factorizations) / int(steps),
        "per_factorization_s": float(per_fact),
        "force_difference": abs(force_qs - force_ex) / force_ex,
        "broken_bonds_qs": broken,
    }


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--cases", default="cube,sphere,diamond")
    p.add_argument("--diamond-cells", type=int, default=11)
    p.add_argument("--diamond-explicit-steps", type=int, default=5)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--fmu", type=Path, default=FMU)
    a = p.parse_args()
    unzip_dir = tempfile.mkdtemp(prefix="agglo-bench-")
    work = Path(tempfile.mkdtemp(prefix="agglo-bench-structures-"))
    try:
        extract(str(a.fmu), unzip_dir)
        rows = []
        for case in a.cases.split(","):
            if case == "cube":
                rows.append(measure(a.fmu, unzip_dir, "cubic_tetrahedral",
                                    {"structure": "cubic_tetrahedral"}, STEPS, a.threads))
            elif case == "sphere":
                rows.append(measure(a.fmu, unzip_dir, "spherical_random (seed 1)",
                                    {"structure": "spherical_random", "seed": 1}, STEPS,
                                    a.threads))
            elif case == "diamond":
                name = f"diamond_block_{a.diamond_cells}"
                start = {"structure": name}
                try:
                    Instance(a.fmu, unzip_dir, start).close()
                except FMICallException:
                    csv = work / f"{name}.csv"
                    diamond_block_csv(a.diamond_cells, csv)
                    start = {"structure": str(csv), "bond_contact_radius": 2.15e-3}
                    name += " (structure file)"
                rows.append(measure(a.fmu, unzip_dir, name, start, a.diamond_explicit_steps,
                                    a.threads))
            else:
                raise SystemExit(f"unknown case {case!r} (cube, sphere, diamond)")
        print(f"0 -> 1 mm in {STEPS} communication steps, threads = {a.threads}; explicit at "
              "2 mm/s")
        print("| case | particles | bonds | explicit | quasi_static | speed-up | Newton "
              "iterations per step | factorisations per step | time per factorisation | "
              "F(1 mm) quasi_static vs explicit |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            ex = f"{r['explicit_s']:.2f} s" + (" (extrapolated)" if r["extrapolated"] else "")
            diff = "-" if math.isnan(r["force_difference"]) else f"{r['force_difference']:.1e}"
            print(f"| {r['case']} | {r['particles']} | {r['bonds']} | {ex} | "
                  f"{r['quasi_static_s']:.3f} s | {r['speed_up']:.0f}x | "
                  f"{r['newton_per_step']:.2f} | {r['factorizations_per_step']:.2f} | "
                  f"{r['per_factorization_s'] * 1e3:.2f} ms | {diff} |")
    finally:
        shutil.rmtree(unzip_dir, ignore_errors=True)
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
