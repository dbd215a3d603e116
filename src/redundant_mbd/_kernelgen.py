"""Source generation of the fused kernel for one chain structure (see :mod:`redundant_mbd.fast`).

A kernel that walks a chain joint by joint over arrays of path points loads and stores its
rotation and position arrays at every joint. For one chain *structure* (joint kinds, which
constant rotation and translation entries are 0 or +-1, the task dimension, whether there is an
orientation task) the whole per-point computation can instead be written out as straight-line
code: basis products, both chains, the error, the limits and, for the projection, the tool
Jacobian and the damped min-norm solve. LLVM keeps that computation in vector registers (one path
point per SIMD lane) and drops every multiplication by a structural 0 or 1 -- a planar chain
skips two thirds of the rotation arithmetic of a spatial one.

The generator works on symbolic values (:mod:`._emitter`), which keep structural zeros and ones
out of the emitted arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._emitter import (
    ONE,
    Emitter,
    Value,
    chain_constants,
    constant,
    forward,
    joint_values,
    load_coeffs,
    load_rows,
    relative,
)

#: Entries of constant rotations and translations this close to 0 or +-1 are taken as exact.
STRUCTURAL_TOLERANCE = 1e-12

#: Scratch buffers of the projection with more rows than this are stored point-major (see
#: :func:`generate`): the workpiece frame ``wp`` (6 rows for a planar arm, 12 for a spatial one)
#: and the joint corrections ``dq`` (one row per tool joint). Row-major was faster on the
#: fan-blade chain (3 + 3 joints), point-major on two 7-DoF arms (docs/benchmarks.md).
POINT_MAJOR_ROWS = {"wp": 8, "dq": 4}


def _pattern(x: float) -> int:
    """0, 1 or -1 for an entry that is that constant (within ``STRUCTURAL_TOLERANCE``), else 2."""
    for value in (0, 1, -1):
        if abs(x - value) <= STRUCTURAL_TOLERANCE:
            return value
    return 2


@dataclass(frozen=True)
class Structure:
    """What the generated code depends on; equal structures share one compiled kernel.

    Attributes:
        workpiece, tool: Per chain: ``(prismatic flags, rotation patterns, translation
            patterns)``; a pattern entry is 0, 1, -1 or 2 (a general value loaded from the
            chain's arrays).
        m: Task dimension (2 or 3).
        axis: Pattern of the tool axis, or None without an orientation task.
        n_coeffs: Coefficients per joint.
        dtype: ``"float32"`` or ``"float64"``.
        symmetric: Every joint's velocity and acceleration limits are symmetric (lower =
            -upper): ``|q'| / limit`` needs one product where two one-sided ones need two.
    """

    workpiece: tuple
    tool: tuple
    m: int
    axis: tuple[int, ...] | None
    n_coeffs: int
    dtype: str
    symmetric: bool = True


def vector_pattern(values: np.ndarray) -> tuple[int, ...]:
    """The pattern of a vector: per entry 0, 1, -1 or 2 (general)."""
    return tuple(_pattern(float(x)) for x in np.asarray(values, dtype=np.float64))


def chain_structure(rotations: np.ndarray, translations: np.ndarray, prismatic: np.ndarray):
    """The pattern tuple of one chain (see :class:`Structure`)."""
    return (
        tuple(bool(p) for p in prismatic),
        tuple(tuple(vector_pattern(row) for row in r) for r in np.asarray(rotations)),
        tuple(vector_pattern(t) for t in np.asarray(translations)),
    )


# fdlibm: pi/2 in three parts for the Cody-Waite reduction, and the sin/cos kernels on [-pi/4, pi/4].
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
_PIO2, _SIN, _COS = (
    (_PIO2_1, _PIO2_2, _PIO2_3),
    (_S1, _S2, _S3, _S4, _S5, _S6),
    (_C1, _C2, _C3, _C4, _C5, _C6),
)


# Cephes sinf/cosf: pi/2 in three parts (exact products with k up to 2^12) and the kernels.
_F = np.float32
_INV_PIO2_F = _F(0.636619772367581343)
_DP1_F, _DP2_F, _DP3_F = _F(1.5703125), _F(4.837512969970703125e-4), _F(7.54978995489188216e-8)
_SF1, _SF2, _SF3 = _F(-1.6666654611e-1), _F(8.3321608736e-3), _F(-1.9515295891e-4)
_CF1, _CF2, _CF3 = _F(4.166664568298827e-2), _F(-1.388731625493765e-3), _F(2.443315711809948e-5)
_FLOAT32_PIO2, _FLOAT32_SIN, _FLOAT32_COS = (
    (_DP1_F, _DP2_F, _DP3_F),
    (_SF1, _SF2, _SF3),
    (_CF1, _CF2, _CF3),
)


def _constants(float32: bool) -> list[tuple[str, float]]:
    """Named constants of the generated code: 0, 1, ... and the sin/cos kernels' coefficients."""
    out = [("ZERO", 0.0), ("ONE", 1.0), ("TWO", 2.0), ("FOUR", 4.0), ("HALF", 0.5)]
    out.append(("QUARTER", 0.25))
    if float32:
        out += [("INV_PIO2", float(_INV_PIO2_F))]
        out += [(f"PIO2_{j}", float(_FLOAT32_PIO2[j - 1])) for j in (1, 2, 3)]
        out += [(f"S{j}", float(_FLOAT32_SIN[j - 1])) for j in (1, 2, 3)]
        out += [(f"C{j}", float(_FLOAT32_COS[j - 1])) for j in (1, 2, 3)]
    else:
        out += [("INV_PIO2", _INV_PIO2)]
        out += [(f"PIO2_{j}", _PIO2[j - 1]) for j in (1, 2, 3)]
        out += [(f"S{j}", _SIN[j - 1]) for j in range(1, 7)]
        out += [(f"C{j}", _COS[j - 1]) for j in range(1, 7)]
    return out


