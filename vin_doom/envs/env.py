"""The VIN navigation task as a Gymnasium environment.

A thin shell over a built scene: the engine runs the scene's stock ``.cfg``;
this class adds what the paper's task needs and the engine does not know:
uniform random starts (teleport), success, geodesic distance, SPL, shaping,
and observations as a ``Dict``. The `DoomGame` is started lazily on the first
``reset`` so that each vector-env worker owns its own engine, and ViZDoom is imported
only then: making, wrapping or vectorising envs does not load it. `VinEnv.episode` is
the episode under way as a value (`vin_doom.envs.episode.Episode`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from scipy import ndimage

from vin_doom.doom.engine import Engine, EngineCrashedError
from vin_doom.doom.rewards import EPISODE_TIMEOUT_TICS, REWARD_PRESETS
from vin_doom.doom.scenario import BUTTONS
from vin_doom.envs.episode import Episode, Point
from vin_doom.envs.scene import Scene, load_scene
from vin_doom.plans.sets import DEFAULT_SCENE
from vin_doom.world.grid import NavGrid, geodesic_distance
from vin_doom.world.obstacles import OBSTACLE_THING, blocked_grid, place_obstacles, touching
from vin_doom.world.placement import GOAL_RADIUS, MIN_START_GOAL_DISTANCE, START_CLEARANCE

if TYPE_CHECKING:
    import vizdoom as vzd

    from vin_doom.envs.render import EpisodeRenderer

OBSERVATIONS = ("rgb", "depth", "labels", "pose", "automap", "pointgoal")
DEFAULT_OBSERVATIONS = ("rgb", "depth", "labels", "pose")
#: Semantic classes of the ``labels`` observation.
LABEL_WALL, LABEL_FLOOR, LABEL_GOAL, LABEL_OTHER, LABEL_OBSTACLE = 0, 1, 2, 3, 4
GOAL_THING = "TallRedColumn"
#: Buffer sizes (width, height) the env offers, each one of ViZDoom's screen resolutions.
RESOLUTIONS = ((160, 120), (320, 240), (640, 480))
_LABEL_TABLE = np.full(256, LABEL_OTHER, np.uint8)
_LABEL_TABLE[LABEL_WALL], _LABEL_TABLE[LABEL_FLOOR] = LABEL_WALL, LABEL_FLOOR
_THING_LABELS = {GOAL_THING: LABEL_GOAL, OBSTACLE_THING: LABEL_OBSTACLE}
#: ``paper``: the goal fixed per scene, random start, the episode ends on arrival.
#: ``authors``: the released task: random goal each episode, +reward and a teleport
#: to a new random start on each arrival, the episode runs to its timeout.
TASKS = ("paper", "authors")
#: Clearance of a run-time goal: room for the pillar and for the player behind it.
AUTHORS_GOAL_CLEARANCE = 64
#: ZDoom's summon puts the new actor this far in front of the player.
SUMMON_DISTANCE = 48


def screen_resolution(resolution: tuple[int, int]) -> vzd.ScreenResolution:
    """ViZDoom's enum for one of `RESOLUTIONS` (imports ViZDoom)."""
    import vizdoom as vzd

    width, height = resolution
    return getattr(vzd.ScreenResolution, f"RES_{width}X{height}")


def _engine_errors() -> tuple[type[Exception], ...]:
    """ViZDoom's exceptions for an engine that exited or stopped answering."""
    import vizdoom as vzd

    return (
        vzd.ViZDoomUnexpectedExitException,
        vzd.ViZDoomIsNotRunningException,
        vzd.ViZDoomErrorException,
    )


