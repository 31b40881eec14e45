"""The issue-11 benchmark on a large diamond block (>= 10^4 particles) through the .fmu,
within a budget: the first `--qs-steps` quasi-static communication steps and the first
`--explicit-steps` explicit ones of the 0 -> 1 mm ramp in 500 steps, each timed per step
and scaled to 500 steps (printed as "extrapolated"; the quasi-static cost per step is not
constant along the ramp: the first step factorises most, see the per-step times printed),
in wall time and in the CPU time of the process (the fairer comparison on a shared machine).
Newton iterations per step, time per factorisation, the GMRES solves short of tolerance
and the LU fallbacks by cause come from the counters the FMU logs at fmi2Terminate; each
quasi-static step's wall and CPU time is printed as it ends.

    .venv/bin/python python/benchmarks/quasi_static_large.py [--cells 11]
        [--qs-steps 3] [--explicit-steps 5] [--threads 1] [--fmu PATH]

Uses `Instance` of quasi_static.py (the same fmpy set-up); numbers for notes, not in CI.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from quasi_static import EXPLICIT_STEP_S, FINAL_M, FMU, STEPS, SUMMARY, Instance  # noqa: E402
from fmpy import extract  # noqa: E402


def timed_steps(inst, steps, progress=None):
    """Wall and CPU time (s; the CPU time of the process, all its threads) of each of the
    first `steps` fmi2DoStep calls of the ramp. On a shared machine the CPU time is the
    fairer comparison: the wall time also counts the time the process waited for a core.
    With `progress` (a label) each step's times are printed as it ends (a long run that is
    stopped early still shows them)."""
    vr_u = inst.vrs["platen_displacement"][0]
    wall, cpu = [], []
    for k in range(steps):
        inst.fmu.setReal([vr_u], [(k + 1) * FINAL_M / STEPS])
        t0, c0 = time.perf_counter(), time.process_time()
        inst.fmu.doStep(currentCommunicationPoint=k * EXPLICIT_STEP_S,
                        communicationStepSize=EXPLICIT_STEP_S)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        if progress:
            print(f"{progress} step {k + 1}: {wall[-1]:.2f} s wall, {cpu[-1]:.2f} s CPU",
                  flush=True)
    return wall, cpu


def chunks(xs, parts):
    """`xs` cut into at most `parts` consecutive runs of equal length (the last shorter)."""
    size = max(1, -(-len(xs) // parts))
    return [xs[i:i + size] for i in range(0, len(xs), size)]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--cells", type=int, default=11)
    p.add_argument("--qs-steps", type=int, default=3)
    p.add_argument("--explicit-steps", type=int, default=5)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--fmu", default=str(FMU))
    a = p.parse_args()
    start = {"structure": f"diamond_block_{a.cells}", "threads": a.threads}
    with tempfile.TemporaryDirectory() as tmp:
        unzip_dir = extract(a.fmu, unzipdir=tmp)
        ex = Instance(a.fmu, unzip_dir, start)
        particles = next((m for m in ex.messages if m.startswith("world built")), "")
        print(particles)
        t_ex, c_ex = timed_steps(ex, a.explicit_steps)
        ex.close()
        per_ex = sum(t_ex) / len(t_ex)
        cpu_ex = sum(c_ex) / len(c_ex)
        print(f"explicit (2 mm/s, 1 ms steps): {', '.join(f'{t:.2f}' for t in t_ex)} s per step; "
              f"{per_ex:.2f} s per step -> {per_ex * STEPS:.0f} s for {STEPS} steps (extrapolated); "
              f"CPU {cpu_ex:.2f} s per step")
        qs = Instance(a.fmu, unzip_dir, {**start, "solver": "quasi_static"})
        t_qs, c_qs = timed_steps(qs, a.qs_steps, "quasi_static")
        qs.close()
        summary = next((m for m in qs.messages if SUMMARY.search(m)), None)
        print(f"quasi_static: {sum(t_qs):.1f} s for {len(t_qs)} steps; first steps "
              f"{', '.join(f'{t:.1f}' for t in t_qs[:5])} s; per step over each tenth of the "
              f"steps: {', '.join(f'{sum(c) / len(c):.2f}' for c in chunks(t_qs, 10))} s; "
              f"slowest {max(t_qs):.1f} s")
        if summary:
            # With the large-block method's counters: GMRES solves short of tolerance and
            # the LU fallbacks by cause.
            print(summary)
            steps, newton, facts, per_fact = SUMMARY.search(summary).groups()
            print(f"Newton iterations per step {int(newton) / int(steps):.2f}, factorisations "
                  f"per step {int(facts) / int(steps):.2f}, {float(per_fact):.2f} s per "
                  "factorisation")
        print(f"quasi_static CPU: {sum(c_qs):.1f} s for {len(c_qs)} steps; per step over each "
              f"tenth of the steps: {', '.join(f'{sum(c) / len(c):.2f}' for c in chunks(c_qs, 10))} s")
        # The other steps at the mean of the last half measured (the first steps factorise
        # most).
        half = max(1, len(t_qs) // 2)
        for name, ts, per in (("wall", t_qs, per_ex), ("CPU", c_qs, cpu_ex)):
            rest = sum(ts[-half:]) / half * (STEPS - len(ts))
            print(f"quasi_static {STEPS} steps, {name} time (the other {STEPS - len(ts)} at the "
                  f"mean of the last {half} measured): {sum(ts) + rest:.0f} s; "
                  f"explicit/quasi_static {per * STEPS / (sum(ts) + rest):.2f}")


if __name__ == "__main__":
    main()
