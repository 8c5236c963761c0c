"""``vin eval``: evaluate a checkpoint in a scene or a scene set, or run an experiment.

The experiments' options are fields of `ExperimentConfig` and of the `A2CConfig` it holds
for every run (`EXPERIMENT`, `TRAINING`).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from vin_doom.agents.config import A2CConfig
from vin_doom.agents.evaluate import DEFAULT_EVAL_ENVS
from vin_doom.experiments.config import EVAL_EPISODES, EXECUTORS, ExperimentConfig
from vin_doom.plans.sets import SETS
from vin_doom.signals import terminate_as_interrupt

from .common import check_output, fail, one_line_errors, say, start_env_server
from .settings import Settings, help_of, opt, with_settings
from .train import OPTIONS

PANEL = "Experiments"
DEFAULTS = ExperimentConfig()
#: ``--models`` and ``--thresholds`` as typed: comma-separated.
MODELS = ",".join(DEFAULTS.models)
THRESHOLDS = ",".join(f"{t:g}" for t in DEFAULTS.thresholds)
#: The training settings an experiment's runs share that ``vin eval`` sets (and ``--envs``,
#: `Envs`, which serves the evaluation of a checkpoint too).
TRAINING = Settings(
    A2CConfig,
    OPTIONS,
    fields=("frames", "algo", "num_steps", "shaping", "freeze_tutor", "checkpoint_every"),
    defaults=DEFAULTS.train,
    panel=PANEL,
)
EXPERIMENT = Settings(
    ExperimentConfig,
    {
        "tutor_frames": opt(min=1, show_default=False),
        "seeds": opt(min=1),
        "jobs": opt(min=1),
        "executor": opt(choices=EXECUTORS),
        "ray_address": opt(show_default=False),
        "runs_dir": opt("--runs"),
    },
    fields=("tutor_frames", "seeds", "jobs", "executor", "ray_address", "runs_dir"),
    panel=PANEL,
)
Experiment = functools.partial(typer.Option, show_default=False, rich_help_panel=PANEL)
Checkpoint = Annotated[
    Path | None, typer.Option(help="Checkpoint to evaluate (checkpoint.pt).", show_default=False)
]
Scene = Annotated[
    str | None,
    typer.Option(
        help="Scene to evaluate in (default: the scene or scene set the checkpoint trained in).",
        show_default=False,
    ),
]
Scenes = Annotated[
    str | None,
    typer.Option(
        help="Scene set (4bed-1*, 1bed-01,1bed-02): a row per scene and all pooled.",
        show_default=False,
    ),
]
Episodes = Annotated[
    int,
    typer.Option(
        help="Episodes, per scene with --scenes (seeds seed ... seed+n-1); with an experiment, "
        "per run after training.",
        min=1,
    ),
]
Seed = Annotated[int, typer.Option(help="Seed of the first episode.")]
Greedy = Annotated[bool, typer.Option(help="Most probable action instead of sampling.")]
Envs = Annotated[
    int | None,
    typer.Option(
        "--envs",
        help=f"Envs side by side. With --checkpoint: the episodes run N at a time (default "
        f"{DEFAULT_EVAL_ENVS}) over one worker process per core, a batched forward pass per "
        "step, episode i from seed+i as with 1 (one env in this process, one episode after "
        "another). Training an experiment's runs: " + help_of(A2CConfig, "num_envs"),
        min=1,
        show_default=False,
    ),
]
Obstacles = Annotated[
    int | None,
    typer.Option(
        help="Green towers placed at random in each episode (default: as the checkpoint "
        "trained; an experiment's runs train and evaluate with them).",
        min=0,
        show_default=False,
    ),
]
JsonOut = Annotated[
    Path | None,
    typer.Option("--json", help="Also write the result (per episode too) to this JSON file."),
]
Transfer = Annotated[
    str | None,
    Experiment(
        help="Transfer experiment SOURCE:TARGET (2bed:1bed, 2bed+3bed:4bed; several "
        "comma-separated): tutors trained in the source, the agents in the target."
    ),
]
Paper = Annotated[bool, Experiment(help="The four transfer pairs of the paper's Fig. 7.")]
Scratch = Annotated[
    str | None,
    Experiment(help=f"From-scratch experiment in these sets ({','.join(SETS)}: Fig. 6)."),
]
Models = Annotated[str, Experiment(help=help_of(ExperimentConfig, "models"), show_default=True)]
Thresholds = Annotated[
    str, Experiment(help=help_of(ExperimentConfig, "thresholds"), show_default=True)
]
Out = Annotated[
    Path | None,
    Experiment(help="Experiment folder (default runs/transfer-2bed-1bed, runs/scratch-...)."),
]


@with_settings(TRAINING, EXPERIMENT, after="thresholds")
def eval_command(
    checkpoint: Checkpoint = None,
    scene: Scene = None,
    scenes: Scenes = None,
    episodes: Episodes = EVAL_EPISODES,
    seed: Seed = 0,
    greedy: Greedy = False,
    envs: Envs = None,
    obstacles: Obstacles = None,
    json_out: JsonOut = None,
    transfer: Transfer = None,
    paper: Paper = False,
    scratch: Scratch = None,
    models: Models = MODELS,
    thresholds: Thresholds = THRESHOLDS,
    out: Out = None,
    **settings: Any,
) -> None:
    """Evaluate a checkpoint (success rate, SPL, reward and episode length with 95% CIs), or
    run the paper's experiments: --transfer, --paper, --scratch."""
    experiments = [
        name
        for name, given in (("--transfer", transfer), ("--paper", paper), ("--scratch", scratch))
        if given
    ]
    if len(experiments) > 1:
        fail(f"{' and '.join(experiments)} exclude each other: run one experiment at a time")
    if experiments:
        if checkpoint is not None or scenes is not None:
            fail(f"{experiments[0]} trains its own runs: drop --checkpoint and --scenes")
        train = dataclasses.replace(DEFAULTS.train, **TRAINING.values(settings))
        if envs is not None:
            train = dataclasses.replace(train, num_envs=envs)
        if obstacles is not None:
            train = dataclasses.replace(train, obstacles=obstacles)
        config = ExperimentConfig(
            train=train,
            models=tuple(m.strip() for m in models.split(",") if m.strip()),
            thresholds=_rates("--thresholds", thresholds),
            eval_episodes=episodes,
            **EXPERIMENT.values(settings),
        )
        run_experiment(transfer, paper, scratch, config, out)
    elif checkpoint is None:
        fail("give --checkpoint CKPT, or run an experiment with --transfer, --paper or --scratch")
    elif scene is not None and scenes is not None:
        fail("--scene and --scenes exclude each other: name one scene or one scene set")
    else:
        envs = envs or DEFAULT_EVAL_ENVS
        check_output("--json", json_out)  # before any work, reading the checkpoint too
        if scene is None and scenes is None:
            scene, scenes = _trained_in(checkpoint)
        if scenes is not None:
            evaluate_scene_set(
                checkpoint, scenes, episodes, seed, greedy, json_out, envs, obstacles
            )
        else:
            evaluate_checkpoint(
                checkpoint, scene, episodes, seed, greedy, json_out, envs, obstacles
            )


