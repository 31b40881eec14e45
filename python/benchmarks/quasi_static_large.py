"""The issue-11 benchmark on a large diamond block (>= 10^4 particles) through the .fmu,
within a budget: the first `--qs-steps` quasi-static communication steps and the first
`--explicit-steps` explicit ones of the 0 -> 1 mm ramp in 500 steps, each timed per step
and scaled to 500 steps (printed as "extrapolated"; the quasi-static cost per step is not
constant along the ramp: the first step factorises most, see the per-step times printed).
Newton iterations per step and time per factorisation come from the counters the FMU logs
at fmi2Terminate.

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


def timed_steps(inst, steps):
    """Wall time (s) of each of the first `steps` fmi2DoStep calls of the ramp."""
    vr_u = inst.vrs["platen_displacement"][0]
    out = []
    for k in range(steps):
        inst.fmu.setReal([vr_u], [(k + 1) * FINAL_M / STEPS])
        t0 = time.perf_counter()
        inst.fmu.doStep(currentCommunicationPoint=k * EXPLICIT_STEP_S,
                        communicationStepSize=EXPLICIT_STEP_S)
        out.append(time.perf_counter() - t0)
    return out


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
        t_ex = timed_steps(ex, a.explicit_steps)
        ex.close()
        per_ex = sum(t_ex) / len(t_ex)
        print(f"explicit (2 mm/s, 1 ms steps): {', '.join(f'{t:.2f}' for t in t_ex)} s per step; "
              f"{per_ex:.2f} s per step -> {per_ex * STEPS:.0f} s for {STEPS} steps (extrapolated)")
        qs = Instance(a.fmu, unzip_dir, {**start, "solver": "quasi_static"})
        t_qs = timed_steps(qs, a.qs_steps)
        qs.close()
        summary = next((m for m in qs.messages if SUMMARY.search(m)), None)
        print(f"quasi_static: {sum(t_qs):.1f} s for {len(t_qs)} steps; first steps "
              f"{', '.join(f'{t:.1f}' for t in t_qs[:5])} s; per step over each tenth of the "
              f"steps: {', '.join(f'{sum(c) / len(c):.2f}' for c in chunks(t_qs, 10))} s; "
              f"slowest {max(t_qs):.1f} s")
        if summary:
            print(summary)
            steps, newton, facts, per_fact = SUMMARY.search(summary).groups()
            print(f"Newton iterations per step {int(newton) / int(steps):.2f}, factorisations "
                  f"per step {int(facts) / int(steps):.2f}, {float(per_fact):.2f} s per "
                  "factorisation")
        rest = t_qs[-1] * (STEPS - len(t_qs))
        print(f"quasi_static {STEPS} steps (extrapolated from the last measured step for the "
              f"other {STEPS - len(t_qs)}): {sum(t_qs) + rest:.0f} s; explicit/quasi_static "
              f"{per_ex * STEPS / (sum(t_qs) + rest):.2f}")


if __name__ == "__main__":
    main()