def generate(structure: Structure) -> str:
    """Python source of the kernel module of one structure (see :mod:`.fast`).

    The module defines two functions, both working on candidates ``first`` to ``last - 1`` of
    ``theta`` (monomial coefficients, float64, (S, n, d)) without the GIL (threads take disjoint
    ranges); they are compiled separately, so that two processes can compile them at once
    (:func:`redundant_mbd.fast.kernel`). Per candidate, both change the coefficients to Bernstein
    control points in float64 (``to_ctrl`` (d, d): ``ctrl = to_ctrl @ theta_j``) and compute in the
    kernel's dtype from there (control points are well scaled, so float32 is safe).

    ``project_block(theta, theta_out, first, last, to_ctrl, from_ctrl, bt0s, fit, desired_s,
    iterations, damping, rB, tB, rA, tA)`` runs ``iterations`` Gauss-Newton steps on the tool arm
    at the projection points and writes the result to ``theta_out``: the workpiece arm's rows
    unchanged, the tool arm's plus the change of its control points mapped back in float64
    (``from_ctrl`` = ``to_ctrl^-1``). ``bt0s``, ``fit``, ``desired_s`` are the Bernstein rows,
    their least-squares fit and the path at the projection points, (d, Ns), (d, Ns), (m, Ns);
    ``damping`` that of the min-norm solve; ``rB, tB, rA, tA`` the chains' constant rotations and
    translations (:func:`~redundant_mbd.fast.chain_arrays`).

    ``evaluate_block(theta, first, last, to_ctrl, bt0, bt1, bt2, desired_t, normals_t, axis, lim,
    rB, tB, rA, tA, out)`` evaluates at every path point: ``bt0, bt1, bt2`` the Bernstein rows of
    degrees n, n - 1 and n - 2 (scaled for the derivatives, see :class:`~.fast.FastChain`),
    ``desired_t`` (m, N), ``normals_t`` (3, N), ``axis`` (3,), ``lim`` rows lower, upper and the
    inverse velocity and acceleration limits (6, n); ``out`` (4, S) receives V, E, the
    position-limit violation and the largest tool-axis angle (0 without orientation task).
    """
    float32 = structure.dtype == "float32"
    header = [
        '"""Generated by redundant_mbd._kernelgen; do not edit."""',
        "import numpy as np",
        "from numba import njit",
        *(f"{name} = np.{structure.dtype}({value!r})" for name, value in _constants(float32)),
        'FASTMATH = {"contract"}',
        f"# {structure!r}",
        _HELPERS,
    ]
    lines = header + _project_source(structure, float32) + [""] + _evaluate_source(structure)
    return "\n".join(lines) + "\n"


