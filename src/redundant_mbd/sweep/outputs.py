"""The sweep's outputs from its records: the table (CSV, Parquet), the summary and the plot."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from ..files import write_text_atomic
from .job import job_file, read_record
from .spec import Sweep

#: Columns of the table after the job id, the start and the overrides.
RESULT_COLUMNS = (
    "status",
    "reason",
    "method",
    "objective",
    "t_f",
    "cycle_s",
    "max_error_mm",
    "max_angle_error_deg",
    "dense_max_error_mm",
    "min_clearance_mm",
    "feasible",
    "runtime_s",
    "result_file",
)


def read_records(sweep: Sweep, out: Path) -> dict[str, dict[str, Any]]:
    """The records of the sweep's jobs under ``out`` (damaged or missing ones left out)."""
    found = {}
    for job in sweep.jobs:
        record = read_record(job_file(out, job.id), job.id)
        if record is not None:
            found[job.id] = record
    return found


def table_rows(
    sweep: Sweep, out: Path, records: dict[str, dict[str, Any]] | None = None
) -> list[dict[str, Any]]:
    """One row per job and start (one row for a failed job), in the sweep's job order; jobs
    without a record are left out. ``records``: read from ``out`` when None."""
    records = read_records(sweep, out) if records is None else records
    rows = []
    for job in sweep.jobs:
        record = records.get(job.id)
        if record is None:
            continue
        base: dict[str, Any] = {"job": job.id}
        for key in sweep.keys:
            value: Any = job.path if key == "path" else job.overrides.get(key)
            base[key] = json.dumps(value) if isinstance(value, list | dict) else value
        base.update(
            status=record["status"],
            reason=record["reason"],
            method=record["method"],
            result_file=str(Path("jobs") / f"{job.id}.json"),
        )
        if record["status"] != "ok":
            rows.append({"start": None, **base})
            continue
        for entry in record["starts"]:
            doc = entry["result"]
            mm = lambda v: None if v is None else 1e3 * v  # noqa: E731
            angle = doc.get("max_angle_error")
            rows.append(
                {
                    "start": entry["start"],
                    **base,
                    "objective": doc.get("objective", "t_f"),
                    "t_f": doc["t_f"],
                    "cycle_s": doc.get("cycle_estimate"),
                    "max_error_mm": mm(doc["max_error"]),
                    "max_angle_error_deg": None if angle is None else math.degrees(angle),
                    "dense_max_error_mm": mm(doc.get("dense_max_error")),
                    "min_clearance_mm": mm(doc.get("min_clearance")),
                    "feasible": bool(doc["feasible"]),
                    "runtime_s": doc["runtime_s"],
                }
            )
    return rows


def write_outputs(
    sweep: Sweep, out: Path, records: dict[str, dict[str, Any]] | None = None
) -> list[Path]:
    """``results.csv``, ``results.parquet`` (with pyarrow), ``summary.md``, ``sweep.png``
    (with matplotlib) from the records under ``out`` (or ``records``); the files written."""
    rows = table_rows(sweep, out, records)
    columns = ["job", "start", *sweep.keys, *RESULT_COLUMNS]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_cell(row.get(k)) for k in columns})
    files = [write_text_atomic(buffer.getvalue(), out / "results.csv")]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        pass
    else:
        table = pa.table({k: _arrow_column(pa, [r.get(k) for r in rows]) for k in columns})
        tmp = out / ".results.parquet.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, out / "results.parquet")
        files.append(out / "results.parquet")
    files.append(write_text_atomic(summary(sweep, rows), out / "summary.md"))
    plot = write_plot(sweep, rows, out / "sweep.png")
    if plot is not None:
        files.append(plot)
    return files


def _arrow_column(pa: Any, values: list[Any]) -> Any:
    """A Parquet column: its values' own type, or text when they mix types (a grid of ints and
    floats stays numeric) or are all missing."""
    kinds = {type(v) for v in values if v is not None}
    if kinds <= {int, float} and float in kinds:
        values = [None if v is None else float(v) for v in values]
    elif len(kinds) != 1:
        return pa.array([None if v is None else str(v) for v in values], pa.string())
    return pa.array(values)


def _csv_cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return value


