"""From a plan to a program a cell runs: the fan-blade plan of the paper's problem (``objective =
"t_f"``) and the plan of the scene as shipped, made for the cycle (the default objective: run-up +
t_f + run-out minimised), each turned into run-up + process + run-out, with their speed scales and
cycle times.

Run: ``python examples/fanblade_program.py [--start K] [--out DIR]`` (DIR gets the CSV, the ROS 2
YAML per arm and the summary of the second plan's program).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from redundant_mbd import Scene
from redundant_mbd.program import build_program, largest_speed_scale
from redundant_mbd.solvers import solve_scp

ROBOTS = Path(__file__).resolve().parents[1] / "robots"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--start", type=int, default=0, help="index into the tool angles")
    parser.add_argument("--out", type=Path, default=None, help="folder for the program's files")
    args = parser.parse_args()

    print(
        f"{'plan':<22} {'t_f (s)':>8} {'speed scale':>11} {'run-up':>7} {'process':>8} "
        f"{'run-out':>8} {'cycle (s)':>9}"
    )
    shipped = Scene.load(ROBOTS / "fanblade.toml")
    for label, scene in (
        ("paper's problem", dataclasses.replace(shipped, objective="t_f")),
        ("for the cycle", shipped),
    ):
        guess = scene.initial_guess(scene.tool_angles[args.start])
        plan = solve_scp(scene.problem, guess.theta0)  # re-verified in float64
        # Full speed where the limits allow it, else the largest speed scale that keeps them.
        scale = largest_speed_scale(plan, scene)
        program = build_program(plan, scene, speed_scale=scale)
        print(
            f"{label:<22} {plan.duration:8.4f} {scale:11.3f} {program.run_up_duration:7.4f} "
            f"{program.process_duration:8.4f} {program.run_out_duration:8.4f} "
            f"{program.cycle_time:9.4f}"
        )
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        program.to_csv(args.out / "program.csv", 250.0)
        program.to_ros2_yaml(args.out, 250.0)
        (args.out / "program.json").write_text(json.dumps(program.summary(), indent=1))
        print(f"wrote {args.out}/program.csv, its ROS 2 YAML per arm and program.json")


if __name__ == "__main__":
    main()
