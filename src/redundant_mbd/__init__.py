"""redundant_mbd: minimum-time constant-speed trajectories for redundant dual-arm path following.

Two arms from URDF (Pinocchio), a desired path in the workpiece arm's TCP frame, joint trajectories
as polynomial expansions, the closed-form lower level ``V(theta)`` (``t_f = sqrt(V)``) and the
upper level solved by sequential convex programming (:func:`solve_scp`, the default), by the
paper's model-based diffusion with its flaws fixed (:func:`solve_mbd`) or by any method by name
(:func:`solve`); every answer re-verified in float64.

The names below are imported on first use: ``import redundant_mbd`` loads none of the solvers.
"""

import logging
from typing import TYPE_CHECKING

from ._lazy import lazy_exports

__version__ = "0.1.0"

#: Every public name and the module it comes from.
_EXPORTS = {
    "Arm": ".robot",
    "Basis": ".basis",
    "BernsteinBasis": ".basis",
    "CartesianPath": ".path",
    "DEFAULT_METHOD": ".solvers.methods",
    "DualArm": ".dual_arm",
    "DualChain": ".kinematics",
    "Evaluation": ".verification",
    "FrameNotFound": ".exceptions",
    "IKError": ".exceptions",
    "InitialGuess": ".initial_guess",
    "InputError": ".exceptions",
    "JointRef": ".dual_arm",
    "LimitsError": ".exceptions",
    "METHODS": ".solvers.methods",
    "MBDSettings": ".solvers.mbd",
    "MinTimeProblem": ".problem",
    "MonomialBasis": ".basis",
    "PathError": ".exceptions",
    "PlanarArmIK": ".initial_guess",
    "RedundantMBDError": ".exceptions",
    "ResultError": ".exceptions",
    "SCPSettings": ".solvers.scp",
    "Scene": ".scene",
    "SceneError": ".exceptions",
    "SerialChain": ".kinematics",
    "Solution": ".solvers.solution",
    "URDFError": ".exceptions",
    "URDFInfo": ".urdf",
    "UnsupportedModelError": ".exceptions",
    "Verification": ".verification",
    "hold_workpiece": ".initial_guess",
    "initial_guess": ".initial_guess",
    "inspect_urdf": ".urdf",
    "make_basis": ".basis",
    "placement_from_xyz_rpy": ".robot",
    "read_result": ".results",
    "result_to_dict": ".results",
    "solve": ".solvers.registry",
    "solve_mbd": ".solvers.mbd",
    "solve_mbd_batch": ".solvers.mbd",
    "solve_mbd_scp": ".solvers.pipeline",
    "solve_scp": ".solvers.scp",
    "solve_scp_batch": ".solvers.scp",
    "write_json_atomic": ".results",
}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:  # what the names are, for type checkers and editors
    from .basis import Basis, BernsteinBasis, MonomialBasis, make_basis
    from .dual_arm import DualArm, JointRef
    from .exceptions import (
        FrameNotFound,
        IKError,
        InputError,
        LimitsError,
        PathError,
        RedundantMBDError,
        ResultError,
        SceneError,
        UnsupportedModelError,
        URDFError,
    )
    from .initial_guess import InitialGuess, PlanarArmIK, hold_workpiece, initial_guess
    from .kinematics import DualChain, SerialChain
    from .path import CartesianPath
    from .problem import MinTimeProblem
    from .results import read_result, result_to_dict, write_json_atomic
    from .robot import Arm, placement_from_xyz_rpy
    from .scene import Scene
    from .solvers.mbd import MBDSettings, solve_mbd, solve_mbd_batch
    from .solvers.methods import DEFAULT_METHOD, METHODS
    from .solvers.pipeline import solve_mbd_scp
    from .solvers.registry import solve
    from .solvers.scp import SCPSettings, solve_scp, solve_scp_batch
    from .solvers.solution import Solution
    from .urdf import URDFInfo, inspect_urdf
    from .verification import Evaluation, Verification

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = [
    "DEFAULT_METHOD",
    "METHODS",
    "Arm",
    "Basis",
    "BernsteinBasis",
    "CartesianPath",
    "DualArm",
    "DualChain",
    "Evaluation",
    "FrameNotFound",
    "IKError",
    "InitialGuess",
    "InputError",
    "JointRef",
    "LimitsError",
    "MBDSettings",
    "MinTimeProblem",
    "MonomialBasis",
    "PathError",
    "PlanarArmIK",
    "RedundantMBDError",
    "ResultError",
    "SCPSettings",
    "Scene",
    "SceneError",
    "SerialChain",
    "Solution",
    "URDFError",
    "URDFInfo",
    "UnsupportedModelError",
    "Verification",
    "__version__",
    "hold_workpiece",
    "initial_guess",
    "inspect_urdf",
    "make_basis",
    "placement_from_xyz_rpy",
    "read_result",
    "result_to_dict",
    "solve",
    "solve_mbd",
    "solve_mbd_batch",
    "solve_mbd_scp",
    "solve_scp",
    "solve_scp_batch",
    "write_json_atomic",
]