# Helpers of the generated code, part of every kernel module: a module needs nothing but numpy
# and numba, so that a helper process compiling it starts quickly.
_HELPERS = '''

@njit(cache=True, nogil=True)
def _max_inplace(x):
    """Largest element of x (x is overwritten): a halving tree of elementwise maxima, which
    vectorises where a running maximum does not."""
    n = x.shape[0]
    while n > 1:
        h = (n + 1) // 2
        for i in range(n - h):
            a = x[i]
            b = x[i + h]
            x[i] = a if a > b else b
        n = h
    return x[0]


@njit(cache=True, nogil=True, fastmath={"nsz", "contract", "reassoc", "nnan", "ninf"})
def _dot(a, b):
    """sum_i a[i] b[i] (reassociated, so that it vectorises)."""
    acc = a[0] * b[0]
    for i in range(1, a.shape[0]):
        acc += a[i] * b[i]
    return acc

'''


def _header(name: str, args: str) -> list[str]:
    return [
        '@njit(cache=True, nogil=True, fastmath=FASTMATH, error_model="numpy")',
        f"def {name}({args}):",
    ]


def _project_source(structure: Structure, float32: bool) -> list[str]:
    """``project_block``: Gauss-Newton on the tool arm at the projection points."""
    prism_b, prism_a = structure.workpiece[0], structure.tool[0]
    nb, na = len(prism_b), len(prism_a)
    n = nb + na
    d, m = structure.n_coeffs, structure.m
    em = Emitter(float32)
    em.lines = _header(
        "project_block",
        "theta, theta_out, first, last, to_ctrl, from_ctrl, bt0s, fit, desired_s, iterations, "
        "damping, rB, tB, rA, tA",
    )
    em.indent = 1
    if na == 0:  # no tool joints: nothing to project
        em.line("return")
        return em.lines
    em.line("if iterations <= 0:")
    em.line("    return")
    em.line("n_sub = desired_s.shape[1]")
    em.line("dt = tB.dtype")
    em.line("fit = fit.copy()  # thread-local: views of shared arrays contend on refcounts")
    em.line(f"coef = np.empty(({n}, {d}), dt)")
    em.line(f"start = np.empty(({na}, {d}), dt)")
    rots_b, trans_b = chain_constants(em, "B", structure.workpiece)
    rots_a, trans_a = chain_constants(em, "A", structure.tool)

    frame_b, stored = _varying_frame(float32, prism_b, rots_b, trans_b)
    # Scratch with many rows is point-major: a loop storing to many separate rows is not
    # vectorised (LLVM's runtime alias checks between them and the rows it reads exceed its
    # budget), one interleaved stream is. Few rows stay row-major, which is faster when it
    # vectorises (POINT_MAJOR_ROWS). dq is then transposed once for the refit.
    n_wp = max(1, len(stored))
    wp_pm = n_wp > POINT_MAJOR_ROWS["wp"]
    dq_pm = na > POINT_MAJOR_ROWS["dq"]
    wp_at = (lambda r: f"wp[i, {r}]") if wp_pm else (lambda r: f"wp[{r}, i]")
    dq_at = (lambda r: f"dq[i, {r}]") if dq_pm else (lambda r: f"dq[{r}, i]")
    em.line(
        f"wp = np.empty((n_sub, {n_wp}), dt)" if wp_pm else f"wp = np.empty(({n_wp}, n_sub), dt)"
    )
    em.line(f"dq = np.empty((n_sub, {na}), dt)" if dq_pm else f"dq = np.empty(({na}, n_sub), dt)")
    if dq_pm:
        em.line(f"dqt = np.empty(({na}, n_sub), dt)")
    em.line("for s in range(first, last):")
    em.indent = 2
    _to_control(em, n, d)
    em.line(f"for j in range({na}):")
    em.line(f"    for c in range({d}):")
    em.line(f"        start[j, c] = coef[{nb} + j, c]")
    load_coeffs(em, range(nb), d)
    em.line("for i in range(n_sub):")
    em.indent = 3
    rows = load_rows(em, "bt0s", d, "b")
    q_b = joint_values(em, range(nb), rows, "k")
    rot_b, pos_b, _ = forward(em, prism_b, rots_b, trans_b, q_b, False)
    flat = [rot_b[a][b] for a in range(3) for b in range(3)] + pos_b
    for r, k in enumerate(stored):
        em.line(f"{wp_at(r)} = {em.code(flat[k])}")
    em.indent = 2
    em.line("for _ in range(iterations):")
    em.indent = 3
    load_coeffs(em, range(nb, n), d)
    em.line("for i in range(n_sub):")
    em.indent = 4
    rows = load_rows(em, "bt0s", d, "b")
    q_a = joint_values(em, range(nb, n), rows, "k")
    flat_b = list(frame_b)
    for r, k in enumerate(stored):
        flat_b[k] = (1, f"w{r}")
        em.line(f"w{r} = {wp_at(r)}")
    rot_b = [flat_b[3 * a : 3 * a + 3] for a in range(3)]
    pos_b = flat_b[9:]
    _, pos_a, axes = forward(em, prism_a, rots_a, trans_a, q_a, True)
    rel = relative(em, rot_b, pos_b, pos_a, m)
    desired = load_rows(em, "desired_s", m, "ds")
    err = [em.sub(desired[a], rel[a]) for a in range(m)]
    jac = _tool_jacobian(em, prism_a, axes, pos_a, rot_b, m)
    x = _damped_solve(em, jac, err, m)
    for k in range(na):
        dq = em.add(*(em.mul(jac[k][a], x[a]) for a in range(m)))
        em.line(f"{dq_at(k)} = {em.code(dq)}")
    em.indent = 3
    em.line(f"for k in range({na}):")
    if dq_pm:
        em.line("    for i in range(n_sub):")
        em.line("        dqt[k, i] = dq[i, k]")
    em.line(f"    for c in range({d}):")
    em.line(f"        coef[{nb} + k, c] += _dot(fit[c], {'dqt' if dq_pm else 'dq'}[k])")
    em.indent = 2
    _write_projected(em, nb, na, d)
    return em.lines


