"""Compiled (numba) kernels for the solver's hot loop: fused, batched evaluation and projection.

Two functions are generated per chain *structure* (:mod:`redundant_mbd._kernelgen`: joint
kinds, which constant rotation/translation entries are 0 or +-1, task dimension, orientation
task) and compiled once; their machine code is cached on disk (:func:`kernel_directory`). Per
candidate trajectory (one thread per block of candidates) they run three loops over path points,
each one straight-line code that LLVM vectorises with one point per SIMD lane: ``project_block``
computes the workpiece frame at the projection points and runs the Gauss-Newton iterations of
the tool arm there; ``evaluate_block`` evaluates every point (``q``, ``q'``, ``q''`` from the
Bernstein coefficients, both chains, the error, the limits and the orientation, reduced by
halving trees). ``sin``/``cos`` are branch-free Cody-Waite + minimax polynomials (fdlibm's
float64 kernels, Cephes' float32 ones) because libm calls do not vectorise. No ``(samples x
points x joints)`` temporaries are made: memory is per thread, ``O(points)``. A kernel module
written for the first time is compiled by two processes at once (:meth:`Kernels.compile`).

The chain data are the arrays of :class:`~redundant_mbd.kinematics.SerialChain`, so every serial
revolute/prismatic chain is supported. :mod:`redundant_mbd.kinematics` and
:class:`~redundant_mbd.problem.MinTimeProblem`'s NumPy code are the reference these kernels are
tested against. numba is a required dependency, imported at the first use of a kernel;
:data:`AVAILABLE` tells whether it can be found (a problem made with ``backend="numpy"`` never
needs it).
"""

from __future__ import annotations

import hashlib
import importlib.util
import itertools
import logging
import os
import pickle
import subprocess
import sys
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import _emitter, _kernelgen
from ._kernelgen import Structure, chain_structure, vector_pattern
from .basis import _bernstein
from .cache import kernel_directory
from .kinematics import DualChain, SerialChain

AVAILABLE = importlib.util.find_spec("numba") is not None
_LOG = logging.getLogger(__name__)

#: Threads that evaluate candidates (disjoint ranges, the kernels release the GIL).
THREADS = max(1, int(os.environ.get("REDUNDANT_MBD_THREADS", os.cpu_count() or 1)))
_POOL: ThreadPoolExecutor | None = None
#: The names of the kernel pool's threads start with this.
POOL_THREAD_PREFIX = "redundant_mbd_kernels"
#: Fewest candidates per thread block.
MIN_BLOCK = 16


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None or _POOL._max_workers != THREADS:
        if _POOL is not None:
            _POOL.shutdown()
        _POOL = ThreadPoolExecutor(max_workers=THREADS, thread_name_prefix=POOL_THREAD_PREFIX)
    return _POOL


def shutdown_pool() -> None:
    """Ends the kernels' idle threads (the next batch starts new ones): before a fork, which
    must not copy a process with threads (:mod:`redundant_mbd.workers`)."""
    global _POOL
    if _POOL is not None:
        _POOL.shutdown(wait=True)
        _POOL = None


def chain_arrays(
    chain: SerialChain, dtype: type = np.float64, offset: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, tuple]:
    """``(rotations, translations, structure)``: contiguous arrays for the kernels and the
    chain's pattern (:func:`~redundant_mbd._kernelgen.chain_structure`, from the float64 values).

    ``offset`` (3,) is subtracted from the world position of the chain's start: a common shift of
    both chains leaves the relative chain unchanged and keeps float32 magnitudes small.
    """
    translations = np.array(chain.translations, dtype=np.float64)
    if offset is not None:
        translations[0] -= offset
    return (
        np.ascontiguousarray(chain.rotations, dtype=dtype),
        np.ascontiguousarray(translations, dtype=dtype),
        chain_structure(chain.rotations, translations, chain.prismatic),
    )