def score(row: dict[str, Any]) -> float:
    """What a row's solve minimised: its cycle (run-up + t_f + run-out) with objective "cycle"
    (inf where it has none: last), else its t_f, s."""
    if row.get("objective") != "cycle":
        return float(row["t_f"])
    cycle = row.get("cycle_s")
    return math.inf if cycle is None else float(cycle)


def score_name(rows: list[dict[str, Any]]) -> str:
    """``"cycle"`` when every solve of ``rows`` minimised the cycle, else ``"t_f"`` where every
    one minimised t_f, else ``"objective"`` (a sweep over the objective)."""
    kinds = {str(r.get("objective")) for r in rows if r.get("status") == "ok"}
    return kinds.pop() if len(kinds) == 1 else "objective"


def best_per_job(rows: list[dict[str, Any]]) -> dict[str, float]:
    """The smallest feasible objective value (:func:`score`) of each job (NaN where no start is
    feasible or it failed)."""
    out: dict[str, float] = {}
    for row in rows:
        value = score(row) if row.get("feasible") else math.nan
        old = out.get(row["job"], math.nan)
        out[row["job"]] = value if math.isnan(old) or value < old else old
    return out


def summary(sweep: Sweep, rows: list[dict[str, Any]]) -> str:
    """The Markdown summary: counts, the best layouts, the spread of the objective's values (the
    cycle, or t_f), failures by reason."""
    jobs = {r["job"] for r in rows}
    name = score_name(rows)
    failed = [r for r in rows if r["status"] != "ok"]
    best = best_per_job(rows)
    feasible = sorted(v for v in best.values() if not math.isnan(v))
    lines = [
        f"# Sweep {sweep.file.name}",
        "",
        f"Base scene `{sweep.scene_file.name}`, method `{sweep.method}`, {len(sweep.jobs)} jobs "
        f"({sweep.kind}); {len(jobs)} with a record, {len({r['job'] for r in failed})} failed, "
        f"{len(feasible)} with a feasible start.",
        "",
        f"## Best layouts (smallest feasible {name})",
        "",
    ]
    ranked = sorted(
        (r for r in rows if r.get("feasible")), key=lambda r: (score(r), r["job"], r["start"])
    )
    if ranked:
        lines.append(
            "| cycle (s) | t_f (s) | error (mm) | " + " | ".join(sweep.keys) + " | start | job |"
        )
        lines.append(
            "| --- | --- | --- | " + " | ".join("---" for _ in sweep.keys) + " | --- | --- |"
        )
        for r in ranked[:10]:
            cells = [_short(r.get(k)) for k in sweep.keys]
            cycle = "-" if r.get("cycle_s") is None else f"{r['cycle_s']:.4f}"
            lines.append(
                f"| {cycle} | {r['t_f']:.4f} | {r['max_error_mm']:.2f} | "
                + " | ".join(cells)
                + f" | {r['start']} | `{r['job']}` |"
            )
    else:
        lines.append("No feasible answer.")
    lines += ["", f"## Spread of {name} (best feasible start per job)", ""]
    if feasible:
        q = np.quantile(feasible, [0.0, 0.1, 0.5, 0.9, 1.0])
        lines.append("| min | 10 % | median | 90 % | max | jobs |")
        lines.append("| --- | --- | --- | --- | --- | --- |")
        lines.append("| " + " | ".join(f"{v:.4f}" for v in q) + f" | {len(feasible)} |")
    else:
        lines.append("None.")
    infeasible = sum(1 for r in rows if r["status"] == "ok" and not r["feasible"])
    lines += ["", "## Failures by reason", ""]
    reasons = Counter(r["reason"] for r in failed)
    if infeasible:
        lines.append(f"- {infeasible} starts ran but missed a tolerance (infeasible answers)")
    for reason, n in reasons.most_common():
        lines.append(f"- {n} jobs: {reason}")
    if not reasons and not infeasible:
        lines.append("None.")
    return "\n".join(lines) + "\n"


def _short(value: Any) -> str:
    """A table cell of the summary: numbers to 4 decimals (the CSV keeps every digit), a path
    file by its name."""
    if isinstance(value, str) and value.startswith("["):
        value = json.loads(value)
    if isinstance(value, list):
        return "[" + ", ".join(_short(v) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:.4f}".rstrip("0").rstrip(".") if abs(value) >= 1e-4 else f"{value:.2g}"
    if isinstance(value, str) and os.sep in value:
        return Path(value).name
    return str(value)


