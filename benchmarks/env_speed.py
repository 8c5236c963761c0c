"""How fast the VIN env steps, against bare ViZDoom measured in the same run.

Run: python benchmarks/env_speed.py [--scene 1bed] [--steps 4000] [--chunk 250]
     [--only vec,training]  (runners whose name starts with one of these)

Same scene and settings throughout: 160x120, frame skip 4, uniformly random
actions from a fixed seed, warm-up steps not timed, episode ends handled (new
episode / reset) inside the timed loop:

  raw         `vizdoom.DoomGame` from the scene's .cfg (started through
              `vin_doom.doom.engine.Engine` so nothing is left in the cwd) with RGB,
              depth and labels buffers: make_action + get_state per step
  env         `VinEnv` (observations rgb, depth, labels, pose): step()
  training    `make_training_env` (rgb only -> grayscale 84x84, 4 stacked)
  raw rgb     bare ViZDoom with only the RGB buffer (what the training env
              observes and its engine renders), and raw rgb+labels
  vec N       a `VinVectorEnv` (what `make_vector_env` makes) of N training
              envs, one worker process each, pinned to a core each when they
              cover all cores (the default); ``vec 2x2``: 4 envs on 2 workers;
              ``vec 1 pinned``, ``vec 2 unpinned``: the other choice
  gym N       the same envs in gymnasium's `AsyncVectorEnv` (the baseline
              `VinVectorEnv` replaced); vector rates are env steps/s summed
              over envs (N env steps per vector step)
  spin N      no env: N worker processes (pinned as vec N), each a fixed loop
              of pure Python per step (about a training env step's CPU), over
              pipes. ``spin 2 / spin 1`` gauges what two CPU-bound processes
              got during the run: near 2 only when two cores were free (other
              load, or a host that does not give two full cores, brings it
              down), a better gauge than the load average of how far
              ``vec 2 / vec 1`` could go

All runners exist at once and take turns, ``--chunk`` steps each (vector
steps for vector runners), until each has done ``--steps``: load from other
processes then hits them alike instead of whichever ran last. Idle runners
block (engines wait for their next action, vector workers on their pipe). A
rate is the median over a runner's chunks; a ratio is the median over rounds
of the two runners' rates in that round (their chunks ran back to back), with
the lowest and highest round in brackets. ``cpu`` is the CPU time of all
processes (this one, workers, engines) per env step: on a busy machine the
rates follow it more than anything. Ratios: env/raw (the env's
overhead), vector runners against ``training`` (the same env in this process,
no IPC) and vec 2 / vec 1 (scaling over worker processes).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import time
from collections.abc import Callable

import numpy as np
import vizdoom as vzd
from gymnasium import Env
from gymnasium.vector import AsyncVectorEnv, VectorEnv

from vin_doom.doom.engine import Engine
from vin_doom.doom.scenario import EPISODE_TIMEOUT_TICS
from vin_doom.envs.env import VinEnv, screen_resolution
from vin_doom.envs.scene import load_scene
from vin_doom.envs.vector import VinVectorEnv, make_env_fns
from vin_doom.envs.wrappers import make_training_env
from vin_doom.plans.sets import DEFAULT_SCENE

FRAME_SKIP = 4
RESOLUTION = (160, 120)
WARMUP = 200
SPIN = 10_000  # loop iterations of a ``spin`` step: about a training env step's CPU


def cpu_seconds() -> float:
    """CPU time of this process and all its descendants (engines, forkservers, vector
    workers and their engines), read from /proc: idle runners use none, so the change
    over a chunk is the running runner's, whichever process did the work."""
    total = time.process_time()
    tick = os.sysconf("SC_CLK_TCK")
    todo = _children(os.getpid())
    while todo:
        pid = todo.pop()
        try:
            with open(f"/proc/{pid}/stat") as stat:
                fields = stat.read().rsplit(") ", 1)[1].split()
        except OSError:
            continue
        total += (int(fields[11]) + int(fields[12])) / tick
        todo.extend(_children(pid))
    return total