@dataclass
class Kernels:
    """The two compiled functions of one chain structure (numba dispatchers; see
    :func:`redundant_mbd._kernelgen.generate`)."""

    project: Any
    evaluate: Any
    #: The generated module's file.
    path: Path
    #: The file was written by this process: nothing of it can be in numba's cache yet.
    new: bool
    #: Argument types compiled for (:meth:`compile`).
    compiled: set = field(default_factory=set)

    def compile(self, project_args: tuple, evaluate_args: tuple) -> None:
        """Compile (or load from the cache) both functions for the types of these arguments.

        A module this process has just written is compiled by two processes at once: a helper
        process compiles ``project_block`` into numba's cache while this one compiles
        ``evaluate_block`` (the larger: the helper's start-up goes with the smaller), then this
        one loads ``project_block`` from the cache (or, if the helper failed, compiles it too).
        Two cores nearly halve the wait of a first solve.
        """
        if not hasattr(self.evaluate, "compile"):  # NUMBA_DISABLE_JIT: plain Python functions
            return
        from numba import typeof

        sig_p = tuple(typeof(a) for a in project_args)
        sig_e = tuple(typeof(a) for a in evaluate_args)
        if (sig_p, sig_e) in self.compiled:
            return
        with exclusive(self.path.with_suffix(".lock")):
            helper = None
            if self.new and sig_p not in self.project.signatures:
                helper = _compile_helper(self.path, "project_block", sig_p)

            def both() -> None:
                self.evaluate.compile(sig_e)
                if helper is not None:
                    try:
                        helper.wait(timeout=HELPER_TIMEOUT)
                    except subprocess.TimeoutExpired:
                        helper.kill()
                        helper.wait()
                self.project.compile(sig_p)

            compile_or_heal((self.evaluate, self.project), both, self.path.name)
        self.compiled.add((sig_p, sig_e))


def compile_or_heal(dispatchers: tuple[Any, ...], compile: Callable[[], object], what: str) -> None:
    """Run ``compile`` (numba compiles ``dispatchers``, or loads them from its on-disk cache);
    where that cache cannot be read (a crash or a full disk left a file of it truncated), the
    cache indexes of the dispatchers and of every jitted function of their modules (the helpers
    they call load from the same folder) are emptied, one warning line says so, and ``compile``
    runs again: the functions are recompiled and cached anew. A compile error of numba's own (a
    bug, not a damaged file) is raised as it is."""
    try:
        compile()
    except Exception as exc:
        from numba.core.errors import NumbaError

        caches: list[Any] = [getattr(d, "_cache", None) for d in _with_module_peers(dispatchers)]
        if isinstance(exc, NumbaError) or not any(hasattr(c, "flush") for c in caches):
            raise
        _LOG.warning(
            "the compiled-kernel cache of %s could not be read (%s: %s); recompiling it",
            what,
            type(exc).__name__,
            exc,
        )
        for cache in caches:
            if hasattr(cache, "flush"):
                cache.flush()  # numba's index of the cached functions, now empty
        compile()


def _with_module_peers(dispatchers: tuple[Any, ...]) -> list[Any]:
    """``dispatchers`` and the other numba dispatchers defined in their modules."""
    found = list(dispatchers)
    for dispatcher in dispatchers:
        module = sys.modules.get(getattr(getattr(dispatcher, "py_func", None), "__module__", ""))
        for value in vars(module).values() if module is not None else ():
            if hasattr(value, "py_func") and hasattr(value, "_cache") and value not in found:
                found.append(value)
    return found


@contextmanager
def exclusive(lock_file: Path) -> Iterator[None]:
    """Hold an exclusive advisory lock on ``lock_file`` (POSIX ``flock``; where that is missing
    or the file cannot be opened, no lock)."""
    try:
        import fcntl

        fh = open(lock_file, "a")
    except (ImportError, OSError):
        fh = None
    if fh is None:
        yield
        return
    with fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


#: Seconds to wait for a helper process compiling a kernel (then this process compiles it).
HELPER_TIMEOUT = 120.0

