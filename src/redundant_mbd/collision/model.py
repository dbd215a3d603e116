"""The collision model of a cell (:class:`CollisionModel`): coal's exact distances of every
checked pair, screened by the covering spheres' compiled bounds, the linearised contacts the
solvers use, and the smallest distance per pair (:func:`pair_minimum`)."""

from __future__ import annotations

import logging
import threading
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import InputError
from .settings import Body, Clearance, CollisionSettings
from .spheres import convex, covering_spheres

logger = logging.getLogger(__name__)

#: Pairs whose bounding spheres are this far apart (m) are ordered by that gap in
#: :meth:`CollisionModel.profile` (their covering spheres are not compared).
PROFILE_REFINE = 0.25
#: coal's GJK tolerance (its default): a computed distance is within this of the truth (times
#: the distance where it is over 1 m). A bound from another configuration's computed distance
#: gives up twice this, so it stays below the computed distance it bounds.
GJK_TOLERANCE = 1e-6


class CollisionModel:
    """Bodies, checked pairs and distances of a dual-arm cell.

    Args:
        dual_arm: The two arms (:class:`~redundant_mbd.dual_arm.DualArm`).
        settings: The ``[collision]`` settings.
        source: Where the settings come from (a scene file), for messages.

    Raises:
        InputError: A URDF without geometry, an unknown body name in ``allowed``.
    """

    def __init__(self, dual_arm: Any, settings: CollisionSettings, source: str = "") -> None:
        self.dual_arm = dual_arm
        self.settings = settings
        self.clearance = float(settings.clearance)
        self.source = source
        self.bodies: list[Body] = []
        self._arm_links: dict[str, list[tuple[str, int, int]]] = {}
        for owner in ("tool", "workpiece"):
            self._add_arm(owner, getattr(dual_arm, owner))
        work = dual_arm.workpiece
        tcp_joint = int(work.model.frames[work.tcp_frame_id].parentJoint)
        tcp_in_joint = work.model.frames[work.tcp_frame_id].placement
        for shape in settings.part:  # a decomposed mesh: one body per piece, one name
            placement = tcp_in_joint * shape.placement
            for geom in map(convex, shape.convex_pieces()):
                self.bodies.append(
                    Body("part", "part", tcp_joint, placement, geom, covering_spheres(geom))
                )
        for name, shape in settings.obstacles:
            for geom in map(convex, shape.convex_pieces()):
                self.bodies.append(
                    Body(
                        f"obstacle/{name}",
                        "world",
                        0,
                        shape.placement,
                        geom,
                        covering_spheres(geom),
                    )
                )
        self.pairs, self.allowed, self.static_pairs = self._pairs()
        self._sphere_tables()
        self._owner_joint = {
            "tool": (dual_arm.tool_slice, dual_arm.tool),
            "workpiece": (dual_arm.workpiece_slice, dual_arm.workpiece),
            "part": (dual_arm.workpiece_slice, dual_arm.workpiece),
        }
        self._datas = threading.local()
        self._chains: dict[str, tuple[Any, list[tuple[np.ndarray, np.ndarray]]]] | None = None
        self._tables: tuple | None = None
        #: :func:`.reach.pair_reach` (transposed, inf as 0) and its pairs without a bound,
        #: built on first use.
        self._reach: tuple[np.ndarray, np.ndarray] | None = None

    # --- building ---------------------------------------------------------------------------

    def _add_arm(self, owner: str, arm: Any) -> None:
        kind = self.settings.geometry
        if arm.urdf_path is None:
            raise InputError(f"{self.source}: the {owner} arm has no URDF to read geometry from")
        geometry_type = (
            pin.GeometryType.COLLISION if kind == "collision" else pin.GeometryType.VISUAL
        )
        try:
            model = pin.buildGeomFromUrdf(
                arm.model, str(arm.urdf_path), geometry_type, None, list(arm.package_dirs)
            )
        except Exception as exc:  # missing meshes, unknown package:// paths
            raise InputError(f"{arm.urdf_path}: cannot load the {kind} geometry: {exc}") from None
        if kind == "collision" and not len(model.geometryObjects):
            logger.warning(
                "%s: no <collision> elements; the %s arm's <visual> geometry is checked instead",
                arm.urdf_path,
                owner,
            )
            model = pin.buildGeomFromUrdf(
                arm.model, str(arm.urdf_path), pin.GeometryType.VISUAL, None, list(arm.package_dirs)
            )
        links = []
        for obj in model.geometryObjects:
            link = arm.model.frames[obj.parentFrame].name
            geom = convex(obj.geometry)
            self.bodies.append(
                Body(
                    f"{owner}/{link}",
                    owner,
                    int(obj.parentJoint),
                    pin.SE3(obj.placement),
                    geom,
                    covering_spheres(geom),
                )
            )
            links.append((link, int(obj.parentJoint), len(self.bodies) - 1))
        self._arm_links[owner] = links

    def body_names(self) -> list[str]:
        """Every body name, once each (a link with several geometries is one body)."""
        return list(dict.fromkeys(b.name for b in self.bodies))

    def _pairs(self) -> tuple[np.ndarray, list[tuple[str, str, str]], list[tuple[int, int]]]:
        """(checked pairs (P, 2) of body indices, allowed name pairs with the reason, static
        pairs (never changing: reported, not constraints))."""
        names = set(self.body_names())
        allowed: dict[frozenset[str], str] = {}
        for pair in self.settings.allowed:
            for name in pair:
                if name not in names:
                    raise InputError(
                        f"{self.source}: collision.allowed: unknown body {name!r}; bodies: "
                        f"{sorted(names)}"
                    )
            allowed[frozenset(pair)] = "allowed in the scene"
        dual = self.dual_arm
        tool_tcp = int(dual.tool.model.frames[dual.tool.tcp_frame_id].parentJoint)
        work_tcp = int(dual.workpiece.model.frames[dual.workpiece.tcp_frame_id].parentJoint)
        for body in self.bodies:
            if body.owner == "tool" and body.joint == tool_tcp and self.settings.part:
                allowed.setdefault(frozenset((body.name, "part")), "the tool works on the part")
            if body.owner == "workpiece" and body.joint == work_tcp and self.settings.part:
                allowed.setdefault(frozenset((body.name, "part")), "it holds the part")
        checked, static = [], []
        for i, first in enumerate(self.bodies):
            for j in range(i + 1, len(self.bodies)):
                a, b = first, self.bodies[j]
                if a.name == b.name or not self._considered(a, b):
                    continue
                if frozenset((a.name, b.name)) in allowed:
                    continue
                if a.static and b.static:
                    static.append((i, j))
                    continue
                checked.append((i, j))
        listed = [(min(k), max(k), why) for k, why in allowed.items()]
        return np.array(checked, dtype=int).reshape(-1, 2), sorted(listed), static

    def _considered(self, a: Body, b: Body) -> bool:
        """Whether the pair is checked by default (before ``allowed``)."""
        if a.owner == b.owner:
            if a.owner in ("part", "world"):
                return False
            if not self.settings.self_collision:
                return False
            return not self._adjacent(a, b)
        return True  # arm-arm, arm-part, arm-obstacle, part-obstacle

    def _adjacent(self, a: Body, b: Body) -> bool:
        """Links of one arm on the same joint or on joints that one joint connects."""
        arm = getattr(self.dual_arm, a.owner)
        parents = arm.model.parents
        return a.joint == b.joint or parents[a.joint] == b.joint or parents[b.joint] == a.joint

    # --- placements ---------------------------------------------------------------------------

    def _data(self, owner: str) -> Any:
        """This thread's Pinocchio data of an arm (the SCP pool solves starts in threads)."""
        datas = self._datas.__dict__
        if owner not in datas:
            datas[owner] = getattr(self.dual_arm, owner).model.createData()
        return datas[owner]

    def joint_placements(self, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World rotations (M, J, 3, 3) and positions (M, J, 3) of every joint of both arms at
        configurations ``q`` (M, n_joints) of the dual arm (joint 0: the base): each arm's
        :class:`~redundant_mbd.kinematics.SerialChain`, vectorised over the configurations, and
        the constant placement of Pinocchio's joint frame in the chain's (read off at q = 0)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        m = len(q)
        out = {}
        for owner, (chain, offsets) in self._joint_chains().items():
            sl = self._owner_joint[owner][0]
            n = chain.n_joints
            rot = np.empty((m, n + 1, 3, 3))
            pos = np.empty((m, n + 1, 3))
            rot[:, 0], pos[:, 0] = offsets[0]
            r = np.broadcast_to(chain.rotations[0], (m, 3, 3)).copy()
            p = np.broadcast_to(chain.translations[0], (m, 3)).copy()
            for k in range(n):
                x = q[:, sl.start + k]
                if chain.prismatic[k]:
                    p += r[:, :, 2] * x[:, None]
                else:
                    c, sn = np.cos(x)[:, None], np.sin(x)[:, None]
                    r0 = r[:, :, 0].copy()
                    r[:, :, 0] = r0 * c + r[:, :, 1] * sn
                    r[:, :, 1] = r[:, :, 1] * c - r0 * sn
                xr, xp = offsets[k + 1]
                rot[:, k + 1] = r @ xr
                pos[:, k + 1] = r @ xp + p
                p = p + r @ chain.translations[k + 1]
                r = r @ chain.rotations[k + 1]
            out[owner] = (rot, pos)
        return out

    def _joint_chains(self) -> dict[str, tuple[Any, list[tuple[np.ndarray, np.ndarray]]]]:
        """Per arm its chain and, per Pinocchio joint (0: the base), the constant placement of
        the joint frame in chain frame ``k - 1`` (joint 0: in the world)."""
        if self._chains is None:
            from ..kinematics import SerialChain

            zero = self._pinocchio_joint_placements(np.zeros(self.dual_arm.n_joints))
            self._chains = {}
            for owner in ("tool", "workpiece"):
                chain = SerialChain.from_arm(self._owner_joint[owner][1])
                jr, jp = zero[owner]
                offsets = [(jr[0], jp[0])]
                rot, pos = np.eye(3), np.zeros(3)
                for k in range(chain.n_joints):  # chain frame k at q = 0 is F_0 ... F_k
                    pos = pos + rot @ chain.translations[k]
                    rot = rot @ chain.rotations[k]
                    offsets.append((rot.T @ jr[k + 1], rot.T @ (jp[k + 1] - pos)))
                self._chains[owner] = (chain, offsets)
        return self._chains

    def _pinocchio_joint_placements(
        self, q: np.ndarray
    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """:meth:`joint_placements` of one configuration by Pinocchio's forward kinematics:
        (J, 3, 3) and (J, 3) per arm."""
        out = {}
        for owner in ("tool", "workpiece"):
            sl, arm = self._owner_joint[owner]
            data = self._data(owner)
            pin.forwardKinematics(arm.model, data, q[sl])
            rot = np.array([m.rotation for m in data.oMi])
            pos = np.array([m.translation for m in data.oMi])
            base_r, base_p = arm.base.rotation, arm.base.translation
            out[owner] = (base_r @ rot, pos @ base_r.T + base_p)
        return out

    def body_placements(
        self, joints: dict[str, tuple[np.ndarray, np.ndarray]]
    ) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (M, B, 3, 3) and positions (M, B, 3) of every body, from
        :meth:`joint_placements`."""
        m = len(next(iter(joints.values()))[0])
        rot = np.empty((m, len(self.bodies), 3, 3))
        pos = np.empty((m, len(self.bodies), 3))
        for b, body in enumerate(self.bodies):
            lr, lp = body.local.rotation, body.local.translation
            if body.owner == "world":
                rot[:, b], pos[:, b] = lr, lp
                continue
            owner = str(body.arm)
            jr, jp = joints[owner][0][:, body.joint], joints[owner][1][:, body.joint]
            rot[:, b] = jr @ lr
            pos[:, b] = np.einsum("mij,j->mi", jr, lp) + jp
        return rot, pos

    # --- distances ----------------------------------------------------------------------------

    def _sphere_tables(self) -> None:
        """Index tables of the covering spheres: every sphere's body, every pair's sphere
        pairs (sorted by pair, with the start of each pair's run)."""
        owner: list[int] = []
        centres, radii, first = [], [], []
        for b, body in enumerate(self.bodies):
            first.append(len(owner))
            owner += [b] * len(body.spheres)
            centres.append(body.spheres[:, :3])
            radii.append(body.spheres[:, 3])
        self._sphere_body = np.array(owner, dtype=int)
        self._sphere_centres = np.concatenate(centres) if centres else np.zeros((0, 3))
        self._sphere_radii = np.concatenate(radii) if radii else np.zeros(0)
        sa: list[int] = []
        sb: list[int] = []
        starts = []
        for i, j in self.pairs:
            starts.append(len(sa))
            ka, kb = len(self.bodies[i].spheres), len(self.bodies[j].spheres)
            sa += [first[i] + u for u in range(ka) for _ in range(kb)]
            sb += [first[j] + v for _ in range(ka) for v in range(kb)]
        self._pair_spheres = (np.array(sa, dtype=int), np.array(sb, dtype=int))
        self._pair_starts = np.array(starts, dtype=int)

    def lower_bounds(self, rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Covering-sphere lower bounds of every checked pair's distance, (M, P), m: the
        smallest gap between a sphere of one body and a sphere of the other."""
        body = self._sphere_body
        world = np.einsum("mbij,bj->mbi", rot[:, body], self._sphere_centres) + pos[:, body]
        a, b = self._pair_spheres
        gap = np.linalg.norm(world[:, a] - world[:, b], axis=-1)
        gap -= self._sphere_radii[a] + self._sphere_radii[b]
        return np.minimum.reduceat(gap, self._pair_starts, axis=1)

    def _kernel_tables(self) -> tuple:
        """The arrays of the compiled bounds (:mod:`redundant_mbd._sphere_kernel`, built once):
        both arms' :class:`~redundant_mbd.kinematics.SerialChain` arrays, the centres of every
        covering sphere and then of every body's bounding sphere in the frame of the chain joint
        they move with (or in the world), their radii, and the checked pairs' sphere runs."""
        if self._tables is None:
            run_a, run_b = self._pair_spheres
            self._tables = (
                *self._chain_tables(),
                np.ascontiguousarray(self.pairs[:, 0], dtype=np.int64),
                np.ascontiguousarray(self.pairs[:, 1], dtype=np.int64),
                np.append(self._pair_starts, len(run_a)).astype(np.int64),
                run_a.astype(np.int64),
                run_b.astype(np.int64),
            )
        return self._tables

    def _chain_tables(self) -> tuple:
        """The chains' and spheres' part of :meth:`_kernel_tables`."""
        f_rot: list[np.ndarray] = []
        f_pos: list[np.ndarray] = []
        prismatic: list[bool] = []
        f_start: list[int] = []
        j_start: list[int] = []
        j_count: list[int] = []
        q_start: list[int] = []
        frame_of: dict[tuple[str, int], tuple[int, np.ndarray, np.ndarray]] = {}
        for owner, (chain, offsets) in self._joint_chains().items():
            f_start.append(len(f_rot))
            j_start.append(len(prismatic))
            j_count.append(chain.n_joints)
            q_start.append(self._owner_joint[owner][0].start)
            f_rot += list(chain.rotations)
            f_pos += list(chain.translations)
            prismatic += list(chain.prismatic)
            # Pinocchio's joint k + 1 is a constant placement in chain frame k (the base: in
            # the world)
            for k in range(chain.n_joints):
                frame_of[(owner, k + 1)] = (j_start[-1] + k, *offsets[k + 1])
            frame_of[(owner, 0)] = (-1, *offsets[0])
        frame_of[("world", 0)] = (-1, np.eye(3), np.zeros(3))
        s_frame, s_centre, s_radius = [], [], []
        b_frame, b_centre, b_radius = [], [], []
        for body in self.bodies:
            owner = body.arm or "world"
            frame, xr, xp = frame_of[(owner, body.joint)]
            lr, lp = xr @ body.local.rotation, xr @ body.local.translation + xp
            centres = body.spheres[:, :3] @ lr.T + lp
            radii = body.spheres[:, 3]
            s_frame += [frame] * len(radii)
            s_centre.append(centres)
            s_radius.append(radii)
            middle = centres.mean(axis=0)
            b_frame.append(frame)
            b_centre.append(middle)
            b_radius.append(float((np.linalg.norm(centres - middle, axis=1) + radii).max()))
        ints = np.int64
        return (
            np.ascontiguousarray(f_rot, dtype=float),
            np.ascontiguousarray(f_pos, dtype=float),
            np.array(f_start, dtype=ints),
            np.array(prismatic, dtype=bool).reshape(-1),
            np.array(j_start, dtype=ints),
            np.array(j_count, dtype=ints),
            np.array(q_start, dtype=ints),
            np.array(s_frame + b_frame, dtype=ints),
            np.ascontiguousarray(np.concatenate([*s_centre, np.reshape(b_centre, (-1, 3))])),
            np.ascontiguousarray(np.concatenate(s_radius)),
            np.array(b_radius, dtype=float),
        )

    def pair_distance(
        self, pair: int, rot: np.ndarray, pos: np.ndarray, witness: bool = False
    ) -> Any:
        """coal's signed distance of checked pair ``pair`` at one configuration's body
        placements ``rot`` (B, 3, 3), ``pos`` (B, 3); with ``witness``, also the nearest points
        on both bodies (world, m) and the unit normal from the first to the second."""
        import coal

        i, j = self.pairs[pair]
        request = coal.DistanceRequest()
        request.enable_signed_distance = True
        result = coal.DistanceResult()
        d = coal.distance(
            self.bodies[i].geometry,
            coal.Transform3s(rot[i], pos[i]),
            self.bodies[j].geometry,
            coal.Transform3s(rot[j], pos[j]),
            request,
            result,
        )
        if not witness:
            return float(d)
        p1 = np.array(result.getNearestPoint1())
        p2 = np.array(result.getNearestPoint2())
        normal = np.array(result.normal)
        return float(d), p1, p2, normal

    def pair_bounds(self, q: np.ndarray, refine: float = np.inf) -> np.ndarray:
        """Covering-sphere lower bounds of every checked pair's distance, (M, P), m, compiled:
        :meth:`lower_bounds` where a pair's bounding spheres come closer than ``refine``, the
        (weaker) bounding-sphere gap elsewhere."""
        q = np.ascontiguousarray(np.atleast_2d(q), dtype=float)
        out = np.empty((len(q), len(self.pairs)))
        if len(q) and len(self.pairs):
            _pair_bounds_kernel()(q, *self._kernel_tables(), float(refine), out)
        return out

    def profile(
        self, q: np.ndarray, cap: float = np.inf, prior: Clearance | None = None
    ) -> Clearance:
        """The smallest checked-pair distance at each configuration of ``q`` (M, n_joints), or
        ``cap`` where it is at least ``cap``: exact hull distances, computed in increasing
        order of their lower bounds until the next bound is above the smallest distance found
        (or above ``cap``). ``pair`` is -1 where nothing below ``cap`` was computed.

        The bounds are the covering spheres' and, with ``prior`` (this method's answer at
        other configurations, as many as ``q``: its ``lower`` and ``q``), the prior's lower
        bounds less how far the joints' change can move each pair's bodies
        (:func:`~.reach.pair_reach`). A bound skips only pairs whose distance is at least
        the smallest computed: the distances are the same with or without a prior (``pair``
        may name another pair at the same distance)."""
        q = np.atleast_2d(q)
        if not len(self.pairs):
            return Clearance(np.full(len(q), min(np.inf, cap)), np.full(len(q), -1))
        rot, pos = self.body_placements(self.joint_placements(q))
        bounds = self.pair_bounds(q, min(float(cap), PROFILE_REFINE))
        if (
            prior is not None
            and prior.lower is not None
            and prior.q is not None
            and prior.q.shape == q.shape
        ):
            slack = 2.0 * GJK_TOLERANCE * np.maximum(1.0, np.abs(prior.lower))
            bounds = np.maximum(bounds, prior.lower - slack - self._moved(prior.q, q))
        order = np.argsort(bounds, axis=1)
        best = np.full(len(q), float(cap))
        which = np.full(len(q), -1)
        lower = bounds.copy()
        for k in np.flatnonzero(bounds.min(axis=1) < best):
            for p in order[k]:
                if bounds[k, p] >= best[k]:
                    break
                d = self.pair_distance(p, rot[k], pos[k])
                lower[k, p] = d
                if d < best[k]:
                    best[k], which[k] = d, p
        return Clearance(best, which, lower, np.array(q, dtype=float, copy=True))

    def _moved(self, q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
        """How far each checked pair's bodies can move relative to each other from ``q_from``
        to ``q_to`` (M, n_joints each), (M, P), m (inf where no bound is known)."""
        if self._reach is None:
            from .reach import pair_reach

            arms = {
                owner: (sl, arm.model, self._joint_chains()[owner][0].prismatic)
                for owner, (sl, arm) in self._owner_joint.items()
                if owner != "part"
            }
            reach = pair_reach(self.bodies, self.pairs, arms, self.dual_arm.n_joints)
            finite = np.isfinite(reach)
            self._reach = (np.where(finite, reach, 0.0).T, ~finite.all(axis=1))
        reach_t, unbounded = self._reach
        step = np.abs(np.asarray(q_to, dtype=float) - np.asarray(q_from, dtype=float))
        moved = step @ reach_t
        moved[:, unbounded] = np.inf
        return moved

    def near(self, q: np.ndarray, band: float) -> list[tuple[int, int, float, np.ndarray]]:
        """Every (configuration, pair) of ``q`` (M, n_joints) whose distance is below
        ``clearance + band``, as ``(configuration, pair, distance, gradient)``: the gradient
        (n_joints,) of the distance in the dual arm's joints, from the witness points and the
        normal (``d(d)/dq = n . (J_2(p_2) - J_1(p_1))``), m/rad."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        out: list[tuple[int, int, float, np.ndarray]] = []
        if not len(self.pairs):
            return out
        rot, pos = self.body_placements(self.joint_placements(q))
        limit = self.clearance + band
        bounds = self.pair_bounds(q, limit)
        # The configuration each arm's joint Jacobians were last computed at (pairs come
        # configuration by configuration: one computation per arm and configuration).
        computed: dict[str, int] = {}
        for k, p in zip(*np.nonzero(bounds < limit), strict=True):
            d, p1, p2, normal = self.pair_distance(p, rot[k], pos[k], witness=True)
            if d >= limit:
                continue
            i, j = self.pairs[p]
            grad = self._point_jacobian(self.bodies[j], q, k, p2, computed)
            grad -= self._point_jacobian(self.bodies[i], q, k, p1, computed)
            out.append((int(k), int(p), d, normal @ grad))
        return out

    def _point_jacobian(
        self, body: Body, q: np.ndarray, k: int, point: np.ndarray, computed: dict[str, int]
    ) -> np.ndarray:
        """World velocity Jacobian (3, n_joints of the dual arm) of the body point ``point`` at
        configuration ``q[k]``; ``computed`` maps an arm to the configuration its Pinocchio
        data holds the joint Jacobians of (updated here)."""
        jac = np.zeros((3, self.dual_arm.n_joints))
        if body.owner == "world" or body.joint == 0:
            return jac
        sl, arm = self._owner_joint[body.owner]
        name = str(body.arm)
        data = self._data(name)
        if computed.get(name) != k:
            pin.computeJointJacobians(arm.model, data, q[k][sl])
            computed[name] = k
        j6 = pin.getJointJacobian(
            arm.model, data, body.joint, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        base = arm.base
        origin = base.rotation @ data.oMi[body.joint].translation + base.translation
        lin = base.rotation @ j6[:3]
        ang = base.rotation @ j6[3:]
        r = point - origin  # the point moves with lin + omega x r = lin - [r]x omega
        skew = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
        jac[:, sl] = lin - skew @ ang
        return jac

    def pair_names(self, pair: int) -> tuple[str, str]:
        i, j = self.pairs[pair]
        return self.bodies[i].name, self.bodies[j].name

    def describe(self) -> dict[str, Any]:
        """Bodies, checked pairs (by name), allowed pairs with the reason, static pairs."""
        checked = list(dict.fromkeys(self.pair_names(p) for p in range(len(self.pairs))))
        static = list(
            dict.fromkeys((self.bodies[i].name, self.bodies[j].name) for i, j in self.static_pairs)
        )
        return {
            "clearance": self.clearance,
            "bodies": self.body_names(),
            "checked": checked,
            "allowed": self.allowed,
            "static": static,
        }


_KERNEL: Any = None


def _pair_bounds_kernel() -> Any:
    """The compiled :func:`redundant_mbd._sphere_kernel.pair_bounds` (numba compiles it on the
    first call, or loads it from its cache; under a file lock, as the other kernels)."""
    global _KERNEL
    if _KERNEL is None:
        from numba import njit, types

        from .. import cache, fast
        from .._sphere_kernel import pair_bounds

        try:
            function = njit(cache=True, nogil=True)(pair_bounds)
        except RuntimeError:  # numba finds no writable cache location: compile in this process
            function = njit(nogil=True)(pair_bounds)
        if hasattr(function, "compile"):  # not under NUMBA_DISABLE_JIT
            f8, i8 = types.float64, types.int64
            a1, a2, a3 = (types.Array(f8, n, "C") for n in (1, 2, 3))
            i1 = types.Array(i8, 1, "C")
            chains = (a3, a2, i1, types.Array(types.boolean, 1, "C"), i1, i1, i1)
            spheres = (i1, a2, a1, a1)  # centres' frames and centres, radii
            pairs = (i1, i1, i1, i1, i1)
            signature = (a2, *chains, *spheres, *pairs, f8, a2)
            with fast.exclusive(cache.kernel_directory() / "pair_bounds.lock"):
                fast.compile_or_heal(
                    (function,), lambda: function.compile(signature), "pair_bounds"
                )
        _KERNEL = function
    return _KERNEL


def pair_minimum(model: CollisionModel, q: np.ndarray) -> dict[tuple[str, str], float]:
    """The smallest distance of every checked body pair (by name) over configurations ``q``
    (M, n_joints), m: the ``collisions`` command's table."""
    q = np.atleast_2d(q)
    rot, pos = model.body_placements(model.joint_placements(q))
    out: dict[tuple[str, str], float] = {}
    for p in range(len(model.pairs)):
        name = model.pair_names(p)
        d = min(model.pair_distance(p, rot[k], pos[k]) for k in range(len(q)))
        out[name] = min(out.get(name, np.inf), d)
    return out