def _children(pid: int) -> list[int]:
    found: list[int] = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{task}/children") as listing:
                found.extend(int(child) for child in listing.read().split())
    except OSError:
        pass
    return found


class Runner:
    """Something that steps: ``step(i)`` does env step ``i``; ``envs`` env steps each."""

    def __init__(
        self, step: Callable[[int], None], close: Callable[[], None], envs: int = 1
    ) -> None:
        self.step, self.close, self.envs = step, close, envs
        self.steps = 0
        self.rates: list[float] = []  # env steps/s of each timed chunk
        self.cpu = 0.0  # CPU seconds of all processes over the timed chunks

    def run(self, actions: np.ndarray, count: int) -> None:
        if count <= 0:
            return
        cpu = cpu_seconds()
        started = time.perf_counter()
        for _ in range(count):
            self.step(int(actions[self.steps % len(actions)]))
            self.steps += 1
        self.rates.append(self.envs * count / (time.perf_counter() - started))
        self.cpu += cpu_seconds() - cpu

    @property
    def cpu_per_step(self) -> float:
        """CPU seconds per env step, all processes: what a step costs on a busy machine."""
        return self.cpu / (self.envs * self.steps)

    @property
    def rate(self) -> float:
        return float(np.median(self.rates))


def raw_runner(scene: str, *, depth: bool = True, labels: bool = True) -> Runner:
    def configure(game: vzd.DoomGame) -> None:
        game.set_screen_resolution(screen_resolution(RESOLUTION))
        game.set_screen_format(vzd.ScreenFormat.RGB24)
        game.set_depth_buffer_enabled(depth)
        game.set_labels_buffer_enabled(labels)
        game.set_automap_buffer_enabled(False)
        game.set_available_game_variables(
            [vzd.GameVariable.POSITION_X, vzd.GameVariable.POSITION_Y, vzd.GameVariable.ANGLE]
        )
        game.set_episode_timeout(EPISODE_TIMEOUT_TICS)  # as the env truncates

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


def env_runner(env: Env) -> Runner:
    env.reset(seed=0)

    def step(action: int) -> None:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()

    return Runner(step, env.close)


def _spin(conn, iterations: int, core: int | None) -> None:
    if core is not None:
        os.sched_setaffinity(0, {core})
    while conn.recv_bytes():
        total = 0
        for i in range(iterations):
            total += i
        conn.send_bytes(b"k")


def spin_runner(processes: int, context: str, iterations: int = SPIN) -> Runner:
    ctx = multiprocessing.get_context(context)
    cores = sorted(os.sched_getaffinity(0))
    pin = len(cores) > 1 and processes >= len(cores)  # as `VinVectorEnv` pins its workers
    pipes, workers = [], []
    for k in range(processes):
        ours, theirs = ctx.Pipe()
        core = cores[k % len(cores)] if pin else None
        worker = ctx.Process(target=_spin, args=(theirs, iterations, core), daemon=True)
        worker.start()
        pipes.append(ours)
        workers.append(worker)

    def step(action: int) -> None:
        for pipe in pipes:
            pipe.send_bytes(b"s")
        for pipe in pipes:
            pipe.recv_bytes()

    def close() -> None:
        for pipe in pipes:
            pipe.send_bytes(b"")
        for worker in workers:
            worker.join()

    return Runner(step, close, envs=processes)


def vector_runner(
    scene: str,
    num_envs: int,
    context: str,
    workers: int | None = None,
    gym: bool = False,
    pin: bool | None = None,
) -> Runner:
    fns = make_env_fns(scene, num_envs, seed=0, frame_skip=FRAME_SKIP, resolution=RESOLUTION)
    if gym:
        envs: VectorEnv = AsyncVectorEnv(fns, context=context)
    else:
        envs = VinVectorEnv(fns, workers=workers or num_envs, context=context, pin=pin)
    envs.reset()
    rng = np.random.default_rng(num_envs)

    def step(action: int) -> None:  # autoreset is inside the vector env
        envs.step(rng.integers(0, 3, num_envs))

    return Runner(step, envs.close, envs=num_envs)