def _trained_in(checkpoint: Path) -> tuple[str | None, str | None]:
    """(scene, None) or (None, scene set): where the checkpoint trained, the default place
    to evaluate it (a 4bed agent scored in 1bed says little)."""
    from vin_doom.agents.checkpoint import CheckpointError, load_checkpoint
    from vin_doom.envs.scene import is_scene_set

    with one_line_errors(CheckpointError):
        scene = str(load_checkpoint(checkpoint)["config"]["scene"])
    return (None, scene) if is_scene_set(scene) else (scene, None)


def evaluate_checkpoint(
    checkpoint: Path,
    scene: str,
    episodes: int,
    seed: int,
    greedy: bool,
    json_out: Path | None,
    envs: int = DEFAULT_EVAL_ENVS,
    obstacles: int | None = None,
) -> None:
    """``--checkpoint [--scene]``: the metrics of ``episodes`` episodes in one scene, ``envs``
    at a time, with ``obstacles`` towers (None: the checkpoint's)."""
    from vin_doom.agents.evaluate import evaluate, format_table
    from vin_doom.envs.scene import is_scene_set

    if is_scene_set(scene):
        fail(f"--scene {scene!r} is a scene set; evaluate a set with --scenes")
    run = functools.partial(
        evaluate, checkpoint, scene, episodes, seed, greedy=greedy, num_envs=envs,
        obstacles=obstacles,
    )  # fmt: skip
    _evaluate(scene, run, format_table, json_out)