_HELPER = """
import importlib.util, pickle, sys
path, module_name, function = sys.argv[1:4]
signature = pickle.loads(sys.stdin.buffer.read())
spec = importlib.util.spec_from_file_location(module_name, path)
module = importlib.util.module_from_spec(spec)
sys.modules[module_name] = module
spec.loader.exec_module(module)
getattr(module, function).compile(signature)
"""


def _compile_helper(path: Path, function: str, signature: tuple) -> subprocess.Popen | None:
    """Start a process that compiles ``function`` of the kernel module at ``path`` for
    ``signature`` into numba's cache; None where that is not possible (then this process
    compiles it). ``REDUNDANT_MBD_COMPILE_HELPER=0`` turns helpers off."""
    if os.environ.get("REDUNDANT_MBD_COMPILE_HELPER", "1") == "0" or not sys.executable:
        return None
    try:
        helper = subprocess.Popen(
            [sys.executable, "-c", _HELPER, str(path), _module_name(path), function],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        assert helper.stdin is not None
        helper.stdin.write(pickle.dumps(signature))
        helper.stdin.close()
    except (OSError, pickle.PicklingError):
        return None
    return helper


_KERNELS: dict[Structure, Kernels] = {}


def _module_name(path: Path) -> str:
    return f"redundant_mbd_{path.stem}"


def _library_stamp() -> str:
    """Hash of the code a generated kernel depends on (this module, the generator and its
    emitter): a new version of any writes new kernel files, so no stale numba cache is ever
    loaded."""
    import numba

    digest = hashlib.sha256(numba.__version__.encode())
    for module in (__file__, _kernelgen.__file__, _emitter.__file__):
        digest.update(Path(module).read_bytes())
    return digest.hexdigest()


def kernel(structure: Structure) -> Kernels:
    """The kernels of one chain structure (the module is generated on first use; numba compiles
    its functions at :meth:`Kernels.compile`, or loads them from its cache)."""
    if structure not in _KERNELS:
        source = _kernelgen.generate(structure)
        key = hashlib.sha256((_library_stamp() + source).encode()).hexdigest()[:24]
        path = kernel_directory() / f"kernel_{key}.py"
        new = not path.exists()
        if new:
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(source)
            os.replace(tmp, path)  # atomic: concurrent processes never see half a file
        name = _module_name(path)
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # numba's cache finds the module's globals by its name
        spec.loader.exec_module(module)
        _KERNELS[structure] = Kernels(module.project_block, module.evaluate_block, path, new)
    return _KERNELS[structure]


#: The projection keeps at least this many points per trajectory coefficient (a smaller stride is
#: used on short paths), so that its least-squares refit stays well overdetermined.
PROJECTION_POINTS_PER_COEFF = 4


def projection_points(n_points: int, stride: int, n_coeffs: int = 1) -> np.ndarray:
    """Indices of the path points a projection with ``stride`` runs on: every ``stride``-th point
    and the last one, with the stride lowered until there are at least
    ``PROJECTION_POINTS_PER_COEFF * n_coeffs`` points (or all of them)."""
    if stride < 1:
        raise ValueError(f"projection stride must be >= 1, got {stride}")
    need = min(n_points, PROJECTION_POINTS_PER_COEFF * n_coeffs)
    while True:
        idx = np.unique(np.r_[np.arange(0, n_points, stride), n_points - 1])
        if stride == 1 or len(idx) >= need:
            return idx
        stride -= 1


class FastChain:
    """The kernels bound to one relative chain, one path and one set of limits.

    The kernels take monomial coefficients (float64) and change them to Bernstein control points
    in float64 before they compute in their dtype (control points are well scaled, so float32 is
    safe); a projection's change of the tool arm's control points is mapped back in float64.

    Args:
        chain: The relative chain.
        s: Path parameters, shape (N,).
        degree: Polynomial degree of the trajectories.
        to_control: Matrix mapping monomial coefficients to Bernstein control points (d x d):
            ``control = theta @ to_control.T``.
        desired: Desired path, shape (N, m).
        limits: Rows lower, upper, velocity upper, velocity lower, acceleration upper,
            acceleration lower; shape (6, n).
        precision: ``"float64"`` or ``"float32"`` arithmetic in the kernels.
        normals: Path directions (N, 3) of an orientation task, or None.
        tool_axis: Tool axis (3,) in the tool TCP frame that must follow ``normals``.
    """

    def __init__(
        self,
        chain: DualChain,
        s: np.ndarray,
        degree: int,
        to_control: np.ndarray,
        desired: np.ndarray,
        limits: np.ndarray,
        precision: str = "float64",
        normals: np.ndarray | None = None,
        tool_axis: np.ndarray | None = None,
    ) -> None:
        if not AVAILABLE:
            raise ImportError("numba is not installed: use backend='numpy'")
        self.dtype = {"float64": np.float64, "float32": np.float32}[precision]
        self.nb = chain.n_workpiece
        offset = 0.5 * (chain.workpiece.translations[0] + chain.tool.translations[0])
        rb, tb, structure_b = chain_arrays(chain.workpiece, self.dtype, offset)
        ra, ta, structure_a = chain_arrays(chain.tool, self.dtype, offset)
        self.args = (rb, tb, ra, ta)
        self.to_ctrl = np.ascontiguousarray(to_control, dtype=np.float64)
        self.from_ctrl = np.ascontiguousarray(np.linalg.inv(self.to_ctrl))
        # q' and q'' from the differences of the control points (the kernel forms them):
        # q' = n sum_c (P[c+1] - P[c]) b_{c,n-1}, q'' = n (n-1) sum_c (second difference) b_{c,n-2}.
        rows = [
            _bernstein(degree, s, 0),
            degree * _bernstein(degree - 1, s, 0),
            degree * (degree - 1) * _bernstein(degree - 2, s, 0),
        ]
        self.bt = [np.ascontiguousarray(r.T, dtype=self.dtype) for r in rows]
        self._rows0 = rows[0]
        self._desired = np.asarray(desired, dtype=np.float64)
        self._subsets: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.desired_t = np.ascontiguousarray(desired.T, dtype=self.dtype)
        n_points = desired.shape[0]
        if normals is None or tool_axis is None:
            self.normals_t = np.zeros((3, n_points), dtype=self.dtype)
            self.axis = np.zeros(3, dtype=self.dtype)
        else:
            self.normals_t = np.ascontiguousarray(normals.T, dtype=self.dtype)
            self.axis = np.ascontiguousarray(tool_axis, dtype=self.dtype)
        lim = np.array(limits, dtype=np.float64)
        lim[2:] = 1.0 / lim[2:]  # the kernel multiplies by inverse limits
        self.limits = np.ascontiguousarray(lim, dtype=self.dtype)
        self.structure = Structure(
            workpiece=structure_b,
            tool=structure_a,
            m=desired.shape[1],
            axis=None if normals is None or tool_axis is None else vector_pattern(tool_axis),
            n_coeffs=degree + 1,
            dtype=precision,
            symmetric=bool(np.array_equal(lim[3], -lim[2]) and np.array_equal(lim[5], -lim[4])),
        )
        self._compiled: Kernels | None = None
        self._ready = False

    @property
    def _kernel(self) -> Kernels:
        """The structure's kernels (generated at first use)."""
        if self._compiled is None:
            self._compiled = kernel(self.structure)
        return self._compiled

    def subset(self, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(bt0s, fit, desired_s)`` of the projection on every ``stride``-th path point (the last
        point included): Bernstein rows (d, Ns), their least-squares fit (d, Ns), the path (m, Ns)."""
        if stride not in self._subsets:
            idx = projection_points(self._desired.shape[0], stride, self._rows0.shape[1])
            rows = self._rows0[idx]
            self._subsets[stride] = (
                np.ascontiguousarray(rows.T, dtype=self.dtype),
                np.ascontiguousarray(np.linalg.pinv(rows), dtype=self.dtype),
                np.ascontiguousarray(self._desired[idx].T, dtype=self.dtype),
            )
        return self._subsets[stride]

    @staticmethod
    def threads() -> int:
        """Threads the kernels run on (``REDUNDANT_MBD_THREADS``, default: the CPU count)."""
        return THREADS

    def project_evaluate(
        self, theta: np.ndarray, iterations: int, damping: float, stride: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """Project a batch of monomial coefficients (S, n, d) and evaluate the result.

        The projection runs on every ``stride``-th path point (:func:`projection_points`); the
        evaluation always on every point.

        Returns:
            ``(theta_out, values)``: projected coefficients (float64, S x n x d) and ``[V, E,
            position violation, angle error]`` (4, S). Non-finite samples come back unchanged
            with NaN values.
        """
        return self.submit(theta, iterations, damping, stride)()

    def submit(
        self,
        theta: np.ndarray,
        iterations: int,
        damping: float,
        stride: int = 1,
        use_caller: bool = True,
    ) -> Callable[[], tuple[np.ndarray, np.ndarray]]:
        """:meth:`project_evaluate`, started on the kernel threads; the returned function waits
        and returns the result. With ``use_caller`` the calling thread computes the first block
        (and the call returns once it is done); otherwise all blocks go to the threads and the
        caller is free at once."""
        theta = np.asarray(theta, dtype=np.float64)
        if not np.isfinite(theta.sum()):  # cheap test first: a sum of finite values rarely is not
            finite = np.isfinite(theta).all(axis=(1, 2))
            if not finite.all():
                safe = np.where(finite[:, None, None], theta, 0.0)
                wait_safe = self.submit(safe, iterations, damping, stride, use_caller)

                def masked() -> tuple[np.ndarray, np.ndarray]:
                    theta_out, values = wait_safe()
                    theta_out[~finite] = theta[~finite]
                    values[:, ~finite] = np.nan
                    return theta_out, values

                return masked
        theta = np.ascontiguousarray(theta)
        n = theta.shape[0]
        project = iterations > 0 and self.nb < theta.shape[1]  # only the tool arm moves
        theta_out = np.empty_like(theta) if project else theta.copy()
        source = theta_out if project else theta  # what is evaluated
        values = np.empty((4, n))
        b0s, fit, desired_s = self.subset(stride)
        kernels = self._kernel
        project_args = (
            self.to_ctrl,
            self.from_ctrl,
            b0s,
            fit,
            desired_s,
            iterations,
            self.dtype(damping),
            *self.args,
        )
        evaluate_args = (
            self.to_ctrl,
            *self.bt,
            self.desired_t,
            self.normals_t,
            self.axis,
            self.limits,
            *self.args,
            values,
        )
        if not self._ready:
            kernels.compile((theta, theta_out, 0, n, *project_args), (theta, 0, n, *evaluate_args))
            self._ready = True

        def block(first: int, last: int) -> None:
            if project:
                kernels.project(theta, theta_out, first, last, *project_args)
            kernels.evaluate(source, first, last, *evaluate_args)

        # Blocks of at least MIN_BLOCK candidates: a handful (an iterate) is not worth a thread.
        blocks = max(1, min(THREADS, n // MIN_BLOCK))
        bounds = [n * i // blocks for i in range(blocks + 1)]
        pairs = list(itertools.pairwise(bounds))
        if use_caller or blocks == 1:
            jobs = [_pool().submit(block, a, b) for a, b in pairs[1:]]
            block(*pairs[0])
        else:
            jobs = [_pool().submit(block, a, b) for a, b in pairs]

        def wait() -> tuple[np.ndarray, np.ndarray]:
            for job in jobs:
                job.result()
            return theta_out, values

        return wait

    def evaluate(self, theta: np.ndarray) -> np.ndarray:
        """``[V, E, position violation, angle error]`` of a batch ``theta`` (S, n, d) -> (4, S)."""
        return self.project_evaluate(theta, 0, 0.0)[1]


__all__ = [
    "AVAILABLE",
    "FastChain",
    "chain_arrays",
    "kernel",
    "kernel_directory",
    "projection_points",
]
