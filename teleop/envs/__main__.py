"""Command line of the teleop environments.

    python -m teleop.envs bench [--hand adroit] [--steps 1500] [--control-hz 30] [--json]

``bench`` steps ``teleop/GraspImitation-v0`` alone and as a ``SyncVectorEnv`` of two with uniform
random actions (drawn before the clock starts), resets included as the 5 s time limit falls
(each draws an object; one whose scene the env has not cached is compiled, about 6 ms; the
objects' meshes are made before the clock starts, ``prepare_objects``, as a long run has them). It
reports env steps per second of wall time: ``single.env_steps_per_s``;
``vector.vector_steps_per_s`` (steps of the whole vector), ``vector.env_steps_per_s`` (env
steps, all envs) and ``vector.env_steps_per_s_per_env``; ``single.sim_seconds_per_s``, simulated
seconds per second of wall time (env steps/s over ``control_hz``), compares control rates.
``anchor`` is gymnasium-robotics' ``AdroitHandRelocate-v1`` (the same hand, a ball, 100 Hz
control: 5 physics steps of 2 ms) stepped the same way in the same run, unless ``--no-anchor``;
``sim_speed_over_anchor`` is the ratio of the two ``sim_seconds_per_s``. ``--json`` prints one
JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import gymnasium
import numpy as np

from teleop.envs import GRASP_ID


def _timed(env, steps: int, seed: int) -> float:
    """Seconds for ``steps`` steps of uniform random actions, drawn before the clock starts
    (gymnasium's ``Box.sample`` takes about 0.1 ms, as long as a tenth of a step)."""
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    env.reset(seed=seed)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if np.ndim(terminated) == 0 and (terminated or truncated):
            env.reset()
    return time.perf_counter() - start


ANCHOR_ID = "AdroitHandRelocate-v1"


def _anchor(steps: int, seed: int) -> dict | None:
    """The anchor env's speed, or None where gymnasium-robotics is not installed."""
    try:
        import gymnasium_robotics
    except ImportError:
        return None
    gymnasium.register_envs(gymnasium_robotics)
    env = gymnasium.make(ANCHOR_ID)
    seconds = _timed(env, steps, seed)
    dt = float(env.unwrapped.dt)
    env.close()
    return {
        "env": ANCHOR_ID,
        "control_hz": round(1 / dt, 3),
        "env_steps_per_s": round(steps / seconds, 1),
        "sim_seconds_per_s": round(steps * dt / seconds, 2),
    }


def bench(
    hand: str = "adroit",
    steps: int = 1500,
    control_hz: float = 30,
    num_envs: int = 2,
    seed: int = 0,
    anchor: bool = True,
) -> dict:
    """Random-action speed of one env and of a sync vector of ``num_envs`` (and the anchor)."""
    env = gymnasium.make(GRASP_ID, hand=hand, control_hz=control_hz)
    prepared = env.unwrapped.prepare_objects()  # as in a long run: each object's meshes made
    single = _timed(env, steps, seed)
    env.close()
    vec = gymnasium.make_vec(
        GRASP_ID, num_envs=num_envs, vectorization_mode="sync", hand=hand, control_hz=control_hz
    )
    vector = _timed(vec, steps, seed)
    vec.close()
    result = {
        "env": GRASP_ID,
        "hand": hand,
        "control_hz": control_hz,
        "steps": steps,
        "objects_prepared": prepared,
        "single": {
            "env_steps_per_s": round(steps / single, 1),
            "sim_seconds_per_s": round(steps / single / control_hz, 2),
        },
        "vector": {
            "num_envs": num_envs,
            "vector_steps_per_s": round(steps / vector, 1),
            "env_steps_per_s": round(num_envs * steps / vector, 1),
            "env_steps_per_s_per_env": round(steps / vector, 1),
        },
    }
    result["anchor"] = _anchor(steps, seed) if anchor else None
    if result["anchor"]:
        result["sim_speed_over_anchor"] = round(
            result["single"]["sim_seconds_per_s"] / result["anchor"]["sim_seconds_per_s"], 2
        )
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m teleop.envs",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bench", help="env steps per second, alone and as a vector of two")
    b.add_argument("--hand", default="adroit")
    b.add_argument(
        "--steps", type=int, default=1500, help="per measurement (default 1500: ten episodes)"
    )
    b.add_argument("--control-hz", type=float, default=30)
    b.add_argument("--num-envs", type=int, default=2)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument(
        "--no-anchor", action="store_true", help=f"skip timing {ANCHOR_ID} in the same run"
    )
    b.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.num_envs < 1:
        parser.error("--steps and --num-envs must be >= 1")
    result = bench(
        args.hand, args.steps, args.control_hz, args.num_envs, args.seed, not args.no_anchor
    )
    if args.json:
        print(json.dumps(result))
    else:
        v = result["vector"]
        print(
            f"{GRASP_ID} hand={args.hand} control_hz={args.control_hz:g}: "
            f"{result['single']['env_steps_per_s']:.0f} env steps/s alone; "
            f"vector of {v['num_envs']}: {v['vector_steps_per_s']:.0f} vector steps/s = "
            f"{v['env_steps_per_s']:.0f} env steps/s"
        )
    return 0


if __name__ == "__main__":
    from teleop.cli import run

    sys.exit(run(main))