def components(sweep: Sweep) -> list[tuple[str, list[float]]]:
    """The varied scalar components of the overrides (``key`` or ``key[i]``), each with its
    value per job, the most varied first (by distinct values, then spread). Values that are not
    numbers (path files, URDF names, flags) count as categories 0, 1, ... in sorted order."""
    out = []
    for key in sweep.keys:
        raw = [j.path if key == "path" else j.overrides.get(key) for j in sweep.jobs]
        try:
            values = [np.atleast_1d(np.asarray(v, dtype=float)) for v in raw]
        except (TypeError, ValueError):
            names = sorted({json.dumps(v) for v in raw})
            out.append((key, [float(names.index(json.dumps(v))) for v in raw]))
            continue
        if any(v.ndim != 1 for v in values):  # lists of lists (tool_rpys)
            names = sorted({json.dumps(v) for v in raw})
            out.append((key, [float(names.index(json.dumps(v))) for v in raw]))
            continue
        width = min(len(v) for v in values)
        for i in range(width):
            column = [float(v[i]) for v in values]
            name = key if max(len(v) for v in values) == 1 else f"{key}[{i}]"
            out.append((name, column))
    varied = [(n, c) for n, c in out if len(set(c)) > 1]
    return sorted(varied, key=lambda nc: (-len(set(nc[1])), -float(np.ptp(nc[1]))))


def write_plot(sweep: Sweep, rows: list[dict[str, Any]], file: Path) -> Path | None:
    """The objective's value (:func:`score`: the cycle, or t_f) over the two most varied
    components: a heatmap (the smallest over the other axes)
    for a grid, a scatter for random samples; jobs without a feasible start marked x. None
    without matplotlib or without a varied component."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    axes = components(sweep)
    if not axes:
        return None
    best = best_per_job(rows)
    label = f"best feasible {score_name(rows)} (s)"
    value = np.array([best.get(j.id, math.nan) for j in sweep.jobs])
    done = np.array([j.id in best for j in sweep.jobs])
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=110)
    (nx, x_values), *rest = axes
    x = np.asarray(x_values)
    y = np.asarray(rest[0][1]) if rest else np.zeros_like(x)
    ny = rest[0][0] if rest else ""
    if sweep.kind == "grid":
        xs, ys = np.unique(x), np.unique(y)
        grid = np.full((len(ys), len(xs)), np.nan)
        miss = np.zeros_like(grid, dtype=bool)
        for xi, yi, v, d in zip(x, y, value, done, strict=True):
            i, k = np.searchsorted(ys, yi), np.searchsorted(xs, xi)
            if not math.isnan(v):
                grid[i, k] = v if math.isnan(grid[i, k]) else min(grid[i, k], v)
            miss[i, k] |= d and math.isnan(v)
        image = ax.imshow(grid, origin="lower", cmap="viridis_r", aspect="auto")
        for i, k in zip(*np.nonzero(miss & np.isnan(grid)), strict=True):
            ax.text(k, i, "x", ha="center", va="center", color="red", fontsize=14)
        for i, k in zip(*np.nonzero(~np.isnan(grid)), strict=True):
            ax.text(
                k,
                i,
                f"{grid[i, k]:.3f}",
                ha="center",
                va="center",
                fontsize=8,
                bbox={"facecolor": "white", "alpha": 0.7, "linewidth": 0},
            )
        ax.set_xticks(range(len(xs)), [f"{v:.3g}" for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:.3g}" for v in ys])
        fig.colorbar(image, ax=ax, label=label)
    else:
        ok = ~np.isnan(value)
        points = ax.scatter(x[ok], y[ok], c=value[ok], cmap="viridis_r", s=28)
        ax.scatter(x[done & ~ok], y[done & ~ok], marker="x", color="red", label="no feasible start")
        if ok.any():
            fig.colorbar(points, ax=ax, label=label)
        if (done & ~ok).any():
            ax.legend(loc="best", fontsize=8)
    ax.set_xlabel(nx)
    ax.set_ylabel(ny)
    title = f"{sweep.file.name}: {int(done.sum())}/{len(sweep.jobs)} jobs"
    others = [name for name, _ in axes[2:]]
    if others and sweep.kind == "grid":
        title += "\ncells: the best over " + ", ".join(others)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    tmp = file.with_name(f".{file.name}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, file)
    return file
