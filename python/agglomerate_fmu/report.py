"""Summary and figures of an ensemble: the force-displacement band, the histogram of the peak
force with a two-parameter Weibull fit, and the peak force against each swept parameter."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd


def weibull_fit(values):
    """Two-parameter Weibull fit (location 0) by maximum likelihood, scipy.stats.weibull_min:
    returns (shape m, scale F0 in the unit of `values`); NaN for fewer than 3 values."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) < 3 or np.ptp(x) == 0:
        return math.nan, math.nan
    shape, _, scale = stats.weibull_min.fit(x, floc=0)
    return float(shape), float(scale)


def throughput(table: pd.DataFrame):
    """(cases per minute, scheduler overhead per case in s) of an ensemble call: the overhead
    is the worker time not spent inside a case, (workers x elapsed - sum of case wall times)
    over the cases run; NaN when run in-process or when nothing ran."""
    n = table.attrs.get("ran", 0)
    elapsed = table.attrs.get("elapsed_s", math.nan)
    workers = table.attrs.get("workers", 0)
    if n <= 0 or not elapsed > 0:
        return math.nan, math.nan
    per_min = n / elapsed * 60.0
    if workers <= 0:
        return per_min, math.nan
    # Only the cases run by this call count (a resumed run skips the others).
    busy = table.attrs.get("ran_wall_time_s", math.nan)
    return per_min, (workers * elapsed - busy) / n


def summary(table: pd.DataFrame) -> str:
    """A plain-text summary of the table."""
    lines = []
    counts = table["status"].value_counts()
    lines.append(
        f"cases: {len(table)} (ok {counts.get('ok', 0)}, error {counts.get('error', 0)}, "
        f"lost {counts.get('lost', 0)}; {table.attrs.get('skipped', 0)} from a previous run)"
    )
    ok = table[table["status"] == "ok"]
    if len(ok):
        peak = ok["peak_force_n"]
        lines.append(
            f"peak force (N): mean {peak.mean():.2f}, std {peak.std(ddof=1) if len(ok) > 1 else 0:.2f}, "
            f"min {peak.min():.2f}, median {peak.median():.2f}, max {peak.max():.2f}"
        )
        u = ok["peak_displacement_m"] * 1e3
        lines.append(f"displacement at the peak (mm): mean {u.mean():.3f}, min {u.min():.3f}, max {u.max():.3f}")
        failed = ok["failure_displacement_m"].notna()
        if ok["until_failure"].any():
            uf = ok.loc[failed, "failure_displacement_m"] * 1e3
            text = f"failed (force below half the peak): {int(failed.sum())} of {len(ok)}"
            if len(uf):
                text += f", at (mm) mean {uf.mean():.3f}, min {uf.min():.3f}, max {uf.max():.3f}"
            lines.append(text)
        lines.append(
            f"at the end: broken bonds mean {ok['broken_bonds'].astype(float).mean():.1f}, "
            f"fragments mean {ok['fragments'].astype(float).mean():.2f}, largest fragment "
            f"mean {ok['largest_fragment_mass_fraction'].mean() * 100:.1f} % of the mass"
        )
        m, f0 = weibull_fit(peak)
        if math.isfinite(m):
            lines.append(f"Weibull fit of the peak force: modulus m = {m:.2f}, scale F0 = {f0:.2f} N")
        for name in table.attrs.get("swept", []):
            if name == "seed":
                continue
            by = ok.groupby(name)["peak_force_n"].agg(["count", "mean", "std"])
            lines.append(f"peak force (N) by {name}:")
            for value, r in by.iterrows():
                lines.append(f"  {name} = {value}: n {int(r['count'])}, mean {r['mean']:.2f}, std {r['std']:.2f}")
    errors = table[table["status"] != "ok"]
    for _, r in errors.head(5).iterrows():
        lines.append(f"case {r['case']} ({r['status']}): {r['error']}")
    if len(errors) > 5:
        lines.append(f"... and {len(errors) - 5} more cases not ok (see runs.csv)")
    wall = table["wall_time_s"]
    lines.append(f"wall time per case (s): mean {wall.mean():.2f}, sum {wall.sum():.1f}")
    per_min, overhead = throughput(table)
    if math.isfinite(per_min):
        text = (
            f"elapsed {table.attrs['elapsed_s']:.1f} s on {table.attrs.get('workers', 0)} "
            f"worker(s): {per_min:.1f} cases per minute"
        )
        if math.isfinite(overhead):
            text += f", scheduler overhead {overhead * 1e3:.0f} ms per case"
        lines.append(text)
    return "\n".join(lines)