class VinEnv(gym.Env):
    """Navigate to the red pillar in a VIN apartment.

    Parameters
    ----------
    scene: a scene name (``"1bed"``, the default; ``"4bed-07"``) or a path to its ``.cfg``.
    task: ``"paper"`` (default) or ``"authors"``, see `TASKS`.
    frame_skip: tics per step (the action is repeated).
    resolution: (width, height) of the buffers; 160x120 (fast) to 640x480 (paper).
    observations: subset of ``rgb``, ``depth``, ``labels``, ``pose``, ``automap``,
        ``pointgoal`` (the goal from the player: straight-line distance in map units and
        bearing in radians, counter-clockwise from the heading; Habitat's GPS+compass).
    min_start_distance: geodesic map units between a random start and the goal.
    start_share: starts are drawn from this share (0, 1] of the start cells, those nearest
        the goal by geodesic distance; 1 (default): every start cell. A start-distance
        curriculum's knob (`set_start_share`; `vin_doom.agents.curriculum`).
    obstacles: green towers (`vin_doom.world.obstacles`) placed at random each episode,
        never cutting the goal off; the geodesic distance, the starts and SPL go round them.
    rewards: the preset (`REWARD_PRESETS`) of the three rewards below, each of which an
        explicit value overrides.
    success_reward, living_reward: reward on arrival, and per tic elsewhere.
    hit_penalty: reward of each step that walks into an obstacle (``info["hits"]``
        counts them): a forward step that ends touching one; passing by is no hit.
    shaping: weight of the potential-based geodesic shaping term (0 = sparse).
    shaping_gamma: the shaping's discount; 1 (default) makes it the plain decrease of the
        geodesic distance, which sums over an episode to ``c * (d_start - d_end) / 128``.
    max_episode_steps: truncation; default the authors' timeout, `EPISODE_TIMEOUT_TICS`.

    The default rewards and timeout, and the actions (`BUTTONS`: 0 forward, 1 turn left,
    2 turn right), are those the scene's ``.cfg`` is written with (`vin_doom.doom.scenario`).
    `episode` shows the episode under way; `engine` is the running ViZDoom.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 35 // 4}

    def __init__(
        self,
        scene: str | Path = DEFAULT_SCENE,
        *,
        task: str = "paper",
        frame_skip: int = 4,
        resolution: tuple[int, int] = (160, 120),
        observations: Sequence[str] = DEFAULT_OBSERVATIONS,
        min_start_distance: float = MIN_START_GOAL_DISTANCE,
        start_share: float = 1.0,
        obstacles: int = 0,
        rewards: str = "paper",
        success_reward: float | None = None,
        living_reward: float | None = None,
        hit_penalty: float | None = None,
        shaping: float = 0.0,
        shaping_gamma: float = 1.0,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        wads_dir: Path | None = None,
    ) -> None:
        unknown = set(observations) - set(OBSERVATIONS)
        if unknown or not observations:
            raise ValueError(f"observations must be a non-empty subset of {OBSERVATIONS}")
        if tuple(resolution) not in RESOLUTIONS:
            raise ValueError(f"resolution must be one of {sorted(RESOLUTIONS)}")
        if frame_skip < 1:
            raise ValueError("frame_skip must be >= 1")
        if task not in TASKS:
            raise ValueError(f"task must be one of {TASKS}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        if rewards not in REWARD_PRESETS:
            raise ValueError(f"rewards must be one of {tuple(REWARD_PRESETS)}")
        if obstacles < 0:
            raise ValueError(f"obstacles must be >= 0, got {obstacles}")
        self.scene: Scene = load_scene(scene, wads_dir=wads_dir)
        self.task = task
        self.min_start_distance = min_start_distance
        self.set_start_share(start_share)
        self.frame_skip = frame_skip
        self.resolution = tuple(resolution)
        self.observation_keys = tuple(observations)
        self.obstacles = int(obstacles)
        preset = REWARD_PRESETS[rewards]
        self.success_reward = preset["success_reward"] if success_reward is None else success_reward
        self.living_reward = preset["living_reward"] if living_reward is None else living_reward
        self.hit_penalty = preset["hit_penalty"] if hit_penalty is None else hit_penalty
        self.shaping = shaping
        self.shaping_gamma = shaping_gamma
        if max_episode_steps is not None and max_episode_steps < 1:
            raise ValueError(
                f"max_episode_steps must be >= 1 (None: the authors' {EPISODE_TIMEOUT_TICS} tics)"
            )
        self.max_episode_steps = max_episode_steps or math.ceil(EPISODE_TIMEOUT_TICS / frame_skip)
        self.render_mode = render_mode

        # A scene built with obstacles has them in its map: walls for every distance.
        built = tuple((float(x), float(y)) for x, y in self.scene.info.placement.obstacles)
        grid = self._scene_grid = blocked_grid(self.scene.info.grid, built)
        self._built_obstacles = self._obstacle_points = built
        self._set_goal(self.scene.info.placement.goal, grid)
        if task == "authors":
            if not self.scene.goal_free_wad.is_file():
                raise FileNotFoundError(
                    f"{self.scene.goal_free_wad}: missing (the authors task's goal-free map); "
                    "rebuild the scene with `vin build-wads`"
                )
            self._goal_cells = np.argwhere(grid.box_clearance() >= AUTHORS_GOAL_CLEARANCE)

        self.action_space = spaces.Discrete(len(BUTTONS))
        all_spaces = observation_spaces(grid, self.resolution)
        self.observation_space = spaces.Dict({k: all_spaces[k] for k in self.observation_keys})
        self._engine: Engine | None = None
        self._renderer: EpisodeRenderer | None = None
        self._buttons = np.eye(len(BUTTONS), dtype=np.int32).tolist()
        self._last_obs: dict[str, np.ndarray] | None = None
        self._reset_episode_stats()

    # -- public state -----------------------------------------------------------

    @property
    def episode(self) -> Episode:
        """The episode under way, as a snapshot; before the first reset an empty one
        at the scene's goal."""
        pose = None if self._pose is None else tuple(self._pose.tolist())
        return Episode(
            goal=(float(self._goal[0]), float(self._goal[1])),
            pose=pose,
            path=tuple(self._path),
            steps=self._steps,
            arrivals=self._arrivals,
            terminated=self._terminated,
            path_length=self._path_length,
            start_distance=self._start_distance,
            distance_to_goal=0.0 if self._terminated else self._current_distance,
            obstacles=self._obstacle_points,
            hits=self._hits,
        )

    @property
    def engine(self) -> Engine | None:
        """The running engine: None before the first reset, after a crash and after close."""
        return self._engine

    # -- engine ---------------------------------------------------------------

    def _configure(self, game: vzd.DoomGame) -> None:
        import vizdoom as vzd

        game.set_screen_resolution(screen_resolution(self.resolution))
        game.set_screen_format(vzd.ScreenFormat.RGB24)
        game.set_depth_buffer_enabled("depth" in self.observation_keys)
        # Off unless observed: the labels buffer slows the engine down markedly.
        game.set_labels_buffer_enabled("labels" in self.observation_keys)
        game.set_automap_buffer_enabled("automap" in self.observation_keys)
        if "automap" in self.observation_keys:
            game.set_automap_mode(vzd.AutomapMode.OBJECTS)
            game.set_automap_rotate(False)
        game.set_available_game_variables(
            [vzd.GameVariable.POSITION_X, vzd.GameVariable.POSITION_Y, vzd.GameVariable.ANGLE]
        )
        game.set_episode_timeout(0)  # the env truncates, in agent steps
        # Things summoned at run time (the authors' goal, obstacles) are read back from it.
        game.set_objects_info_enabled(self.task == "authors" or self.obstacles > 0)
        game.add_game_args("+sv_cheats 1")  # allows `warp`, the teleport to the start
        if self.task == "authors":  # the goal is summoned at run time
            game.set_doom_scenario_path(str(self.scene.goal_free_wad))

    def _start_engine(self) -> Engine:
        if self._engine is not None and not self._engine.alive():
            self._engine.close()  # crashed or killed: start a fresh one
            self._engine = None
        if self._engine is None:
            self._engine = Engine(self.scene.config, configure=self._configure)
        return self._engine

    def _set_goal(self, goal: tuple[float, float], grid: NavGrid) -> None:
        """Goal position, its distance field over ``grid`` (the scene's, or the scene's with
        this episode's obstacles), and the start cells far enough from it."""
        self._goal = goal
        self._grid = grid
        self._start_room = grid.box_clearance() >= START_CLEARANCE
        reachable = self._grid.reachable()
        goal_cell = self._grid.cell_at(*goal)
        reachable[goal_cell] = True
        self._distance = geodesic_distance(reachable, goal_cell, self._grid.cell)
        finite = np.isfinite(self._distance)
        # The player's centre can sit in a cell the clearance test rejected (it slid along a
        # wall, or the grid's 8-unit quantisation): such a cell reads its nearest finite
        # neighbour, so the distance (and the shaping reward) is never inf.
        _, nearest = ndimage.distance_transform_edt(~finite, return_indices=True)
        self._distance_everywhere = self._distance[tuple(nearest)]
        far = self._start_room & (self._distance >= self.min_start_distance)
        self._start_cells = np.argwhere(far & finite)
        if len(self._start_cells) == 0:
            raise ValueError(f"no start cell {self.min_start_distance} units from the goal")
        self._nearest_first: np.ndarray | None = None  # sorted when a start share needs it

    def set_start_share(self, share: float) -> None:
        """Draw the next starts from the ``share`` of the start cells nearest the goal."""
        if not 0 < share <= 1:
            raise ValueError(f"start_share must be in (0, 1], got {share}")
        self.start_share = float(share)

    def _random_start(self) -> tuple[float, float]:
        cells = len(self._start_cells)
        if self.start_share < 1:  # the nearest ones; a share of 1 draws as it always has
            if self._nearest_first is None:
                nearness = self._distance[tuple(self._start_cells.T)]
                self._nearest_first = np.argsort(nearness, kind="stable")
            near = max(1, math.ceil(self.start_share * cells))
            index = self._nearest_first[self.np_random.integers(near)]
        else:
            index = self.np_random.integers(cells)
        row, col = self._start_cells[index]
        x, y = self._grid.cell_centre(row, col)
        jitter = self._grid.cell / 2 - 1
        x += float(self.np_random.uniform(-jitter, jitter))
        y += float(self.np_random.uniform(-jitter, jitter))
        return x, y

    def _place_goal(self, game: vzd.DoomGame) -> tuple[float, float]:
        """Summon the pillar at a random roomy cell of the scene."""
        row, col = self._goal_cells[self.np_random.integers(len(self._goal_cells))]
        return _summon(game, GOAL_THING, self._scene_grid.cell_centre(row, col))

    def _place_obstacles(self, game: vzd.DoomGame) -> None:
        """This episode's towers (`place_obstacles`, from the env's generator) summoned into
        the engine, and the grid with them as walls for the distances and the starts."""
        grid = self._scene_grid
        points = place_obstacles(grid, self._goal, self.obstacles, self.np_random)
        summoned = tuple(_summon(game, OBSTACLE_THING, p) for p in points)
        self._obstacle_points = self._built_obstacles + summoned
        self._set_goal(self._goal, blocked_grid(grid, summoned))

    def _engine_call(self, call):
        """Run an engine call; a dead engine becomes one clear error, not a hang."""
        try:
            return call(self._engine.game)
        except _engine_errors() as error:  # evaluated only once something was raised
            pid = self._engine.pid
            self._engine.close()
            self._engine = None
            self._pose = None
            raise EngineCrashedError(
                f"the ViZDoom engine (pid {pid}) exited during the episode ({error}); "
                "reset() starts a new one"
            ) from None

    # -- gymnasium API ----------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        self._start_engine()
        engine_seed = int(self.np_random.integers(0, 2**31 - 1))

        def start_episode(game: vzd.DoomGame) -> vzd.GameState:
            game.set_seed(engine_seed)
            game.new_episode()  # deathmatch spawn: a random one of the map's start headings
            if self.task == "authors":
                self._set_goal(self._place_goal(game), self._scene_grid)
            if self.obstacles:
                self._place_obstacles(game)
            x, y = self._random_start()
            game.send_game_command(f"warp {x:.1f} {y:.1f}")
            game.advance_action(1)
            return game.get_state()

        self._reset_episode_stats()
        obs = self._observe(self._engine_call(start_episode))
        px, py = self._pose[:2]
        self._start_distance = self._current_distance = self._geodesic(px, py)
        self._path = [self._position()]
        return obs, self._info(terminal=False)

    def step(
        self, action: int | np.integer | np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if isinstance(action, np.ndarray) and action.shape == () and action.dtype.kind in "iu":
            action = int(action)
        if not (isinstance(action, (int, np.integer)) and 0 <= action < len(BUTTONS)):
            raise ValueError(
                f"invalid action {action!r}; expected 0 (forward), 1 (left), 2 (right)"
            )
        if self._engine is None or self._pose is None:
            raise RuntimeError("call reset() before step()")
        previous = self._current_distance
        buttons = self._buttons[int(action)]

        def act(game: vzd.DoomGame) -> tuple[bool, vzd.GameState | None]:
            game.make_action(buttons, self.frame_skip)
            finished = game.is_episode_finished()
            return finished, None if finished else game.get_state()

        finished, state = self._engine_call(act)
        self._steps += 1
        reward = self.living_reward * self.frame_skip
        if finished:
            # The map's exit ring around the goal ended the map: arrival.
            self._terminated = True
            reward += self.success_reward
            # The engine has no state after the exit: the pose becomes where the walk from
            # the last pose (the path's last point) crossed the ring.
            self._pose[:2] = self._ring_point(*self._pose[:2])
            obs = self._terminal_observation()
            now = 0.0
            self._walk_to(self._position())
        else:
            obs = self._observe(state)
            now = self._geodesic(*self._pose[:2])
            self._walk_to(self._position())
            if self.task == "authors" and math.dist(self._pose[:2], self._goal) < GOAL_RADIUS:
                # The authors' task: +reward, teleport to a new start, carry on.
                reward += self.success_reward
                self._arrivals += 1
                obs = self._observe(self._engine_call(self._teleport))
                now = self._geodesic(*self._pose[:2])
                self._path.append(self._position())  # a teleport: no distance walked
        self._current_distance = now
        walked = action == 0 and not finished  # action 0 is forward (`BUTTONS`)
        if walked and self._obstacle_points and touching(self._position(), self._obstacle_points):
            self._hits += 1
            reward += self.hit_penalty
        if self.shaping:
            potential = -self.shaping * np.array([previous, now]) / (GOAL_RADIUS * 2)
            reward += self.shaping_gamma * potential[1] - potential[0]
        terminated = finished
        truncated = not finished and self._steps >= self.max_episode_steps
        return obs, float(reward), terminated, truncated, self._info(terminated or truncated)

    def _teleport(self, game: vzd.DoomGame) -> vzd.GameState:
        x, y = self._random_start()
        game.send_game_command(f"warp {x:.1f} {y:.1f}")
        game.advance_action(1)
        return game.get_state()

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:  # drawing needs Pillow: only when rendering
            from vin_doom.envs.render import EpisodeRenderer

            self._renderer = EpisodeRenderer(self.scene)
        view = self._last_obs["rgb"] if self._last_obs and "rgb" in self._last_obs else None
        return self._renderer.frame(self.episode, view, frame_skip=self.frame_skip)

    def close(self) -> None:
        if self._engine is not None:
            self._engine.close()
            self._engine = None

    # -- internals --------------------------------------------------------------

    def _reset_episode_stats(self) -> None:
        self._steps = 0
        self._hits = 0
        self._arrivals = 0
        self._terminated = False
        self._path_length = 0.0
        self._pose: np.ndarray | None = None
        self._path: list[Point] = []
        self._start_distance = float("nan")
        self._current_distance = float("nan")

    def _geodesic(self, x: float, y: float) -> float:
        row, col = self._grid.cell_at(x, y)
        row = min(max(row, 0), self._grid.shape[0] - 1)
        col = min(max(col, 0), self._grid.shape[1] - 1)
        return float(self._distance_everywhere[row, col])

    def _ring_point(self, x: float, y: float) -> tuple[float, float]:
        """Where the walk from (x, y) towards the goal meets the success ring."""
        gx, gy = self._goal
        distance = math.dist((x, y), (gx, gy))
        if distance <= GOAL_RADIUS:
            return (x, y)
        scale = GOAL_RADIUS / distance
        return (gx + (x - gx) * scale, gy + (y - gy) * scale)

    def _position(self) -> Point:
        return float(self._pose[0]), float(self._pose[1])

    def _walk_to(self, point: Point) -> None:
        if self._path:
            self._path_length += math.dist(self._path[-1], point)
        self._path.append(point)

    def _observe(self, state: vzd.GameState) -> dict[str, np.ndarray]:
        x, y, angle = state.game_variables[:3]
        self._pose = np.array([x, y, math.radians(angle % 360.0)], np.float32)
        obs: dict[str, np.ndarray] = {}
        if "rgb" in self.observation_keys:
            obs["rgb"] = np.ascontiguousarray(state.screen_buffer)
        if "depth" in self.observation_keys:
            obs["depth"] = np.ascontiguousarray(state.depth_buffer)
        if "labels" in self.observation_keys:
            obs["labels"] = self._semantic_labels(state)
        if "pose" in self.observation_keys:
            obs["pose"] = self._pose.copy()
        if "automap" in self.observation_keys:
            obs["automap"] = np.ascontiguousarray(state.automap_buffer)
        if "pointgoal" in self.observation_keys:
            obs["pointgoal"] = pointgoal(self._pose, self._goal)
        self._last_obs = obs
        return obs

    @staticmethod
    def _semantic_labels(state: vzd.GameState) -> np.ndarray:
        """ViZDoom's labels buffer as classes: 0 wall, 1 floor/ceiling, 2 goal, 3 other,
        4 obstacle.

        One table lookup per pixel: the engine numbers walls 0, floor and ceiling 1
        and each visible object from 2 up.
        """
        table = _LABEL_TABLE.copy()
        for label in state.labels:
            if label.object_name in _THING_LABELS:
                table[label.value] = _THING_LABELS[label.object_name]
        return table[state.labels_buffer]

    def _terminal_observation(self) -> dict[str, np.ndarray]:
        """The episode is over (the engine has no state): zeros, and the pose where the
        success ring was crossed."""
        obs = {
            k: np.zeros(self.observation_space[k].shape, self.observation_space[k].dtype)
            for k in self.observation_keys
        }
        if "pose" in obs:
            obs["pose"] = self._pose.copy()
        if "pointgoal" in obs:
            obs["pointgoal"] = pointgoal(self._pose, self._goal)
        return obs

    def _info(self, terminal: bool) -> dict[str, Any]:
        episode = self.episode
        info = {
            "distance_to_goal": episode.distance_to_goal,
            "success": episode.success,
            "path_length": episode.path_length,
            "start_distance": episode.start_distance,
            "steps": episode.steps,
            "arrivals": episode.arrivals,
            "tics": episode.steps * self.frame_skip,
            "hits": episode.hits,
        }
        if terminal and self.task == "paper":  # SPL has no meaning for several goals
            shortest = episode.start_distance - GOAL_RADIUS  # to the success ring, not the centre
            info["spl"] = spl(episode.terminated, shortest, episode.path_length)
        return info


def observation_spaces(grid: NavGrid, resolution: tuple[int, int]) -> dict[str, spaces.Box]:
    """The space of each of `OBSERVATIONS` for a scene's grid and a buffer size."""
    width, height = resolution
    extent = float(max(grid.shape) * grid.cell)
    return {
        "rgb": spaces.Box(0, 255, (height, width, 3), np.uint8),
        "depth": spaces.Box(0, 255, (height, width), np.uint8),
        "labels": spaces.Box(0, LABEL_OBSTACLE, (height, width), np.uint8),
        "pose": spaces.Box(
            np.array([0.0, 0.0, 0.0], np.float32),
            np.array([extent, extent, 2 * math.pi], np.float32),
            dtype=np.float32,
        ),
        "automap": spaces.Box(0, 255, (height, width, 3), np.uint8),
        "pointgoal": spaces.Box(
            np.array([0.0, -math.pi], np.float32),
            np.array([extent * math.sqrt(2), math.pi], np.float32),
            dtype=np.float32,
        ),
    }


def pointgoal(pose: np.ndarray, goal: tuple[float, float]) -> np.ndarray:
    """The goal seen from ``pose`` (x, y, heading): float32 ``[distance, bearing]``, the
    bearing in [-pi, pi) counter-clockwise from the heading."""
    dx, dy = goal[0] - float(pose[0]), goal[1] - float(pose[1])
    bearing = (math.atan2(dy, dx) - float(pose[2]) + math.pi) % (2 * math.pi) - math.pi
    return np.array([math.hypot(dx, dy), bearing], np.float32)


def _summon(game: vzd.DoomGame, thing: str, spot: tuple[float, float]) -> tuple[float, float]:
    """Summon ``thing`` at ``spot``: ZDoom's summon spawns it a fixed distance in front of
    the player, so stand behind the spot first; its true position is read back from the
    engine (the nearest such thing to the spot)."""
    x, y = spot
    angle = math.radians(game.get_state().game_variables[2])
    behind_x = x - SUMMON_DISTANCE * math.cos(angle)
    behind_y = y - SUMMON_DISTANCE * math.sin(angle)
    game.send_game_command(f"warp {behind_x:.1f} {behind_y:.1f}")
    game.advance_action(1)
    game.send_game_command(f"summon {thing}")
    game.advance_action(1)
    found = [(o.position_x, o.position_y) for o in game.get_state().objects if o.name == thing]
    if not found:
        raise RuntimeError(f"summoning {thing} failed")
    nearest = min(found, key=lambda p: math.dist(p, spot))
    return (float(nearest[0]), float(nearest[1]))


def spl(success: bool, shortest: float, travelled: float) -> float:
    """Success weighted by path length (Anderson et al. 2018): S * l / max(p, l)."""
    if not success or not shortest > 0:
        return 0.0
    return float(shortest / max(travelled, shortest))
