"""One compression of the agglomerate through the FMU, driven call by call with fmpy.

The .fmu is extracted once per process (keyed by the SHA-256 of its bytes) and every run
instantiates, runs, terminates and frees its own instance: one library path per process, so
a process that runs many cases maps at most one copy of the shared library at a time.

The platen follows the harness convention (README, "Using the FMU from Rust"): before the
step from t_k to t_k+1 the input `platen_displacement` is set to speed * t_k+1, so the platen
reaches that value at the end of the step; outputs are read at t = 0 (after initialization)
and at every communication point.
"""

from __future__ import annotations

import atexit
import hashlib
import math
import os
import shutil
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)

#: The FMU that `compress` and `ensemble` use when none is given: $AGGLOMERATE_FMU, else
#: target/fmu/AgglomerateCompression.fmu relative to the current directory (what
#: `bash build/package.sh` writes).
DEFAULT_FMU = "target/fmu/AgglomerateCompression.fmu"

INPUT = "platen_displacement"

#: Defaults of a compression, as the harness's: 1 mm at 2 mm/s, communication step 1 ms.
DEFAULT_FINAL_DISPLACEMENT_M = 1e-3
DEFAULT_SPEED_M_PER_S = 2e-3
DEFAULT_STEP_S = 1e-3
#: Failure criterion of `until_failure`: the reaction force has fallen below this fraction
#: of its peak so far with at least one bond broken (the study's breakage criterion).
FAILURE_FORCE_FRACTION = 0.5
#: Displacement run on after the failure point, to record the post-failure response (m).
DEFAULT_AFTER_FAILURE_M = 0.1e-3

FMI_ERROR = 3  # fmi2Status fmi2Error


class CompressionError(RuntimeError):
    """The FMU refused a parameter or a call; the message holds what the FMU logged."""


def default_fmu_path() -> Path:
    return Path(os.environ.get("AGGLOMERATE_FMU", DEFAULT_FMU))


@dataclass(frozen=True)
class PreparedFmu:
    """An extracted .fmu: its folder, model description and content hash."""

    sha256: str
    unzip_dir: str
    model_description: object

    def variable(self, name):
        for v in self.model_description.modelVariables:
            if v.name == name:
                return v
        raise CompressionError(f"the FMU has no variable {name!r}")

    def outputs(self):
        """Output variables (Real and Integer) in declaration order."""
        return [
            v
            for v in self.model_description.modelVariables
            if v.causality == "output" and v.type in ("Real", "Integer")
        ]


_PREPARED: dict[str, PreparedFmu] = {}
_LOCK = threading.Lock()
_OWN_DIRS: list[str] = []


def _cleanup():
    for d in _OWN_DIRS:
        shutil.rmtree(d, ignore_errors=True)


atexit.register(_cleanup)


def fmu_bytes(fmu=None) -> bytes:
    path = Path(fmu) if fmu is not None else default_fmu_path()
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: no such FMU; build it with `bash build/package.sh` or pass its path"
        )
    return path.read_bytes()


def prepare_bytes(data: bytes, directory=None) -> PreparedFmu:
    """Extracts the .fmu given as bytes (once per process and content) into `directory`
    (a fresh temporary folder, removed at exit, when None)."""
    sha = hashlib.sha256(data).hexdigest()
    with _LOCK:
        prepared = _PREPARED.get(sha)
        if prepared is not None:
            return prepared
        if directory is None:
            base = tempfile.mkdtemp(prefix="agglomerate-fmu-")
            _OWN_DIRS.append(base)
        else:
            base = os.path.join(str(directory), f"agglomerate-fmu-{sha[:16]}")
            shutil.rmtree(base, ignore_errors=True)
            os.makedirs(base)
        archive = os.path.join(base, "model.fmu")
        with open(archive, "wb") as f:
            f.write(data)
        unzip_dir = os.path.join(base, "unzipped")
        extract(archive, unzip_dir)
        prepared = PreparedFmu(sha, unzip_dir, read_model_description(archive))
        _PREPARED[sha] = prepared
        return prepared


