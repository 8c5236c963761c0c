"""The ``vin`` command line. Each command parses options and calls the library."""

from __future__ import annotations

import time
from enum import Enum
from pathlib import Path
from typing import Annotated, NoReturn

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from vin_doom.plans.plan import DEFAULT_UNITS_PER_M

app = typer.Typer(
    help="vin-doom: floor plans to ViZDoom navigation scenarios, and agents that learn them.",
    no_args_is_help=True,
    add_completion=False,
)
plans_app = typer.Typer(help="Floor-plan utilities.", no_args_is_help=True)
app.add_typer(plans_app, name="plans")

console = Console(stderr=True)

UnitsPerM = Annotated[
    float, typer.Option(help="Map units per metre for image plans.", min=8.0, max=512.0)
]
PxPerM = Annotated[
    float | None,
    typer.Option(help="Image pixels per metre; estimated from wall thickness when omitted."),
]


def _fail(message: str) -> NoReturn:
    """One ``error:`` line however long (no wrapping, no markup read into it), exit 1."""
    from rich.markup import escape

    console.print(f"[red]error:[/red] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(1)


@app.command("build-wads")
def build_wads(
    plans: Annotated[
        Path, typer.Argument(help="Folder of plans (images and .txt grids) or one plan.")
    ],
    out: Annotated[Path, typer.Option(help="Output folder for the scenarios.")] = Path("wads"),
    units_per_m: UnitsPerM = DEFAULT_UNITS_PER_M,
    px_per_m: PxPerM = None,
    jobs: Annotated[int, typer.Option(help="Parallel build processes (0 = one per core).")] = 0,
    view: Annotated[
        bool, typer.Option(help="Render the first-person half of each preview with ViZDoom.")
    ] = True,
) -> None:
    """Convert every floor plan in PLANS into wads/<scene>.wad, .cfg, .json and .png."""
    from vin_doom.build.scenes import BuildOptions, build_folder, find_plans

    if plans.is_dir():
        plan_files = find_plans(plans)
        if not plan_files:
            _fail(f"{plans}: no plan files (.png, .jpg, .txt, ...) in this folder")
    elif plans.is_file():
        plan_files = [plans]
    else:
        _fail(f"{plans}: no such file or folder")
    options = BuildOptions(units_per_m=units_per_m, px_per_m=px_per_m, first_person_preview=view)
    started = time.perf_counter()
    with Progress(
        TextColumn("[bold]building[/bold]"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.description}"),
        console=console,
        transient=True,
    ) as progress:
        task = progress.add_task("", total=len(plan_files))

        def report(result) -> None:
            progress.advance(task)
            progress.update(task, description=result.scene)
            for warning in result.warnings:
                progress.console.print(
                    f"[yellow]warning:[/yellow] {result.plan}: {warning}", highlight=False
                )
            if result.error:
                progress.console.print(f"[red]error:[/red] {result.error}", highlight=False)

        batch = build_folder(plan_files, out, options, jobs=jobs or None, on_result=report)
    elapsed = time.perf_counter() - started
    built = len(batch.results) - len(batch.failed)
    console.print(
        f"built {built} of {len(batch.results)} scene(s) into {out}/ in {elapsed:.1f} s"
        + (
            f"; aliases: {', '.join(f'{a}->{s}' for a, s in batch.aliases.items())}"
            if batch.aliases
            else ""
        ),
        highlight=False,
    )
    if batch.failed:
        raise typer.Exit(1)


@app.command()
def inspect(
    plan: Annotated[Path, typer.Argument(help="A floor-plan image or .txt grid.")],
    mask_out: Annotated[
        Path | None,
        typer.Option(
            help="Write the navigable mask here (PNG, plan resolution, white = navigable)."
        ),
    ] = None,
    units_per_m: UnitsPerM = DEFAULT_UNITS_PER_M,
    px_per_m: PxPerM = None,
) -> None:
    """Show what the converter understood of PLAN: scale, navigable area, pockets, goal."""
    from vin_doom.build.inspection import inspect_plan

    try:
        report = inspect_plan(plan, units_per_m=units_per_m, px_per_m=px_per_m, mask_out=mask_out)
    except Exception as error:  # PlanError and I/O errors alike end in one line
        _fail(f"{plan}: {error}")
    for line in report:
        typer.echo(line)


@app.command()
def play(
    scene: Annotated[str, typer.Option(help="Scene name (1bed, 4bed-07) or a .cfg path.")] = "1bed",
    agent: Annotated[str, typer.Option(help="Who plays: random or oracle.")] = "random",
    episodes: Annotated[int, typer.Option(help="Episodes to record.", min=1)] = 1,
    seed: Annotated[int, typer.Option(help="Seed of the first episode (then +1 each).")] = 0,
    out: Annotated[Path, typer.Option(help="Animation to write (.gif, or .mp4).")] = Path(
        "episode.gif"
    ),
    fps: Annotated[float, typer.Option(help="Frames per second of the animation.", min=1)] = 12,
) -> None:
    """Record AGENT's episodes in SCENE (first-person view beside the map) to an animation."""
    from vin_doom.build.scenes import build_missing
    from vin_doom.envs.env import VinEnv
    from vin_doom.envs.play import check_animation_path, make_agent, record_episodes, save_animation

    try:
        check_animation_path(out)
        build_missing(scene)
        env = VinEnv(scene, render_mode="rgb_array")
    except (ValueError, FileNotFoundError) as error:  # incl. SceneNotFoundError
        _fail(str(error))
    try:
        policy = make_agent(agent, env, seed)
        frames, stats = record_episodes(env, policy, episodes, seed)
    except ValueError as error:
        _fail(str(error))
    finally:
        env.close()
    for episode in stats:
        typer.echo(episode.summary())
    save_animation(frames, out, fps)
    console.print(f"wrote {len(frames)} frames to {out}", highlight=False)


@plans_app.command("generate")
def plans_generate(
    out: Annotated[Path, typer.Argument(help="Folder to write the plan images into.")] = Path(
        "plans"
    ),
    per_set: Annotated[int, typer.Option(help="Plans per bedroom count (1-4).", min=1)] = 20,
    seed: Annotated[int, typer.Option(help="Seed of the whole set.")] = 0,
) -> None:
    """Generate apartment floor plans, drawn like real-estate plans, 1-4 bedrooms."""
    from vin_doom.plans.generator import generate_plan_set

    paths = generate_plan_set(out, per_set=per_set, seed=seed)
    console.print(f"wrote {len(paths)} plans to {out}/", highlight=False)


class ModelName(str, Enum):
    a2c = "a2c"
    ts = "ts"
    ats = "ats"


@app.command()
def train(
    model: Annotated[ModelName, typer.Option(help="Agent: a2c, ts or ats.")] = ModelName.ats,
    scene: Annotated[str, typer.Option(help="Scene to train in (1bed, 4bed-07).")] = "1bed",
    frames: Annotated[
        int, typer.Option(help="Budget in game frames (agent steps x frame skip, all envs).", min=1)
    ] = 1_000_000,
    seed: Annotated[int, typer.Option(help="Seed of init, env resets and sampling.")] = 0,
    envs: Annotated[
        int, typer.Option(help="Parallel envs (spread over one worker per core).", min=1)
    ] = 2,
    steps: Annotated[
        int, typer.Option(help="n-step rollout per env and update (5: the A2C paper's).", min=1)
    ] = 20,
    lr: Annotated[float, typer.Option(help="Adam learning rate.")] = 7e-4,
    shaping: Annotated[
        float, typer.Option(help="Geodesic shaping weight (0: the paper's sparse reward).")
    ] = 1.0,
    out: Annotated[
        Path | None, typer.Option(help="Run folder (default runs/<model>-<scene>-s<seed>).")
    ] = None,
    resume: Annotated[bool, typer.Option(help="Continue the checkpoint in --out.")] = False,
    tutor: Annotated[
        Path | None, typer.Option(help="TS/ATS checkpoint whose tutor to load (ts/ats only).")
    ] = None,
    freeze_tutor: Annotated[bool, typer.Option(help="Keep the tutor fixed (ts/ats only).")] = False,
    checkpoint_every: Annotated[
        int, typer.Option(help="Updates between checkpoints (and env resets).", min=1)
    ] = 100,
    normalize_advantages: Annotated[
        bool, typer.Option(help="Standardise each update's advantages (mean 0, std 1).")
    ] = False,
    overlap: Annotated[
        bool,
        typer.Option(
            help="Update in a background thread while the next rollout is collected "
            "(the acting policy lags one update); --no-overlap: strictly synchronous A2C."
        ),
    ] = True,
    precision: Annotated[
        str,
        typer.Option(
            help="Convolutions in bf16 or fp32; auto: bf16 where the CPU has native bfloat16."
        ),
    ] = "auto",
) -> None:
    """Train an A2C, TS or ATS agent; checkpoint.pt and progress.csv go to --out."""
    from vin_doom.agents.a2c import A2CConfig
    from vin_doom.agents.a2c import train as run_training
    from vin_doom.agents.checkpoint import CheckpointError
    from vin_doom.build.scenes import build_missing

    config = A2CConfig(
        model=model.value,
        scene=scene,
        frames=frames,
        seed=seed,
        num_envs=envs,
        num_steps=steps,
        lr=lr,
        shaping=shaping,
        out=str(out) if out else None,
        tutor=str(tutor) if tutor else None,
        freeze_tutor=freeze_tutor,
        checkpoint_every=checkpoint_every,
        overlap=overlap,
        precision=precision,
        normalize_advantages=normalize_advantages,
    )
    try:
        build_missing(config.scene)  # once, before any env worker starts
        result = run_training(config, resume=resume)
    except (CheckpointError, ValueError, FileNotFoundError) as error:
        _fail(str(error))
    except KeyboardInterrupt:
        raise typer.Exit(130) from None
    console.print(
        f"trained {result.update} updates ({result.agent_steps} agent steps, "
        f"{result.game_frames} game frames) in {result.wall_time:.1f} s; "
        f"checkpoint {result.checkpoint}",
        highlight=False,
    )


@app.command("eval")
def eval_command(
    checkpoint: Annotated[
        Path | None,
        typer.Option(help="Checkpoint to evaluate (checkpoint.pt).", show_default=False),
    ] = None,
    scene: Annotated[
        str | None, typer.Option(help="Scene to evaluate in (default 1bed).", show_default=False)
    ] = None,
    scenes: Annotated[
        str | None,
        typer.Option(
            help="Scene set (4bed-1*, 1bed-01,1bed-02): a row per scene and all pooled.",
            show_default=False,
        ),
    ] = None,
    episodes: Annotated[
        int,
        typer.Option(help="Episodes, per scene with --scenes (seeds seed ... seed+n-1).", min=1),
    ] = 100,
    seed: Annotated[int, typer.Option(help="Seed of the first episode.")] = 0,
    greedy: Annotated[bool, typer.Option(help="Most probable action instead of sampling.")] = False,
    json_out: Annotated[
        Path | None,
        typer.Option("--json", help="Also write the result (per episode too) to this JSON file."),
    ] = None,
    transfer: Annotated[
        str | None,
        typer.Option(
            help="Transfer experiment SOURCE:TARGET (2bed:1bed, 2bed+3bed:4bed; several "
            "comma-separated): tutors trained in the source, the agents in the target.",
            show_default=False,
            rich_help_panel="Experiments",
        ),
    ] = None,
    paper: Annotated[
        bool,
        typer.Option(
            help="The four transfer pairs of the paper's Fig. 7.", rich_help_panel="Experiments"
        ),
    ] = False,
    scratch: Annotated[
        str | None,
        typer.Option(
            help="From-scratch experiment in these sets (1bed,2bed,3bed,4bed: Fig. 6).",
            show_default=False,
            rich_help_panel="Experiments",
        ),
    ] = None,
    frames: Annotated[
        int,
        typer.Option(help="Game frames per run.", min=1, rich_help_panel="Experiments"),
    ] = 500_000,
    tutor_frames: Annotated[
        int | None,
        typer.Option(
            help="Game frames per tutor run (default --frames).",
            min=1,
            show_default=False,
            rich_help_panel="Experiments",
        ),
    ] = None,
    seeds: Annotated[
        int, typer.Option(help="Seeds per model.", min=1, rich_help_panel="Experiments")
    ] = 3,
    models: Annotated[
        str, typer.Option(help="Models, comma-separated.", rich_help_panel="Experiments")
    ] = "a2c,ts,ats",
    envs: Annotated[
        int, typer.Option(help="Env workers per run.", min=1, rich_help_panel="Experiments")
    ] = 2,
    steps: Annotated[
        int, typer.Option(help="n-step rollout.", min=1, rich_help_panel="Experiments")
    ] = 20,
    jobs: Annotated[
        int, typer.Option(help="Runs at a time.", min=1, rich_help_panel="Experiments")
    ] = 1,
    threshold: Annotated[
        float,
        typer.Option(
            help="Success rate whose first crossing is reported (frames to threshold).",
            rich_help_panel="Experiments",
        ),
    ] = 0.5,
    freeze_tutor: Annotated[
        bool,
        typer.Option(help="Keep the tutors fixed in the target.", rich_help_panel="Experiments"),
    ] = False,
    runs: Annotated[
        Path, typer.Option(help="Folder of runs and cached tutors.", rich_help_panel="Experiments")
    ] = Path("runs"),
    out: Annotated[
        Path | None,
        typer.Option(
            help="Experiment folder (default runs/transfer-2bed-1bed, runs/scratch-...).",
            show_default=False,
            rich_help_panel="Experiments",
        ),
    ] = None,
) -> None:
    """Evaluate a checkpoint (success rate, SPL, reward and episode length with 95% CIs), or
    run the paper's experiments: --transfer, --paper, --scratch."""
    from vin_doom.agents.checkpoint import CheckpointError
    from vin_doom.agents.evaluate import (
        evaluate,
        evaluate_scenes,
        format_scene_table,
        format_table,
        to_json,
    )
    from vin_doom.build.scenes import build_missing
    from vin_doom.envs.scene import is_scene_set
    from vin_doom.files import write_atomic

    experiments = [
        name
        for name, given in (("--transfer", transfer), ("--paper", paper), ("--scratch", scratch))
        if given
    ]
    if len(experiments) > 1:
        _fail(f"{' and '.join(experiments)} exclude each other: run one experiment at a time")
    if experiments:
        if checkpoint is not None or scenes is not None:
            _fail(f"{experiments[0]} trains its own runs: drop --checkpoint and --scenes")
        from vin_doom.experiments.paper import PAPER_PAIRS, ExperimentConfig
        from vin_doom.experiments.paper import scratch as run_scratch
        from vin_doom.experiments.paper import transfer as run_transfer

        config = ExperimentConfig(
            frames=frames,
            tutor_frames=tutor_frames or frames,
            seeds=seeds,
            models=tuple(m.strip() for m in models.split(",") if m.strip()),
            num_envs=envs,
            num_steps=steps,
            freeze_tutor=freeze_tutor,
            threshold=threshold,
            eval_episodes=episodes,
            jobs=jobs,
            runs_dir=runs,
        )

        def say(message: str) -> None:
            console.print(message, highlight=False)

        try:
            if scratch:
                from vin_doom.experiments.paper import parse_sets

                folder = run_scratch(parse_sets(scratch), config, out, say=say)
            else:
                pairs = list(PAPER_PAIRS) if paper else [p.strip() for p in transfer.split(",")]
                folder = run_transfer(pairs, config, out, say=say)
        except (CheckpointError, ValueError, FileNotFoundError) as error:
            _fail(str(error))
        except KeyboardInterrupt:
            raise typer.Exit(130) from None
        typer.echo((folder / "summary.md").read_text())
        console.print(f"wrote {folder}/summary.md, summary.json, curves.png, success.png")
        return
    if checkpoint is None:
        _fail("give --checkpoint CKPT, or run an experiment with --transfer, --paper or --scratch")
    if scene is not None and scenes is not None:
        _fail("--scene and --scenes exclude each other: name one scene or one scene set")
    if scene is not None and is_scene_set(scene):
        _fail(f"--scene {scene!r} is a scene set; evaluate a set with --scenes")
    if json_out is not None and not json_out.parent.is_dir():
        _fail(f"--json {json_out}: no folder {json_out.parent}")  # before, not after, the work
    try:
        build_missing(scenes if scenes is not None else scene or "1bed")
        if scenes is not None:
            result = evaluate_scenes(checkpoint, scenes, episodes, seed, greedy=greedy)
        else:
            result = evaluate(checkpoint, scene or "1bed", episodes, seed, greedy=greedy)
    except (CheckpointError, ValueError, FileNotFoundError) as error:
        _fail(str(error))
    for line in (format_scene_table if scenes is not None else format_table)(result):
        typer.echo(line)
    if json_out is not None:
        try:
            write_atomic(json_out, to_json(result))
        except OSError as error:
            _fail(f"--json {json_out}: {error}")
        console.print(f"wrote {json_out}", highlight=False)


if __name__ == "__main__":
    app()
