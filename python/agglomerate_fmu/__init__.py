"""Drive the AgglomerateCompression FMU (a DEM model of a bonded agglomerate crushed between
two platens) with fmpy: one compression (`compress`) or an ensemble of them on a
dask.distributed cluster (`ensemble`, `sweep`); `python -m agglomerate_fmu ensemble` is the
command line. All quantities in SI units: m, N, Pa, s."""

from .ensemble import (
    NONDETERMINISTIC_COLUMNS,
    RESULT_COLUMNS,
    case_id,
    ensemble,
    read_curve,
    read_runs,
    run_case,
    sweep,
)
from .fmu import CompressionError, compress, default_fmu_path
from .report import figures, summary, weibull_fit

__all__ = [
    "CompressionError",
    "NONDETERMINISTIC_COLUMNS",
    "RESULT_COLUMNS",
    "case_id",
    "compress",
    "default_fmu_path",
    "ensemble",
    "figures",
    "read_curve",
    "read_runs",
    "run_case",
    "summary",
    "sweep",
    "weibull_fit",
]
