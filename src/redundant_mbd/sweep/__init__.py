"""Layout and batch studies: a sweep file names a base scene and what varies; every job is the base
scene with one set of overrides, solved with one method; engines run the jobs in worker
processes (:class:`LocalEngine`) or on a Ray cluster (:class:`RayEngine`).

A job's result is one JSON record under ``DIR/jobs/<job id>.json``, written atomically by the
driver as the job comes back; the id is a hash of the resolved scene (with the contents of its
path and URDF files), the overrides and the method, so a rerun skips what is done and a job's
seed (from its id) is the same on every engine and worker. docs/sweeps.md has the file format.

The modules, in the order a sweep goes through them: :mod:`.spec` (the file, the jobs),
:mod:`.job` (one job and its record), :mod:`.engines`, :mod:`.driver`, :mod:`.outputs`.
"""

from .driver import Progress, SweepReport, run_sweep
from .engines import DEFAULT_RETRIES, LocalEngine, RayEngine
from .job import FAULT_ENV, WORKER_ENV, job_file, read_record, run_job
from .outputs import (
    RESULT_COLUMNS,
    best_per_job,
    components,
    read_records,
    score,
    summary,
    table_rows,
    write_outputs,
    write_plot,
)
from .spec import DEFAULT, JOB_SCHEMA, Job, Sweep, load_sweep, path_sweep

__all__ = [
    "DEFAULT",
    "DEFAULT_RETRIES",
    "FAULT_ENV",
    "JOB_SCHEMA",
    "RESULT_COLUMNS",
    "WORKER_ENV",
    "Job",
    "LocalEngine",
    "Progress",
    "RayEngine",
    "Sweep",
    "SweepReport",
    "best_per_job",
    "components",
    "job_file",
    "load_sweep",
    "path_sweep",
    "read_record",
    "read_records",
    "run_job",
    "run_sweep",
    "score",
    "summary",
    "table_rows",
    "write_outputs",
    "write_plot",
]
