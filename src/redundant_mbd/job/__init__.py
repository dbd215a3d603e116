"""A whole part as one program: a job file names a scene and its strokes; every stroke is
planned (in parallel, cached by content), sprayed forwards or backwards at the asked TCP speed,
joined to the next by a flying (or stop-and-go) jerk-limited transition checked on the exact
motion and kept clear of the obstacles, in the order with the shortest cycle.

The modules, in the order a job goes through them: :mod:`.spec` (the job file), :mod:`.strokes`
(planning, directions, speeds), :mod:`.transitions` (the motions between strokes),
:mod:`.order` (the order and the variants), :mod:`.plan` (all of it, the lazy search),
:mod:`.program` (the whole motion, its limits and exports), :mod:`.output` (the folder),
:mod:`.verify` (the folder re-checked). docs/job.md has the file format and the example.
"""

from .order import EXACT_LIMIT, Tour, best_tour
from .output import JOB_SCHEMA, job_document, write_job
from .plan import JobPlan, plan_job
from .program import KINDS, JobProgram, JobSamples, Phase
from .spec import JobError, JobSpec, Stroke, load_job
from .verify import JobCheck, load_program, verify_job

__all__ = [
    "EXACT_LIMIT",
    "JOB_SCHEMA",
    "KINDS",
    "JobCheck",
    "JobError",
    "JobPlan",
    "JobProgram",
    "JobSamples",
    "JobSpec",
    "Phase",
    "Stroke",
    "Tour",
    "best_tour",
    "job_document",
    "load_job",
    "load_program",
    "plan_job",
    "verify_job",
    "write_job",
]
