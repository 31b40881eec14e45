"""Instantiate / step / free / dlclose leaves nothing behind (issue 9, defect 3).

What `simulate_fmu` does for each run of a parameter sweep: extract the FMU into a fresh
folder, load the library, instantiate, step, free the instance, `dlclose` the library. After
each cycle the process must have its original thread count (the instance's pool threads are
joined by fmi2FreeInstance, and no work started rayon's process-wide pool, whose threads
never exit) and no mapping of that copy of the .so left in /proc/self/maps (a library stays
mapped while a live thread runs its code or holds one of its thread-local destructors).

Runs in a child process, so that the counts are not disturbed by other tests (fmpy, numpy
and earlier tests' libraries) and a failure cannot leak into the rest of the suite.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

CHILD = textwrap.dedent(
    """
    import json, os, shutil, sys, tempfile, time
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu_path = sys.argv[1]
    md = read_model_description(fmu_path)
    vr = {v.name: v.valueReference for v in md.modelVariables}

    def threads():
        return len(os.listdir("/proc/self/task"))

    def threads_after_exit(expected):
        # pthread_join returns once an exited thread has cleared its tid, which the kernel
        # does just before it reaps the thread: /proc may list it for a moment longer.
        deadline = time.monotonic() + 10.0
        while threads() != expected and time.monotonic() < deadline:
            time.sleep(0.001)
        return threads()

    def mappings(folder):
        with open("/proc/self/maps") as f:
            return [line.strip() for line in f if folder in line]

    # A simple cubic block of 10 x 10 x 10 particles at the doublet's spacing (4.25 mm
    # between centres of 2 mm spheres): 3 x 10 x 10 x 9 = 2700 bonds, above the 2048 from
    # which the bond forces are computed in parallel, also when the world is built.
    block = os.path.join(tempfile.mkdtemp(prefix="agglo_block_"), "block.csv")
    with open(block, "w") as f:
        f.write("x,y,z,radius\\n")
        for i in range(10):
            for j in range(10):
                for k in range(10):
                    f.write(f"{i * 4.25e-3},{j * 4.25e-3},{k * 4.25e-3},2e-3\\n")

    base = threads()
    cycles = []
    # The default structure with threads = 0 (one per core) and = 3; the doublet with
    # threads = 2; the block (parallel bond forces) with threads = 0.
    for k, (structure, n_threads) in enumerate(
        [("cubic_tetrahedral", 0), ("cubic_tetrahedral", 3), ("doublet", 2), (block, 0)]
    ):
        folder = str(extract(fmu_path, unzipdir=tempfile.mkdtemp(prefix="agglo_unload_")))
        fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=folder,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=f"cycle{k}",
        )
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setString([vr["structure"]], [structure])
        fmu.setInteger([vr["threads"]], [n_threads])
        fmu.exitInitializationMode()
        bonds = fmu.getInteger([vr["intact_bonds"]])[0]
        for i in range(3):
            fmu.setReal([vr["platen_displacement"]], [2e-3 * (i + 1) * 1e-3])
            fmu.doStep(currentCommunicationPoint=i * 1e-3, communicationStepSize=1e-3)
        during = threads()
        mapped_during = len(mappings(folder))
        fmu.terminate()
        fmu.freeInstance()
        after_free = threads_after_exit(base)
        fmu.freeLibrary()
        cycles.append(
            {
                "bonds": bonds,
                "during": during,
                "mapped_during": mapped_during,
                "after_free": after_free,
                "after_dlclose": threads_after_exit(base),
                "mapped_after": mappings(folder),
            }
        )
        shutil.rmtree(folder, ignore_errors=True)
    print("RESULT " + json.dumps({"base": base, "cycles": cycles}))
    """
)


def test_free_and_dlclose_leave_no_thread_and_no_mapping(fmu_path):
    r = subprocess.run(
        [sys.executable, "-c", CHILD, str(fmu_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    line = next(line for line in r.stdout.splitlines() if line.startswith("RESULT "))
    result = json.loads(line[len("RESULT ") :])
    base = result["base"]
    assert result["cycles"][3]["bonds"] == 2700, "the block must use the parallel path"
    for k, c in enumerate(result["cycles"]):
        # The measurement sees the library and the pool while the instance lives...
        assert c["mapped_during"] > 0, (k, c)
        assert c["during"] > base, (k, c)
        # ...and nothing of either once it is freed and the library closed.
        assert c["after_free"] == base, (k, c, base)
        assert c["after_dlclose"] == base, (k, c, base)
        assert c["mapped_after"] == [], (k, c)
