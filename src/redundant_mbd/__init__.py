"""redundant_mbd: minimum-time constant-speed trajectories for redundant dual-arm path following.

Two arms from URDF (Pinocchio), a desired path in the workpiece arm's TCP frame, joint trajectories
as polynomial expansions, the closed-form lower level ``V(theta)`` (``t_f = sqrt(V)``) and a
model-based diffusion solver for the upper level with an adaptive penalty on the L-infinity
Cartesian error.
"""

import logging

__version__ = "0.1.0"

from . import fast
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
from .problem import Evaluation, MinTimeProblem, Verification
from .results import read_result, result_to_dict, write_json_atomic
from .robot import Arm, placement_from_xyz_rpy
from .scene import Scene
from .solvers.mbd import MBDSettings, solve_mbd, solve_mbd_batch
from .solvers.solution import Solution
from .solvers.solution import Solution as MBDResult  # the former name
from .urdf import URDFInfo, inspect_urdf

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = [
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
    "MBDResult",
    "MBDSettings",
    "MinTimeProblem",
    "MonomialBasis",
    "PathError",
    "PlanarArmIK",
    "RedundantMBDError",
    "ResultError",
    "Scene",
    "SceneError",
    "SerialChain",
    "Solution",
    "URDFError",
    "URDFInfo",
    "UnsupportedModelError",
    "Verification",
    "__version__",
    "fast",
    "hold_workpiece",
    "initial_guess",
    "inspect_urdf",
    "make_basis",
    "placement_from_xyz_rpy",
    "read_result",
    "result_to_dict",
    "solve_mbd",
    "solve_mbd_batch",
    "write_json_atomic",
]
