"""The symbolic emitter of the generated kernels (:mod:`._kernelgen`) and the pieces of a chain's
forward kinematics it writes out.

A value is ``(sign, atom)`` where ``atom`` is ``"0"``, ``"1"`` or the name of a variable of the
generated code, so the emitted code never contains a literal that could change the
floating-point type of an expression (``ONE`` and ``ZERO`` are globals of the kernel's dtype).
Values that are not constant across points (anything depending on ``q``) are bound to fresh
local names; constants of the chain are loaded into local scalars once.
"""

from __future__ import annotations

Value = tuple[int, str]  # (sign, atom): atom "0", "1" or a variable name
ZERO: Value = (1, "0")
ONE: Value = (1, "1")


def horner(prefix: str, z: str, float32: bool) -> str:
    """``(P1 + z (P2 + z (... Pk)))`` with the kernel's coefficient names."""
    k = 3 if float32 else 6
    text = f"{prefix}{k}"
    for j in range(k - 1, 0, -1):
        text = f"({prefix}{j} + {z} * {text})"
    return text


class Emitter:
    """Collects lines of code and binds expressions to fresh names."""

    def __init__(self, float32: bool) -> None:
        self.float32 = float32
        self.lines: list[str] = []
        self.indent = 0
        self.count = 0

    def line(self, text: str) -> None:
        self.lines.append("    " * self.indent + text)

    def bind(self, expr: str, prefix: str = "v") -> Value:
        name = f"{prefix}{self.count}"
        self.count += 1
        self.line(f"{name} = {expr}")
        return (1, name)

    # -- symbolic arithmetic -------------------------------------------------------------
    @staticmethod
    def code(v: Value) -> str:
        sign, atom = v
        text = {"0": "ZERO", "1": "ONE"}.get(atom, atom)
        return text if sign > 0 else f"(-{text})"

    @staticmethod
    def mul(a: Value, b: Value) -> tuple[int, str]:
        """A product term ``(sign, expr)`` (expr ``"0"``, ``"1"``, a name or ``"x * y"``)."""
        if a[1] == "0" or b[1] == "0":
            return ZERO
        sign = a[0] * b[0]
        if a[1] == "1":
            return (sign, b[1])
        if b[1] == "1":
            return (sign, a[1])
        return (sign, f"{a[1]} * {b[1]}")

    def add(self, *terms: tuple[int, str], prefix: str = "v") -> Value:
        """The sum of product terms, bound to a name unless it is a single atom."""
        live = [t for t in terms if t[1] != "0"]
        if not live:
            return ZERO
        if len(live) == 1 and " " not in live[0][1]:
            return live[0]
        live.sort(key=lambda t: -t[0])  # a positive term first where there is one
        parts = []
        for i, (sign, expr) in enumerate(live):
            text = "ONE" if expr == "1" else expr
            if i == 0:
                parts.append(text if sign > 0 else f"-{text}")
            else:
                parts.append(f" + {text}" if sign > 0 else f" - {text}")
        return self.bind("".join(parts), prefix)

    def sincos(self, x: Value) -> tuple[Value, Value]:
        """Emit (sin x, cos x): Cody-Waite reduction by pi/2, the minimax kernels on
        [-pi/4, pi/4] (fdlibm / Cephes, see :mod:`.fast`) and the quadrant chosen by exact
        arithmetic (no branches, so that the loop vectorises)."""
        i = self.count
        self.count += 1
        x_ = self.code(x)
        for text in (
            f"n{i} = np.floor({x_} * INV_PIO2 + HALF)",
            f"r{i} = (({x_} - n{i} * PIO2_1) - n{i} * PIO2_2) - n{i} * PIO2_3",
            f"z{i} = r{i} * r{i}",
            f"sr{i} = r{i} + r{i} * z{i} * {horner('S', f'z{i}', self.float32)}",
            f"cr{i} = ONE - HALF * z{i} + z{i} * z{i} * {horner('C', f'z{i}', self.float32)}",
            f"n{i} = n{i} - FOUR * np.floor(n{i} * QUARTER)",  # quadrant 0..3
            f"h{i} = np.floor(n{i} * HALF)",  # 1 in quadrants 2, 3: sin changes sign
            f"o{i} = n{i} - TWO * h{i}",  # 1 in quadrants 1, 3: sin and cos swap
            f"u{i} = o{i} - h{i}",  # +-1 in quadrants 1, 2: cos changes sign
            f"s{i} = (sr{i} * (ONE - o{i}) + cr{i} * o{i}) * (ONE - TWO * h{i})",
            f"c{i} = (cr{i} * (ONE - o{i}) + sr{i} * o{i}) * (ONE - TWO * u{i} * u{i})",
        ):
            self.line(text)
        return (1, f"s{i}"), (1, f"c{i}")

    def neg(self, v: Value) -> Value:
        return (-v[0], v[1])

    def sub(self, a: Value, b: Value) -> Value:
        return self.add(self.mul(a, ONE), self.mul(self.neg(b), ONE))