def ratio(runners: dict[str, Runner], a: str, b: str) -> str:
    """Median, lowest and highest over rounds of ``a``'s rate / ``b``'s."""
    if a not in runners or b not in runners:
        return "n/a"
    rounds = np.array(runners[a].rates) / np.array(runners[b].rates)
    return f"{np.median(rounds):.2f}x [{rounds.min():.2f}-{rounds.max():.2f}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default=DEFAULT_SCENE)
    parser.add_argument("--steps", type=int, default=4000, help="timed steps per runner")
    parser.add_argument("--chunk", type=int, default=250, help="steps per turn")
    parser.add_argument("--context", default="forkserver", help="start method of vector workers")
    parser.add_argument(
        "--only", default="", help="comma-separated name prefixes of the runners to run"
    )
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
        "vec 2x2": lambda: vector_runner(scene, 4, args.context, workers=2),
        "vec 1 pinned": lambda: vector_runner(scene, 1, args.context, pin=True),
        "vec 2 unpinned": lambda: vector_runner(scene, 2, args.context, pin=False),
        "gym 1": lambda: vector_runner(scene, 1, args.context, gym=True),
        "gym 2": lambda: vector_runner(scene, 2, args.context, gym=True),
        "spin 1": lambda: spin_runner(1, args.context),
        "spin 2": lambda: spin_runner(2, args.context),
    }
    if args.only:
        prefixes = tuple(p.strip() for p in args.only.split(",") if p.strip())
        factories = {k: v for k, v in factories.items() if k.startswith(prefixes)}
    runners: dict[str, Runner] = {}
    load_before = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    try:
        for name, factory in factories.items():
            runners[name] = factory()
        actions = np.random.default_rng(0).integers(0, 3, WARMUP + args.steps)
        for runner in runners.values():
            runner.run(actions, WARMUP)
            runner.steps, runner.rates, runner.cpu = 0, [], 0.0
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
        f"vector workers by {args.context}, load average {load_before:.1f} before, "
        f"{load:.1f} after"
    )
    rate = {name: runner.rate for name, runner in runners.items()}
    for name, value in rate.items():
        cpu = 1e6 * runners[name].cpu_per_step
        ms = 1000 / value
        print(f"  {name:15s} {value:8.0f} steps/s  {ms:6.3f} ms/step  cpu {cpu:4.0f} us/step")
    if "env" in rate and "raw" in rate:
        r = rate["env"] / rate["raw"]
        print(f"env / raw           {r:.3f}  (env overhead {100 * (1 / r - 1):.1f}% time)")
    if "training" in rate and "raw rgb" in rate:
        print(f"training / raw rgb  {rate['training'] / rate['raw rgb']:.3f}")
    if "training" in rate and "raw rgb+labels" in rate:
        print(f"training / raw rgb+labels  {rate['training'] / rate['raw rgb+labels']:.3f}")
    for name in ("vec 1", "vec 2", "vec 2x2", "gym 1", "gym 2"):
        if name in runners:
            print(f"{name + ' / training':20s}{ratio(runners, name, 'training')}")
    print(f"vec 2 / vec 1       {ratio(runners, 'vec 2', 'vec 1')}")
    print(f"vec 2x2 / vec 1     {ratio(runners, 'vec 2x2', 'vec 1')}")
    print(f"vec 2 / vec 1 pinned     {ratio(runners, 'vec 2', 'vec 1 pinned')}")
    print(f"vec 2 unpinned / vec 1   {ratio(runners, 'vec 2 unpinned', 'vec 1')}")
    print(f"gym 2 / gym 1       {ratio(runners, 'gym 2', 'gym 1')}")
    print(f"vec 2 / gym 2       {ratio(runners, 'vec 2', 'gym 2')}")
    print(f"spin 2 / spin 1     {ratio(runners, 'spin 2', 'spin 1')}  (2 free cores: ~2)")


if __name__ == "__main__":
    main()
