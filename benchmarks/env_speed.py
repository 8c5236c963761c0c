"""How fast the VIN env steps, against bare ViZDoom measured in the same run.

Run: python benchmarks/env_speed.py [--scene 1bed] [--steps 4000] [--chunk 250]

Same scene and settings throughout: 160x120, frame skip 4, uniformly random
actions from a fixed seed, warm-up steps not timed, episode ends handled (new
episode / reset) inside the timed loop:

  raw         `vizdoom.DoomGame` from the scene's .cfg (started through
              `vin_doom.engine.Engine` so nothing is left in the cwd) with RGB,
              depth and labels buffers: make_action + get_state per step
  env         `VinEnv` (observations rgb, depth, labels, pose): step()
  training    `make_training_env` (rgb only -> grayscale 84x84, 4 stacked)
  raw rgb     bare ViZDoom with only the RGB buffer (what the training env
              observes and its engine renders), and raw rgb+labels
  vec N       `make_vector_env` of training envs, N worker processes;
              steps/s summed over envs (N env steps per vector step)

All runners exist at once and take turns, ``--chunk`` steps each, until each
has done ``--steps``: load from other processes then hits them alike instead
of whichever ran last. Idle runners block (engines wait for their next
action, vector workers on their pipe). Ratios: env/raw (the env's overhead),
vec 2 / vec 1 (scaling).
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable

import numpy as np
import vizdoom as vzd

from vin_doom.engine import Engine
from vin_doom.env import RESOLUTIONS, VinEnv
from vin_doom.scene import load_scene
from vin_doom.vector import make_vector_env
from vin_doom.wrappers import make_training_env

FRAME_SKIP = 4
RESOLUTION = (160, 120)
WARMUP = 200


class Runner:
    """Something that steps: ``step(i)`` does env step ``i``; ``envs`` env steps each."""

    def __init__(self, step: Callable[[int], None], close: Callable[[], None], envs: int = 1):
        self.step, self.close, self.envs = step, close, envs
        self.seconds, self.steps = 0.0, 0

    def run(self, actions: np.ndarray, count: int) -> None:
        started = time.perf_counter()
        for _ in range(count):
            self.step(int(actions[self.steps % len(actions)]))
            self.steps += 1
        self.seconds += time.perf_counter() - started

    @property
    def rate(self) -> float:
        return self.envs * self.steps / self.seconds


def raw_runner(scene: str, *, depth: bool = True, labels: bool = True) -> Runner:
    def configure(game: vzd.DoomGame) -> None:
        game.set_screen_resolution(RESOLUTIONS[RESOLUTION])
        game.set_screen_format(vzd.ScreenFormat.RGB24)
        game.set_depth_buffer_enabled(depth)
        game.set_labels_buffer_enabled(labels)
        game.set_automap_buffer_enabled(False)
        game.set_available_game_variables(
            [vzd.GameVariable.POSITION_X, vzd.GameVariable.POSITION_Y, vzd.GameVariable.ANGLE]
        )
        game.set_episode_timeout(2100)  # the env's 525 steps x 4 tics

    engine = Engine(load_scene(scene).config, configure=configure, seed=0)
    game = engine.game
    game.new_episode()
    buttons = np.eye(3, dtype=np.int32).tolist()

    def step(action: int) -> None:
        if game.is_episode_finished():
            game.new_episode()
        game.make_action(buttons[action], FRAME_SKIP)
        if not game.is_episode_finished():
            state = game.get_state()
            _ = (state.screen_buffer, state.depth_buffer, state.labels_buffer)
            _ = state.game_variables

    return Runner(step, engine.close)


def env_runner(env) -> Runner:
    env.reset(seed=0)

    def step(action: int) -> None:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()

    return Runner(step, env.close)


def vector_runner(scene: str, num_envs: int, context: str) -> Runner:
    envs = make_vector_env(scene, num_envs, seed=0, context=context)
    envs.reset()
    rng = np.random.default_rng(num_envs)

    def step(action: int) -> None:  # autoreset is inside the vector env
        envs.step(rng.integers(0, 3, num_envs))

    return Runner(step, envs.close, envs=num_envs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="1bed")
    parser.add_argument("--steps", type=int, default=4000, help="timed steps per runner")
    parser.add_argument("--chunk", type=int, default=250, help="steps per turn")
    parser.add_argument("--context", default="forkserver", help="start method of vector workers")
    args = parser.parse_args()
    scene = args.scene
    factories: dict[str, Callable[[], Runner]] = {
        "raw": lambda: raw_runner(scene),
        "env": lambda: env_runner(
            VinEnv(
                scene,
                frame_skip=FRAME_SKIP,
                resolution=RESOLUTION,
                observations=("rgb", "depth", "labels", "pose"),
            )
        ),
        "training": lambda: env_runner(
            make_training_env(scene, frame_skip=FRAME_SKIP, resolution=RESOLUTION)
        ),
        "raw rgb": lambda: raw_runner(scene, depth=False, labels=False),
        "raw rgb+labels": lambda: raw_runner(scene, depth=False, labels=True),
        "vec 1": lambda: vector_runner(scene, 1, args.context),
        "vec 2": lambda: vector_runner(scene, 2, args.context),
    }
    runners: dict[str, Runner] = {}
    try:
        for name, factory in factories.items():
            runners[name] = factory()
        actions = np.random.default_rng(0).integers(0, 3, WARMUP + args.steps)
        for runner in runners.values():
            runner.run(actions, WARMUP)
            runner.seconds, runner.steps = 0.0, 0
        while any(r.steps < args.steps for r in runners.values()):
            for runner in runners.values():
                runner.run(actions, min(args.chunk, args.steps - runner.steps))
    finally:
        for runner in runners.values():
            runner.close()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"scene {scene}, {RESOLUTION[0]}x{RESOLUTION[1]}, frame skip {FRAME_SKIP}, "
        f"{args.steps} timed steps each (chunks of {args.chunk}), {os.cpu_count()} cores, "
        f"vector workers by {args.context}, load average after {load:.1f}"
    )
    rate = {name: runner.rate for name, runner in runners.items()}
    for name, value in rate.items():
        print(f"  {name:15s} {value:8.0f} steps/s  {1000 / value:6.3f} ms/step")
    ratio = rate["env"] / rate["raw"]
    print(f"env / raw           {ratio:.3f}  (env overhead {100 * (1 / ratio - 1):.1f}% time)")
    print(f"training / raw rgb  {rate['training'] / rate['raw rgb']:.3f}")
    print(f"training / raw rgb+labels  {rate['training'] / rate['raw rgb+labels']:.3f}")
    print(f"vec 2 / vec 1       {rate['vec 2'] / rate['vec 1']:.2f}x")


if __name__ == "__main__":
    main()
