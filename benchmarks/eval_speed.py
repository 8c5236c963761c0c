"""How much faster `vin eval` runs a checkpoint's episodes on the vector env than one by one.

Run: python benchmarks/eval_speed.py [--checkpoint CKPT] [--scene 1bed] [--episodes 100]
     [--envs 16] [--rounds 2] [--seed 0] [--greedy]

Both runners evaluate the same checkpoint on the same episodes (seeds ``seed`` ...
``seed + episodes - 1``), end to end as ``vin eval --checkpoint`` does (envs, workers and
engines started and closed inside the timing):

  sequential  ``evaluate(..., num_envs=1)``: one env in this process, one episode after
              another, a forward pass per step
  vectorised  ``evaluate(..., num_envs=N)``: N envs in a `VinVectorEnv` (one worker process
              per core), one forward pass per vector step for all envs in an episode

They alternate, the first of each round swapped round by round, so load from other
processes hits both alike. Without ``--checkpoint`` an untrained A2C checkpoint (the
config's defaults, precision included) is written to a temporary folder: a near-uniform
policy, so most episodes run to the time limit, the most steps per episode. Sampled actions
(the default, as ``vin eval``) are drawn in another order by the two runners, so their
episodes, and step counts, differ: the ratio is given for the wall time of all episodes and
per agent step; ``--greedy`` runs the same episodes in both. The first vectorised run also
starts the fork server.

torch is imported inside the functions: the vector env workers re-import this script (the
main module) when they start, and a torch import there costs each worker seconds.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from vin_doom.plans.sets import DEFAULT_SCENE


@dataclass(frozen=True)
class Run:
    """One timed evaluation: wall seconds and agent steps of all its episodes."""

    seconds: float
    steps: int

    @property
    def ms_per_step(self) -> float:
        return 1e3 * self.seconds / self.steps


def untrained_checkpoint(folder: Path, scene: str) -> Path:
    """An A2C checkpoint of a freshly initialised model (seeded) with the default config."""
    import torch

    from vin_doom.agents.checkpoint import build_model, save_checkpoint
    from vin_doom.agents.config import A2CConfig

    config = A2CConfig(model="a2c", scene=scene).as_dict()
    torch.manual_seed(0)
    model = build_model(config)
    optimizer = torch.optim.Adam(model.parameters())
    return save_checkpoint(
        folder / "untrained.pt",
        model=model,
        optimizer=optimizer,
        config=config,
        update=0,
        agent_steps=0,
        game_frames=0,
        wall_time=0.0,
    )


def timed(checkpoint: Path, args: argparse.Namespace, num_envs: int) -> Run:
    from vin_doom.agents.evaluate import evaluate

    started = time.perf_counter()
    result = evaluate(
        checkpoint, args.scene, args.episodes, args.seed, greedy=args.greedy, num_envs=num_envs
    )
    seconds = time.perf_counter() - started
    return Run(seconds, sum(e["steps"] for e in result["per_episode"]))


def report(name: str, run: Run) -> None:
    print(f"  {name:<11}{run.seconds:8.1f} s {run.steps:7d} steps {run.ms_per_step:7.3f} ms/step")


def main() -> None:
    from vin_doom.agents.evaluate import DEFAULT_EVAL_ENVS
    from vin_doom.envs.vector import preload_worker_modules

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, help="default: an untrained A2C checkpoint")
    parser.add_argument("--scene", default=DEFAULT_SCENE)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--envs", type=int, default=DEFAULT_EVAL_ENVS, help="vectorised envs")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--greedy", action="store_true", help="greedy instead of sampled actions")
    args = parser.parse_args()
    preload_worker_modules()  # as `vin eval` does
    with tempfile.TemporaryDirectory(prefix="vin-eval-bench-") as folder:
        checkpoint = args.checkpoint or untrained_checkpoint(Path(folder), args.scene)
        actions = "greedy" if args.greedy else "sampled"
        print(
            f"{checkpoint.name} on {args.scene}: {args.episodes} episodes, {actions} actions, "
            f"sequential vs {args.envs} envs"
        )
        runs: dict[str, list[Run]] = {"sequential": [], "vectorised": []}
        for index in range(args.rounds):
            order = [("sequential", 1), ("vectorised", args.envs)]
            print(f"round {index + 1}:")
            for name, num_envs in order if index % 2 == 0 else order[::-1]:
                runs[name].append(timed(checkpoint, args, num_envs))
                report(name, runs[name][-1])
    summarize(runs)


def summarize(runs: dict[str, list[Run]]) -> None:
    """Ratios sequential / vectorised: of each round's wall times, of the total wall time and
    of the time per agent step."""
    sequential, vectorised = runs["sequential"], runs["vectorised"]
    rounds = [s.seconds / v.seconds for s, v in zip(sequential, vectorised)]
    total = sum(r.seconds for r in sequential) / sum(r.seconds for r in vectorised)
    per_step = statistics.median(
        s.ms_per_step / v.ms_per_step for s, v in zip(sequential, vectorised)
    )
    print(
        f"speed-up (sequential / vectorised): {total:.2f}x in wall time "
        f"(rounds {', '.join(f'{r:.2f}' for r in rounds)}), {per_step:.2f}x per agent step "
        "(median of rounds)"
    )


if __name__ == "__main__":
    main()