def _varying_frame(
    float32: bool, prism_b: tuple[bool, ...], rots_b: list, trans_b: list
) -> tuple[list, list[int]]:
    """The workpiece frame's entries (3 x 3 rotation row by row, then the position) as
    symbolic values of the joint variables ``q0..``, and which of them vary from point to point
    (the projection stores those once per sample; constants stay constants)."""
    probe = Emitter(float32)
    probe_q = [(1, f"q{j}") for j in range(len(prism_b))]
    rot_probe, pos_probe, _ = forward(probe, prism_b, rots_b, trans_b, probe_q, False)
    frame_b = [rot_probe[a][b] for a in range(3) for b in range(3)] + pos_probe
    stored = [  # everything but the constants 0, +-1 and the chain's loaded constants
        k for k, v in enumerate(frame_b) if v[1] not in ("0", "1") and not v[1].startswith("B")
    ]
    return frame_b, stored


def _tool_jacobian(
    em: Emitter, prism_a: tuple[bool, ...], axes: list, pos_a: list, rot_b: list, m: int
) -> list[list]:
    """``jac[k][a]``: the tool TCP's velocity along task axis ``a`` of the workpiece frame per
    unit rate of tool joint ``k`` (its axis for a prismatic joint, ``z x (p - o)`` for a
    revolute one), rotated into the workpiece frame."""
    jac = []
    for k, (z, o) in enumerate(axes):
        if prism_a[k]:
            w = z
        else:
            r_ = [em.sub(pos_a[c], o[c]) for c in range(3)]
            w = [
                em.add(em.mul(z[1], r_[2]), em.mul(em.neg(z[2]), r_[1])),
                em.add(em.mul(z[2], r_[0]), em.mul(em.neg(z[0]), r_[2])),
                em.add(em.mul(z[0], r_[1]), em.mul(em.neg(z[1]), r_[0])),
            ]
        jac.append([em.add(*(em.mul(rot_b[c][a], w[c]) for c in range(3))) for a in range(m)])
    return jac


