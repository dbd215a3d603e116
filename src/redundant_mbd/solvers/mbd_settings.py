"""The settings of the MBD solver (:class:`MBDSettings`) and its constants: what a scene file
reads without loading the solver."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Literal

import numpy as np

from ..exceptions import InputError

Coordinates = Literal["bernstein", "monomial"]
SpreadRule = Literal["absolute", "paper"]
NoiseRule = Literal["reference", "paper"]
InitRule = Literal["zeros", "normal"]
DualRule = Literal["ascent", "paper"]
Precision = Literal["float64", "float32"]
RngLike = np.random.Generator | int | None

#: Tolerance margin (m) a float32-scored sample needs to count as feasible (float32 E is within
#: about 1e-6 m of float64 on the shipped scene; see tests/test_fast.py).
FLOAT32_MARGIN = 1e-5
#: The same for the angle of an orientation task, radians.
FLOAT32_ANGLE_MARGIN = 1e-4
#: With collision checking: the checked pairs that come within this distance (m) of the
#: clearance at the reference trajectory are linearised for scoring the samples.
CONTACT_BAND = 0.05
#: ... at every k-th path point (and the last one).
CONTACT_STRIDE = 4
#: ... around a reference that is the iterate of every k-th step (and theta0 at the start).
CONTACT_INTERVAL = 20
#: Room (m) above the clearance that a sample's linearised distance must keep to count as
#: feasible: the linearisation error of a sample (docs/solvers.md, "MBD and collisions").
CONTACT_MARGIN = 0.002


@dataclass(frozen=True)
class MBDSettings:
    """Settings of :func:`solve_mbd` (defaults chosen by measurement: docs/benchmarks.md).

    Attributes:
        steps: Reverse diffusion steps ``N~`` (> 0).
        samples: Candidates per step ``N_s`` (> 1).
        temperature: Softmax temperature ``tau`` on standardised costs (> 0).
        beta_start: First value of the linear beta schedule.
        beta_end: Last value of the linear beta schedule.
        spread: Exploration range ``sigma``: radians (or metres) per sampling coordinate for
            ``spread_rule="absolute"``; unused for ``"paper"``.
        spread_rule: ``"absolute"``: ``sigma = spread`` for every coefficient. ``"paper"``: the
            paper's rule ``|theta0_jk| + sigma_jk = qbar_j / d`` in monomial coordinates, with
            negative values (frequent for degree-9 fits) set to 0.
        coordinates: Sampling coordinates, ``"bernstein"`` (control points) or ``"monomial"``.
        noise: Sampling standard deviation at step t: ``"reference"``: ``sqrt(1 - abar_t)`` (the
            reference MBD code); ``"paper"``: ``sqrt(1 / abar_{t-1} - 1)`` (Algorithm 1).
        init: Initial diffusion state: ``"zeros"`` (start at theta0) or ``"normal"`` (``N(0, I)``,
            the paper).
        penalty_weight: Initial adaptive weight ``lambda`` (>= 0).
        dual_step: Step ``gamma`` of the ``lambda`` update (>= 0).
        dual_update: ``"ascent"``: ``lambda <- max(0, lambda + gamma (E/eps - 1))``; ``"paper"``:
            the printed ``lambda <- max(0, lambda - gamma (E - eps))`` (shrinks lambda while the
            error is too large).
        projection: Project every sample onto the path constraint before it is scored (one
            Gauss-Newton step of the tool arm, :meth:`MinTimeProblem.project`).
        projection_iterations: Gauss-Newton iterations per projection.
        projection_stride: The projection runs on every ``projection_stride``-th path point (and
            the last; at least 4 points per coefficient); samples are always scored on every
            point. 4 by measurement: a much cheaper step than 1 on the fan-blade scene, mean t_f
            and feasibility held (docs/benchmarks.md, "Projection stride").
        elitism: Track the best sample meeting the tolerance and the position limits (theta0
            included) and return it when it beats the final iterate.
        clip: Clip samples to [-1, 1] (Algorithm 1, line 6).
        precision: Arithmetic of the compiled kernels that score the samples, ``"float64"`` or
            ``"float32"``. The returned trajectory is always re-verified in float64; with float32,
            a sample counts as feasible only if it meets the tolerance with a margin of
            ``FLOAT32_MARGIN``.
    """

    steps: int = 200
    samples: int = 256
    temperature: float = 0.1
    beta_start: float = 1e-4
    beta_end: float = 1e-2
    spread: float = 0.1
    spread_rule: SpreadRule = "absolute"
    coordinates: Coordinates = "bernstein"
    noise: NoiseRule = "reference"
    init: InitRule = "zeros"
    penalty_weight: float = 1.0
    dual_step: float = 0.1
    dual_update: DualRule = "ascent"
    projection: bool = True
    projection_iterations: int = 2
    projection_stride: int = 4
    elitism: bool = True
    clip: bool = True
    precision: Precision = "float32"

    def __post_init__(self) -> None:
        def need(ok: bool, key: str, what: str) -> None:
            if not ok:
                raise InputError(f"solver setting {key}={getattr(self, key)!r}: {what}")

        for key in ("steps", "samples", "projection_iterations", "projection_stride"):
            value = getattr(self, key)
            need(
                isinstance(value, int | np.integer) and not isinstance(value, bool),
                key,
                "must be an integer",
            )
        need(self.steps > 0, "steps", "must be > 0")
        need(self.samples > 1, "samples", "must be > 1")
        need(self.projection_iterations > 0, "projection_iterations", "must be > 0")
        need(self.projection_stride > 0, "projection_stride", "must be > 0")
        need(np.isfinite(self.temperature) and self.temperature > 0, "temperature", "must be > 0")
        need(0 < self.beta_start < 1, "beta_start", "must be in (0, 1)")
        need(0 < self.beta_end < 1, "beta_end", "must be in (0, 1)")
        need(np.isfinite(self.spread) and self.spread > 0, "spread", "must be > 0")
        need(
            np.isfinite(self.penalty_weight) and self.penalty_weight >= 0,
            "penalty_weight",
            "must be >= 0",
        )
        need(np.isfinite(self.dual_step) and self.dual_step >= 0, "dual_step", "must be >= 0")
        for key, choices in (
            ("spread_rule", ("absolute", "paper")),
            ("coordinates", ("bernstein", "monomial")),
            ("noise", ("reference", "paper")),
            ("init", ("zeros", "normal")),
            ("dual_update", ("ascent", "paper")),
            ("precision", ("float64", "float32")),
        ):
            need(getattr(self, key) in choices, key, f"choose one of {list(choices)}")

    @classmethod
    def paper(cls, **overrides: object) -> MBDSettings:
        """Algorithm 1 as printed: monomial coordinates, the paper's spread rule, noise and
        initialisation, the printed lambda update, no projection and no elitism."""
        base = cls(
            coordinates="monomial",
            spread_rule="paper",
            noise="paper",
            init="normal",
            dual_update="paper",
            projection=False,
            elitism=False,
        )
        return replace(base, **overrides)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, object]:
        return asdict(self)