def figures(table: pd.DataFrame, curves: dict, out_dir, fmt="png"):
    """Writes band.<fmt> (every force-displacement curve, and their median and 5-95 % band
    over the displacements that every case reaches), peak_force_weibull.<fmt> and
    peak_force_vs_<parameter>.<fmt> for every swept parameter into `out_dir`; returns their
    paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy import stats

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    ok = table[table["status"] == "ok"]
    meta = {"Software": None} if fmt == "png" else {"Date": None}

    # Force-displacement band: every curve thin, median and 5-95 % band on a common grid.
    fig, ax = plt.subplots(figsize=(6.4, 4.2), layout="constrained")
    grid_end = max((curves[c]["applied_displacement"].max() for c in ok["case_id"] if c in curves), default=0.0)
    if grid_end > 0:
        grid = np.linspace(0.0, grid_end, 400)
        stack = []
        for cid in ok["case_id"]:
            if cid not in curves:
                continue
            c = curves[cid]
            u = c["applied_displacement"].to_numpy()
            f = c["reaction_force"].to_numpy()
            ax.plot(u * 1e3, f, color="0.5", lw=0.4, alpha=0.7)
            stack.append(np.interp(grid, u, f, right=np.nan))
        stack = np.array(stack)
        # The band only where every case still runs: after the first case stops (at its
        # failure), the survivors are the stronger cases and their median would be biased.
        valid = np.isfinite(stack).all(axis=0)
        lo, med, hi = np.percentile(stack[:, valid], [5, 50, 95], axis=0)
        end = grid[valid][-1] * 1e3
        ax.fill_between(grid[valid] * 1e3, lo, hi, color="C0", alpha=0.3,
                        label=f"5-95 % of the cases (while all run, to {end:.2f} mm)")
        ax.plot(grid[valid] * 1e3, med, color="C0", lw=1.5, label="median")
        ax.plot([], [], color="0.5", lw=0.6, label=f"each case ({len(stack)})")
    ax.set_xlabel("platen displacement (mm)")
    ax.set_ylabel("reaction force (N)")
    ax.set_title("Force-displacement band")
    ax.legend(loc="upper left", fontsize="small")
    path = out_dir / f"band.{fmt}"
    fig.savefig(path, dpi=110, metadata=meta)
    plt.close(fig)
    written.append(path)

    # Histogram of the peak force with the Weibull fit.
    fig, ax = plt.subplots(figsize=(6.4, 4.2), layout="constrained")
    peaks = ok["peak_force_n"].to_numpy(dtype=float)
    if len(peaks):
        ax.hist(peaks, bins=max(5, int(np.sqrt(len(peaks))) + 1), density=True, color="C0",
                alpha=0.6, label=f"peak force, {len(peaks)} cases")
        m, f0 = weibull_fit(peaks)
        if math.isfinite(m):
            x = np.linspace(0.0, peaks.max() * 1.2, 300)
            ax.plot(x, stats.weibull_min.pdf(x, m, scale=f0), color="C3",
                    label=f"Weibull: m = {m:.2f}, F0 = {f0:.1f} N")
    ax.set_xlabel("peak reaction force (N)")
    ax.set_ylabel("probability density (1/N)")
    ax.set_title("Peak force distribution")
    ax.legend(fontsize="small")
    path = out_dir / f"peak_force_weibull.{fmt}"
    fig.savefig(path, dpi=110, metadata=meta)
    plt.close(fig)
    written.append(path)

    for name in table.attrs.get("swept", []):
        fig, ax = plt.subplots(figsize=(6.4, 4.2), layout="constrained")
        ax.scatter(ok[name], ok["peak_force_n"], s=14, color="C0")
        ax.set_xlabel(name)
        ax.set_ylabel("peak reaction force (N)")
        ax.set_title(f"Peak force against {name}")
        path = out_dir / f"peak_force_vs_{name}.{fmt}"
        fig.savefig(path, dpi=110, metadata=meta)
        plt.close(fig)
        written.append(path)
    return written