def _write_projected(em: Emitter, nb: int, na: int, d: int) -> None:
    """``theta_out[s]``: ``theta[s]`` with the tool arm's change of control points mapped back
    to the problem's coefficients in float64. Loops, not slice assignments: numba takes seconds
    to compile array slice assignment."""
    em.line(f"for j in range({nb + na}):")
    em.line(f"    for c in range({d}):")
    em.line("        theta_out[s, j, c] = theta[s, j, c]")
    em.line(f"for j in range({na}):")
    em.line(f"    for c in range({d}):")
    em.line("        acc = 0.0")
    em.line(f"        for k in range({d}):")
    em.line(
        f"            acc += (np.float64(coef[{nb} + j, k]) - np.float64(start[j, k])) "
        "* from_ctrl[c, k]"
    )
    em.line(f"        theta_out[s, {nb} + j, c] += acc")


def _to_control(em: Emitter, n: int, d: int) -> None:
    """Emit ``coef`` (n, d) = the control points of candidate ``s``, summed in float64."""
    em.line(f"for j in range({n}):")
    em.line(f"    for c in range({d}):")
    em.line("        acc = 0.0")
    em.line(f"        for k in range({d}):")
    em.line("            acc += theta[s, j, k] * to_ctrl[c, k]")
    em.line("        coef[j, c] = acc")


def _damped_solve(em: Emitter, jac: list, err: list, m: int) -> list[Value]:
    """``x = (J J^T + damping I)^-1 e`` for task dimension m (2 or 3), by cofactors."""
    na = len(jac)
    g: dict[tuple[int, int], Value] = {}
    for a in range(m):
        for b in range(a, m):
            terms = [em.mul(jac[k][a], jac[k][b]) for k in range(na)]
            if a == b:
                terms.append(em.mul((1, "damping"), ONE))
            g[a, b] = g[b, a] = em.add(*terms)
    if m == 2:
        det = em.add(em.mul(g[0, 0], g[1, 1]), em.mul(em.neg(g[0, 1]), g[0, 1]))
        cof = {(0, 0): g[1, 1], (1, 1): g[0, 0], (0, 1): em.neg(g[0, 1])}
    else:

        def minor(a, b, c, e):
            return em.add(em.mul(g[a], g[b]), em.mul(em.neg(g[c]), g[e]))

        cof = {
            (0, 0): minor((1, 1), (2, 2), (1, 2), (1, 2)),
            (0, 1): minor((0, 2), (1, 2), (0, 1), (2, 2)),
            (0, 2): minor((0, 1), (1, 2), (0, 2), (1, 1)),
            (1, 1): minor((0, 0), (2, 2), (0, 2), (0, 2)),
            (1, 2): minor((0, 1), (0, 2), (0, 0), (1, 2)),
            (2, 2): minor((0, 0), (1, 1), (0, 1), (0, 1)),
        }
        det = em.add(*(em.mul(g[0, c], cof[0, c]) for c in range(3)))
    for a in range(m):
        for b in range(a):
            cof[a, b] = cof[b, a]
    inv = em.bind(f"ONE / {em.code(det)}")
    return [
        em.add(em.mul(em.add(*(em.mul(cof[a, b], err[b]) for b in range(m))), inv))
        for a in range(m)
    ]