def prepare(fmu=None) -> PreparedFmu:
    """The extracted .fmu at path `fmu` (default: `default_fmu_path()`)."""
    return prepare_bytes(fmu_bytes(fmu))


def prepared(sha256: str) -> PreparedFmu | None:
    with _LOCK:
        return _PREPARED.get(sha256)


class _Instance:
    """One FMU2Slave instance whose log messages are collected in `messages`."""

    def __init__(self, fmu: PreparedFmu, name: str):
        self.fmu = fmu
        md = fmu.model_description
        self.slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=fmu.unzip_dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.messages: list[tuple[int, str]] = []

        def logger(env, instance_name, status, category, message):
            self.messages.append((status, message.decode(errors="replace")))

        # Kept referenced: the FMU may call them for the instance's whole life.
        self._logger = fmi2CallbackLoggerTYPE(logger)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.instantiated = False
        self.slave.instantiate(callbacks=self.callbacks, loggingOn=False)
        self.instantiated = True

    def errors(self) -> str:
        return "; ".join(m for s, m in self.messages if s >= FMI_ERROR)

    def set_parameter(self, name, value):
        v = self.fmu.variable(name)
        if v.causality != "parameter":
            raise CompressionError(f"{name!r} is not a parameter of the FMU ({v.causality})")
        if v.type == "Real":
            self.slave.setReal([v.valueReference], [float(value)])
        elif v.type == "Integer":
            if isinstance(value, float) and not value.is_integer():
                raise CompressionError(f"{name} = {value!r}: the parameter is an Integer")
            self.slave.setInteger([v.valueReference], [int(value)])
        elif v.type == "Boolean":
            self.slave.setBoolean([v.valueReference], [bool(value)])
        else:
            self.slave.setString([v.valueReference], [str(value)])

    def close(self):
        if self.instantiated:
            self.instantiated = False
            try:
                self.slave.terminate()
            except Exception:  # noqa: BLE001 - terminate is allowed to fail after an error
                pass
            # fmi2FreeInstance, then fmpy unloads the library (dlclose).
            self.slave.freeInstance()