def constant(em: Emitter, pattern: int, name: str, source: str) -> Value:
    """A chain constant: 0 or +-1 from its pattern, else loaded once from ``source``."""
    if pattern != 2:
        return ZERO if pattern == 0 else (pattern, "1")
    em.line(f"{name} = {source}")
    return (1, name)


def chain_constants(em: Emitter, label: str, structure: tuple) -> tuple[list, list]:
    """Emit loads of a chain's general constants; return the rotation and translation values."""
    _, rot_pat, trans_pat = structure
    rots = [
        [
            [
                constant(em, r[a][b], f"{label}r{k}_{a}{b}", f"r{label}[{k}, {a}, {b}]")
                for b in range(3)
            ]
            for a in range(3)
        ]
        for k, r in enumerate(rot_pat)
    ]
    trans = [
        [constant(em, t[a], f"{label}t{k}_{a}", f"t{label}[{k}, {a}]") for a in range(3)]
        for k, t in enumerate(trans_pat)
    ]
    return rots, trans


def is_identity(r: list) -> bool:
    return all(r[a][b] == (ONE if a == b else ZERO) for a in range(3) for b in range(3))


def forward(em: Emitter, prismatic, rots, trans, q: list[Value], want_axes: bool):
    """Emit a chain's forward kinematics at one point: (rotation, position, per-joint axes).

    Revolute joints with no fixed rotation between them (prismatic joints between them
    allowed) turn about the same axis: the rotation is ``base Rz(q_i + q_j + ...)``, with
    ``base`` the rotation where that run of joints began. The angles are summed and one sin/cos
    of the sum gives the rotation directly from ``base``; with an identity ``base`` (a planar
    arm) that takes no products at all, where composing the rotations joint by joint would.
    """
    base = [row[:] for row in rots[0]]
    rot = [row[:] for row in base]
    angle: Value | None = None  # the angle turned since base
    pos = trans[0][:]
    axes = []
    for k, is_prismatic in enumerate(prismatic):
        if want_axes:
            axes.append(([rot[a][2] for a in range(3)], pos[:]))
        if is_prismatic:
            pos = [em.add(em.mul(pos[a], ONE), em.mul(rot[a][2], q[k])) for a in range(3)]
        elif q[k] != ZERO:
            angle = q[k] if angle is None else em.add(em.mul(angle, ONE), em.mul(q[k], ONE))
            s, c = em.sincos(angle)
            rot = [
                [
                    em.add(em.mul(base[a][0], c), em.mul(base[a][1], s)),
                    em.add(em.mul(base[a][1], c), em.mul(em.neg(base[a][0]), s)),
                    base[a][2],
                ]
                for a in range(3)
            ]
        t = trans[k + 1]
        pos = [
            em.add(em.mul(pos[a], ONE), *(em.mul(rot[a][b], t[b]) for b in range(3)))
            for a in range(3)
        ]
        f = rots[k + 1]
        if not is_identity(f):
            rot = [
                [em.add(*(em.mul(rot[a][j], f[j][b]) for j in range(3))) for b in range(3)]
                for a in range(3)
            ]
            base, angle = rot, None
    return rot, pos, axes


def joint_values(em: Emitter, joints: range, rows: list[Value], coeffs: str) -> list[Value]:
    """q_j = sum_c coeffs_j_c * rows_c for the given joints."""
    return [
        em.add(*(em.mul((1, f"{coeffs}{j}_{c}"), rows[c]) for c in range(len(rows))))
        for j in joints
    ]


def relative(em: Emitter, rot_b, pos_b, pos_a, m: int) -> list[Value]:
    """R_B^T (p_A - p_B), rows a < m."""
    diff = [em.sub(pos_a[r], pos_b[r]) for r in range(3)]
    return [em.add(*(em.mul(rot_b[r][a], diff[r]) for r in range(3))) for a in range(m)]


def load_rows(em: Emitter, array: str, n: int, prefix: str, index: str = "i") -> list[Value]:
    out = []
    for c in range(n):
        name = f"{prefix}{c}"
        em.line(f"{name} = {array}[{c}, {index}]")
        out.append((1, name))
    return out


def load_coeffs(em: Emitter, joints: range, d: int) -> None:
    for j in joints:
        em.line(
            ", ".join(f"k{j}_{c}" for c in range(d))
            + " = "
            + ", ".join(f"coef[{j}, {c}]" for c in range(d))
        )