def evaluate_scene_set(
    checkpoint: Path,
    scenes: str,
    episodes: int,
    seed: int,
    greedy: bool,
    json_out: Path | None,
    envs: int = DEFAULT_EVAL_ENVS,
    obstacles: int | None = None,
) -> None:
    """``--checkpoint --scenes``: a row per scene of the set, and one of them all pooled."""
    from vin_doom.agents.evaluate import evaluate_scenes, format_scene_table

    run = functools.partial(
        evaluate_scenes, checkpoint, scenes, episodes, seed, greedy=greedy, num_envs=envs,
        obstacles=obstacles,
    )  # fmt: skip
    _evaluate(scenes, run, format_scene_table, json_out)


def run_experiment(
    transfer: str | None,
    paper: bool,
    scratch: str | None,
    config: ExperimentConfig,
    out: Path | None,
) -> None:
    """``--transfer``, ``--paper`` or ``--scratch``: train (or reuse) and evaluate every run,
    then print the summary."""
    from vin_doom.agents.checkpoint import CheckpointError
    from vin_doom.envs.vector import preload_worker_modules
    from vin_doom.experiments import paper as experiments
    from vin_doom.experiments.executors import ExecutorError
    from vin_doom.files import LockedError

    check_output("--out", out, folder=True)
    check_output("--runs", config.runs_dir, folder=True)
    # Every run of the experiment starts a vector env. Not `start_env_server`: the runs'
    # own processes come from the fork server too, and they stop on Ctrl-C.
    preload_worker_modules()
    # LockedError: another process trains one of the runs (a tutor two experiments share);
    # ExecutorError: Ray is not installed or not reachable.
    outputs = {"--out": out, "--runs": config.runs_dir}
    errors = (CheckpointError, LockedError, ExecutorError)
    # Ctrl-C or SIGTERM: each run in flight checkpoints (and says so); the same command
    # resumes them and reuses the finished ones.
    with (
        one_line_errors(*errors, outputs=outputs, interrupted=_resumable),
        terminate_as_interrupt(),
    ):
        if scratch:
            folder = experiments.scratch(experiments.parse_sets(scratch), config, out, say=say)
        else:
            pairs = (
                list(experiments.PAPER_PAIRS)
                if paper
                else [pair.strip() for pair in (transfer or "").split(",")]
            )
            folder = experiments.transfer(pairs, config, out, say=say)
    typer.echo((folder / "summary.md").read_text())
    say(f"wrote {folder}/summary.md, summary.json, curves.png, success.png")


def _rates(option: str, typed: str) -> tuple[float, ...]:
    """``0.5,0.8`` as numbers; a one-line error for anything else."""
    try:
        return tuple(float(t) for t in typed.split(",") if t.strip())
    except ValueError:
        fail(f"{option} {typed!r}: give success rates separated by commas, such as 0.5,0.8")


def _resumable() -> str:
    return "run the same command again to resume the runs and reuse the finished ones"


def _evaluate(
    scenes: str,
    run: Callable[[], dict[str, Any]],
    table: Callable[[dict[str, Any]], list[str]],
    json_out: Path | None,
) -> None:
    """Build what ``scenes`` lacks, ``run`` the evaluation, print its ``table``, write JSON
    (to ``json_out``, which `eval_command` checked before any work)."""
    from vin_doom.agents.checkpoint import CheckpointError
    from vin_doom.agents.evaluate import to_json
    from vin_doom.build.scenes import build_missing
    from vin_doom.files import write_atomic

    with one_line_errors(CheckpointError):
        start_env_server()  # the episodes run on vector envs, one per scene
        build_missing(scenes)  # once, before any episode
        result = run()
    for line in table(result):
        typer.echo(line)
    if json_out is not None:
        with one_line_errors(prefix=f"--json {json_out}: ", outputs={"--json": json_out}):
            write_atomic(json_out, to_json(result))
        say(f"wrote {json_out}")