def run_compression(
    fmu: PreparedFmu,
    parameters: dict,
    final_displacement: float,
    speed: float,
    step: float,
    until_failure: bool,
    after_failure: float = DEFAULT_AFTER_FAILURE_M,
    name: str = "agglomerate_fmu",
):
    """Runs one compression; returns (curve DataFrame, failure displacement in m or NaN).

    Raises CompressionError with the FMU's logged messages when a call fails."""
    if not (final_displacement > 0 and math.isfinite(final_displacement)):
        raise CompressionError(f"final_displacement = {final_displacement!r} m: must be > 0")
    if not (speed > 0 and math.isfinite(speed)):
        raise CompressionError(f"speed = {speed!r} m/s: must be > 0")
    if not (step > 0 and math.isfinite(step)):
        raise CompressionError(f"step = {step!r} s: must be > 0")
    stop_time = final_displacement / speed
    n_steps = max(1, round(stop_time / step))
    outputs = fmu.outputs()
    reals = [v for v in outputs if v.type == "Real"]
    ints = [v for v in outputs if v.type == "Integer"]
    real_vrs = [v.valueReference for v in reals]
    int_vrs = [v.valueReference for v in ints]
    names = [v.name for v in reals] + [v.name for v in ints]
    i_force = names.index("reaction_force")
    i_broken = names.index("broken_bonds")
    input_vr = fmu.variable(INPUT).valueReference

    inst = None
    rows = []
    times = []
    failure_m = math.nan
    try:
        inst = _Instance(fmu, name)
        s = inst.slave
        s.setupExperiment(startTime=0.0, stopTime=stop_time)
        for key, value in parameters.items():
            inst.set_parameter(key, value)
        s.enterInitializationMode()
        s.setReal([input_vr], [0.0])
        s.exitInitializationMode()

        def record(t):
            times.append(t)
            rows.append(list(s.getReal(real_vrs)) + list(s.getInteger(int_vrs)))

        record(0.0)
        peak = 0.0
        stop_at = math.inf
        for k in range(n_steps):
            t0 = stop_time * k / n_steps
            t1 = stop_time * (k + 1) / n_steps
            u1 = final_displacement * (k + 1) / n_steps
            s.setReal([input_vr], [u1])
            s.doStep(currentCommunicationPoint=t0, communicationStepSize=t1 - t0)
            record(t1)
            force = rows[-1][i_force]
            peak = max(peak, force)
            if until_failure:
                if (
                    math.isnan(failure_m)
                    and rows[-1][i_broken] > 0
                    and force < FAILURE_FORCE_FRACTION * peak
                ):
                    failure_m = u1
                    stop_at = u1 + after_failure
                if u1 >= stop_at - 1e-12:
                    break
    except CompressionError:
        raise
    except Exception as e:  # fmpy raises FMICallException; the FMU logged why
        logged = inst.errors() if inst is not None else ""
        raise CompressionError(f"{logged} ({e})" if logged else str(e)) from e
    finally:
        if inst is not None:
            inst.close()

    data = {"time": np.array(times, dtype=np.float64)}
    table = list(zip(*rows)) if rows else [[] for _ in names]
    for j, v in enumerate(reals):
        data[v.name] = np.array(table[j], dtype=np.float64)
    for j, v in enumerate(ints):
        data[v.name] = np.array(table[len(reals) + j], dtype=np.int64)
    order = ["time"] + [v.name for v in outputs]
    curve = pd.DataFrame({c: data[c] for c in order})
    curve.attrs["units"] = {"time": "s", **{v.name: (v.unit or "1") for v in outputs}}
    return curve, failure_m


def compress(
    fmu=None,
    structure=None,
    final_displacement=DEFAULT_FINAL_DISPLACEMENT_M,
    speed=DEFAULT_SPEED_M_PER_S,
    step=DEFAULT_STEP_S,
    parameters=None,
    until_failure=False,
    after_failure=DEFAULT_AFTER_FAILURE_M,
) -> pd.DataFrame:
    """Compresses one agglomerate through the FMU and returns every output at every
    communication point.

    fmu: path of the .fmu (default `default_fmu_path()`).
    structure: the `structure` parameter (built-in name or structure file); None keeps the
        FMU's default (cubic_tetrahedral).
    final_displacement: platen travel at the end (m); with `until_failure` the largest.
    speed: platen speed (m/s); step: communication step (s).
    parameters: any other FMU parameters by name, e.g. {"seed": 3, "bond_strength_cov": 0.2}.
    until_failure: stop `after_failure` (m) after the reaction force first fell below half
        its peak with bonds broken, or at `final_displacement`.

    Columns: `time` (s), then the FMU's outputs in declaration order with their units:
    reaction_force (N), peak_bond_stress (Pa),
    applied_displacement (m), bottom_reaction_force (N), max_compressive_bond_stress (Pa),
    max_tensile_bond_stress (Pa), max_shear_bond_stress (Pa), max_bond_strain (1),
    kinetic_energy (J), total_*_bond_stress (Pa), mean_bond_strain (1),
    largest_fragment_mass_fraction (1), and the Integer outputs intact_bonds, broken_bonds,
    fragments. `df.attrs["units"]` maps every column to its unit. Raises CompressionError
    with the FMU's message when it refuses a parameter or a step.
    """
    params = dict(parameters or {})
    if structure is not None:
        params["structure"] = structure
    curve, _ = run_compression(
        prepare(fmu), params, final_displacement, speed, step, until_failure, after_failure
    )
    return curve
