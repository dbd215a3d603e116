"""Every method of the upper-level problem as data: one :class:`MethodSpec` per name in
:data:`METHOD_TABLE`, the one place that says what a method is (qpsolvers' table of backends is
the model). The registry (:func:`~redundant_mbd.solvers.registry.solve`), the command line, the
scene and the sweep read it.

====================  ==========================================================================
``scp``               sequential convex programming from theta0 (:mod:`.scp`; the default)
``mbd-scp``           MBD, then SCP from its answers (:mod:`.pipeline`)
``mbd``               the library's MBD solver (:func:`~redundant_mbd.solvers.mbd.solve_mbd_batch`)
``mbd-paper``         Algorithm 1 as printed (:meth:`~redundant_mbd.solvers.mbd.MBDSettings.paper`)
``bilevel``           the predecessor's primal-dual method (:mod:`redundant_mbd.baselines.bilevel`)
``ipopt``             IPOPT on the full NLP (:mod:`redundant_mbd.baselines.ipopt`, ``baselines``
                      extra)
``cmaes``             CMA-ES on MBD's objective and budget (:mod:`redundant_mbd.baselines.cmaes`,
                      ``baselines`` extra)
``mbd-polish``        MBD, then IPOPT with an L-BFGS Hessian from its answer
                      (:mod:`redundant_mbd.baselines.polish`, ``baselines`` extra)
====================  ==========================================================================

Importing this module imports no solver: each ``run`` imports its method when called, so the
command line can list the methods without loading them, and ``solvers`` never imports
``baselines`` at module level.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any


@dataclass(frozen=True)
class MethodCall:
    """What :func:`~redundant_mbd.solvers.registry.solve` hands a method's run function.

    Attributes:
        problem: The problem.
        theta0: Initial coefficients per start, shape (n_starts, n_joints, n_coeffs).
        settings: MBD's settings (None: the method's default) for the methods that read them.
        rng: Seed of the random methods.
        method_settings: The method's own settings, or None for its defaults.
        callback: MBD's per-step callback, or None.
        progress: Where SCP shows every start's state while it runs
            (:data:`redundant_mbd.progress.Show`), or None.
    """

    problem: Any
    theta0: Any
    settings: Any = None
    rng: Any = 0
    method_settings: Any = None
    callback: Any = None
    progress: Any = None


#: ``run(call) -> list[Solution]``: one re-verified solution per start.
Runner = Callable[[MethodCall], list[Any]]


@dataclass(frozen=True)
class MethodSpec:
    """What one method is.

    Attributes:
        name: The method's name (``--method``, a sweep's ``method``, :func:`solve`'s first
            argument).
        summary: One line for listings.
        run: Solves every start of a :class:`MethodCall`; one re-verified ``Solution`` per
            start.
        avoids_collisions: Whether the method keeps a scene's clearance while it optimises
            (the others' answers are only checked for it).
        reads_mbd_settings: Whether MBD's settings (a scene's ``[solver]``, the CLI's MBD
            options) change what the method does.
        optimises_cycle: Whether the method minimises a problem's ``objective = "cycle"``
            (the others minimise ``t_f`` only and refuse such a problem).
        extra: The install extra the method needs (``pip install '.[EXTRA]'``), or None.
        from_scene: The method's settings from a scene, or None where a scene has none.
        defaults: The method's default settings (to apply the CLI's overrides to), or None.
        iterations_field: The field of its settings that ``--iterations`` sets, or None.
        wall_time_field: The field of its settings that ``--max-wall-time`` sets, or None.
    """

    name: str
    summary: str
    run: Runner
    avoids_collisions: bool = False
    reads_mbd_settings: bool = False
    optimises_cycle: bool = False
    extra: str | None = None
    from_scene: Callable[[Any], Any] | None = None
    defaults: Callable[[], Any] | None = None
    iterations_field: str | None = None
    wall_time_field: str | None = None


def _scp(call: MethodCall) -> list[Any]:
    from .scp import solve_scp_batch

    return solve_scp_batch(call.problem, call.theta0, call.method_settings, call.progress)


def _mbd_scp(call: MethodCall) -> list[Any]:
    from .pipeline import solve_mbd_scp

    return solve_mbd_scp(
        call.problem,
        call.theta0,
        call.settings,
        call.method_settings,
        rng=call.rng,
        callback=call.callback,
        progress=call.progress,
    )


def _mbd(call: MethodCall) -> list[Any]:
    from .mbd import solve_mbd_batch

    return solve_mbd_batch(
        call.problem, call.theta0, call.settings, rng=call.rng, callback=call.callback
    )


def _mbd_paper(call: MethodCall) -> list[Any]:
    from .mbd import MBDSettings, solve_mbd_batch

    paper = call.settings if call.settings is not None else MBDSettings.paper()
    return solve_mbd_batch(call.problem, call.theta0, paper, rng=call.rng, callback=call.callback)


def _one_by_one(call: MethodCall, solve_one: Callable[[int, Any], Any]) -> list[Any]:
    """Each start solved in turn, ``call.progress`` shown how many are done
    (:func:`redundant_mbd.progress.in_turn`)."""
    from ..progress import in_turn

    return in_turn(list(call.theta0), solve_one, call.progress)


def _bilevel(call: MethodCall) -> list[Any]:
    from ..baselines.bilevel import solve_bilevel

    return _one_by_one(call, lambda _, t0: solve_bilevel(call.problem, t0, call.method_settings))


def _ipopt(call: MethodCall) -> list[Any]:
    from ..baselines.ipopt import IpoptNLP, IpoptSettings, solve_ipopt

    nlp = IpoptNLP(call.problem, call.method_settings or IpoptSettings())
    return _one_by_one(call, lambda _, t0: solve_ipopt(call.problem, t0, nlp=nlp))


def _cmaes(call: MethodCall) -> list[Any]:
    from ..baselines.cmaes import CMAESSettings, solve_cmaes
    from .mbd import MBDSettings

    seed = call.rng if isinstance(call.rng, int) or call.rng is None else 0
    cma = call.method_settings or CMAESSettings.matching(call.settings or MBDSettings())
    return _one_by_one(
        call, lambda k, t0: solve_cmaes(call.problem, t0, replace(cma, seed=(seed or 0) + k))
    )


def _mbd_polish(call: MethodCall) -> list[Any]:
    from ..baselines.polish import POLISH, solve_mbd_polish

    return solve_mbd_polish(
        call.problem,
        call.theta0,
        call.settings,
        rng=call.rng,
        polish=call.method_settings or POLISH,
        callback=call.callback,
        progress=call.progress,
    )


def _bilevel_defaults() -> Any:
    from ..baselines.bilevel import BilevelSettings

    return BilevelSettings()


def _ipopt_defaults() -> Any:
    from ..baselines.ipopt import IpoptSettings

    return IpoptSettings()


def _polish_defaults() -> Any:
    from ..baselines.polish import POLISH

    return POLISH


def _scene_scp(scene: Any) -> Any:
    return scene.scp


#: Every method, by name, in the order the listings show them.
METHOD_TABLE: dict[str, MethodSpec] = {
    spec.name: spec
    for spec in (
        MethodSpec(
            "scp",
            "sequential convex programming from theta0 (the default)",
            _scp,
            avoids_collisions=True,
            optimises_cycle=True,
            from_scene=_scene_scp,
            iterations_field="iterations",
        ),
        MethodSpec(
            "mbd-scp",
            "MBD, then SCP from its answers (the better of the two per start)",
            _mbd_scp,
            avoids_collisions=True,
            optimises_cycle=True,
            reads_mbd_settings=True,
            from_scene=_scene_scp,
            iterations_field="iterations",
        ),
        MethodSpec(
            "mbd",
            "the library's model-based diffusion",
            _mbd,
            avoids_collisions=True,
            reads_mbd_settings=True,
        ),
        MethodSpec(
            "mbd-paper",
            "Algorithm 1 of the paper as printed",
            _mbd_paper,
            avoids_collisions=True,
            reads_mbd_settings=True,
        ),
        MethodSpec(
            "bilevel",
            "the predecessor's primal-dual bi-level method",
            _bilevel,
            defaults=_bilevel_defaults,
            iterations_field="iterations",
        ),
        MethodSpec(
            "ipopt",
            "IPOPT on the full NLP from theta0",
            _ipopt,
            extra="baselines",
            defaults=_ipopt_defaults,
            iterations_field="max_iterations",
            wall_time_field="max_wall_time",
        ),
        MethodSpec(
            "cmaes",
            "CMA-ES on MBD's objective, box and budget",
            _cmaes,
            reads_mbd_settings=True,
            extra="baselines",
        ),
        MethodSpec(
            "mbd-polish",
            "MBD, then IPOPT with an L-BFGS Hessian from its answer",
            _mbd_polish,
            reads_mbd_settings=True,
            extra="baselines",
            defaults=_polish_defaults,
            iterations_field="max_iterations",
            wall_time_field="max_wall_time",
        ),
    )
}

#: The method of ``redundant-mbd solve`` and of :func:`~redundant_mbd.solvers.registry.solve`
#: when none is named.
DEFAULT_METHOD = "scp"
#: Every method's name.
METHODS = tuple(METHOD_TABLE)


def method_spec(name: str) -> MethodSpec:
    """The method called ``name``.

    Raises:
        InputError: No method has that name (the message lists them).
    """
    try:
        return METHOD_TABLE[name]
    except KeyError:
        from ..exceptions import InputError

        raise InputError(f"unknown method {name!r}; choose one of {', '.join(METHODS)}") from None


def in_words(names: list[str]) -> str:
    """``a, b and c``: method names in a sentence."""
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} and {names[-1]}"