def _evaluate_source(structure: Structure) -> list[str]:
    """``evaluate_block``: V, E, the limits and the orientation at every path point."""
    prism_b, prism_a = structure.workpiece[0], structure.tool[0]
    nb = len(prism_b)
    n = nb + len(prism_a)
    d, m = structure.n_coeffs, structure.m
    em = Emitter(structure.dtype == "float32")
    em.lines = _header(
        "evaluate_block",
        "theta, first, last, to_ctrl, bt0, bt1, bt2, desired_t, normals_t, axis, lim, rB, tB, "
        "rA, tA, out",
    )
    em.indent = 1
    em.line("n_points = desired_t.shape[1]")
    em.line("dt = tB.dtype")
    em.line(f"coef = np.empty(({n}, {d}), dt)")
    em.line("buf = np.empty((4, n_points), dt)")
    rots_b, trans_b = chain_constants(em, "B", structure.workpiece)
    rots_a, trans_a = chain_constants(em, "A", structure.tool)
    axis_v = [constant(em, p, f"ax{a}", f"axis[{a}]") for a, p in enumerate(structure.axis or ())]
    for j in range(n):
        em.line(
            f"lo{j}, hi{j}, iu{j}, il{j}, au{j}, al{j} = "
            + ", ".join(f"lim[{r}, {j}]" for r in range(6))
        )
    em.line("for s in range(first, last):")
    em.indent = 2
    _to_control(em, n, d)
    load_coeffs(em, range(n), d)
    # q' and q'' from the first and second differences of the control points, on the Bernstein
    # bases of one and two degrees less: 9 and 8 products per joint instead of 10 and 10.
    for j in range(n):
        for c in range(d - 1):
            em.line(f"e{j}_{c} = k{j}_{c + 1} - k{j}_{c}")
        for c in range(d - 2):
            em.line(f"g{j}_{c} = e{j}_{c + 1} - e{j}_{c}")
    em.line("for i in range(n_points):")
    em.indent = 3
    rows0 = load_rows(em, "bt0", d, "b")
    rows1 = load_rows(em, "bt1", d - 1, "e")
    rows2 = load_rows(em, "bt2", max(0, d - 2), "f")
    q = joint_values(em, range(n), rows0, "k")
    qd = joint_values(em, range(n), rows1, "e")
    qdd = joint_values(em, range(n), rows2, "g")
    em.line("vm = ZERO")
    em.line("pm = ZERO")
    for j in range(n):
        qj, vj, aj = em.code(q[j]), em.code(qd[j]), em.code(qdd[j])
        em.line(f"a = lo{j} - {qj}")
        em.line(f"b = {qj} - hi{j}")
        em.line("a = a if a > b else b")
        em.line("pm = a if a > pm else pm")
        if structure.symmetric:  # |q'| / limit, squared, and |q''| / limit
            em.line(f"a = {vj} * iu{j}")
            em.line("a = a * a")
            em.line("vm = a if a > vm else vm")
            em.line(f"a = abs({aj}) * au{j}")
            em.line("vm = a if a > vm else vm")
            continue
        em.line(f"a = {vj} * iu{j}")
        em.line(f"b = {vj} * il{j}")
        em.line("a = a if a > b else b")
        em.line("a = a * a")
        em.line("vm = a if a > vm else vm")
        em.line(f"a = {aj} * au{j}")
        em.line(f"b = {aj} * al{j}")
        em.line("a = a if a > b else b")
        em.line("vm = a if a > vm else vm")
    em.line("buf[0, i] = vm")
    em.line("buf[1, i] = pm")
    rot_b, pos_b, _ = forward(em, prism_b, rots_b, trans_b, q[:nb], False)
    rot_a, pos_a, _ = forward(em, prism_a, rots_a, trans_a, q[nb:], False)
    rel = relative(em, rot_b, pos_b, pos_a, m)
    desired = load_rows(em, "desired_t", m, "dt")
    err = [em.sub(desired[a], rel[a]) for a in range(m)]
    dd = em.add(*(em.mul(err[a], err[a]) for a in range(m)))
    em.line(f"buf[2, i] = {em.code(dd)}")
    if structure.axis is not None:
        w = [em.add(*(em.mul(rot_a[a][b], axis_v[b]) for b in range(3))) for a in range(3)]
        u = [em.add(*(em.mul(rot_b[r][a], w[r]) for r in range(3))) for a in range(3)]
        normal = load_rows(em, "normals_t", 3, "nt")
        cos = em.add(*(em.mul(u[a], normal[a]) for a in range(3)))
        em.line(f"buf[3, i] = -{em.code(cos)}")
    em.indent = 2
    em.line("out[0, s] = _max_inplace(buf[0])")
    em.line("out[2, s] = _max_inplace(buf[1])")
    em.line("out[1, s] = np.sqrt(_max_inplace(buf[2]))")
    if structure.axis is not None:
        em.line("worst = -_max_inplace(buf[3])")
        em.line("out[3, s] = np.arccos(min(1.0, max(-1.0, worst)))")
    else:
        em.line("out[3, s] = 0.0")
    return em.lines
