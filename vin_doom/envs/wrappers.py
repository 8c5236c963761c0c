"""Wrappers that turn `VinEnv`'s Dict observation into what a pixel agent trains on.

The paper's agents see 4 stacked grayscale frames; like the DQN/A3C Atari
preprocessing the paper follows, `make_training_env` converts the RGB view to
grayscale, resizes it to 84x84 and stacks the last 4 frames, so an observation
is a ``(4, 84, 84)`` uint8 array (channels first, what CNN policies expect).
Size, stack depth and frame skip are parameters.

Gymnasium's `FrameStackObservation` and `RecordEpisodeStatistics` are used as
they are. Two are replaced by Pillow equivalents:

- `GrayscaleFrame` computes what gymnasium's `GrayscaleObservation` computes
  (the same luma weights, within one grey level) in Pillow's C code: gymnasium's
  float64 NumPy version costs more than the engine's own step
  (``benchmarks/env_speed.py`` compares the training env with bare ViZDoom).
- `ResizeFrame`: gymnasium's `ResizeObservation` needs OpenCV, which is not a
  dependency of vin-doom; Pillow's ``BOX`` filter averages areas like the
  OpenCV ``INTER_AREA`` that gymnasium uses.

Each wrapper sets its ``observation_space`` in ``__init__``.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import FrameStackObservation, RecordEpisodeStatistics
from PIL import Image

from vin_doom.plans.sets import DEFAULT_SCENE

#: The paper's preprocessing: 84x84 grayscale frames, 4 stacked.
TRAINING_SIZE = (84, 84)
TRAINING_STACK = 4
#: Luma weights of gymnasium's `GrayscaleObservation` (ITU-R BT.709), as a Pillow matrix.
_LUMA = (0.2125, 0.7154, 0.0721, 0.0)


#: Auxiliary targets a training env can return beside the frames (`wrap_for_training`): what
#: the model learns to predict from the frames, not what it sees. ``depth``: the depth
#: buffer; ``goal``: the share of goal pixels (`goal_pixels`), each a coarse map;
#: ``pointgoal``: where the goal is from the player (distance, cosine and sine of the
#: bearing), which only knowing where in the apartment the view is taken can predict.
AUX_TARGETS = ("depth", "goal", "pointgoal")
#: (height, width) of each image target: coarse, as Mirowski et al.'s depth head (a few
#: pixels per direction); a prediction, not a picture.
AUX_SIZE = (16, 16)
#: The uint8 array each target is, as the model's head predicts it.
AUX_SHAPES = {"depth": AUX_SIZE, "goal": AUX_SIZE, "pointgoal": (1, 3)}
#: The `VinEnv` observation each target is computed from.
AUX_SOURCES = {"depth": "depth", "goal": "rgb", "pointgoal": "pointgoal"}
#: Map units at which the ``pointgoal`` target's distance saturates (16 m).
POINTGOAL_RANGE = 1024.0


def goal_pixels(rgb: np.ndarray) -> np.ndarray:
    """Where an ``(H, W, 3)`` frame shows the goal pillar (`vin_doom.envs.env.GOAL_THING`):
    the pixels whose red is more than twice their green and blue (+16). The pillar is the one
    patch of saturated red the scenarios draw (a few floor texels pass too), so the RGB frame
    the policy already renders gives the goal target without the labels buffer, whose cost
    docs/speed.md measures; tests/test_env_api.py checks the two agree on real frames."""
    red = rgb[..., 0].astype(np.int16)
    rest = np.maximum(rgb[..., 1], rgb[..., 2]).astype(np.int16)
    return red > 2 * rest + 16


def share_map(mask: np.ndarray) -> np.ndarray:
    """A boolean ``(H, W)`` mask -> the ``goal`` target: its share per cell of `AUX_SIZE`,
    x 255 (uint8)."""
    return resize(np.where(mask, 255, 0).astype(np.uint8), AUX_SIZE)


def grayscale(rgb: np.ndarray) -> np.ndarray:
    """uint8 ``(H, W, 3)`` RGB -> ``(H, W)`` grey (gymnasium's luma weights, Pillow's C)."""
    return np.asarray(Image.fromarray(rgb).convert("L", _LUMA))


def resize(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A uint8 ``(H, W)`` or ``(H, W, C)`` image at ``size = (height, width)``, by area
    averaging (Pillow's ``BOX`` filter)."""
    if image.shape[:2] == tuple(size):
        return image
    height, width = size
    resized = Image.fromarray(image).resize((width, height), Image.Resampling.BOX)
    return np.asarray(resized, dtype=np.uint8).reshape((height, width, *image.shape[2:]))


class PixelObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Keep one image of a Dict observation: ``{"rgb": ..., "pose": ...}`` -> ``rgb``."""

    def __init__(self, env: gym.Env, key: str = "rgb") -> None:
        gym.utils.RecordConstructorArgs.__init__(self, key=key)
        gym.ObservationWrapper.__init__(self, env)
        space = env.observation_space
        if not isinstance(space, spaces.Dict) or key not in space.spaces:
            keys = list(space.spaces) if isinstance(space, spaces.Dict) else space
            raise ValueError(f"PixelObservation: no {key!r} in the observation space ({keys})")
        self.key = key
        self.observation_space = space[key]

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return observation[self.key]


class GrayscaleFrame(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """uint8 ``(H, W, 3)`` RGB -> ``(H, W)`` grey, like gymnasium's `GrayscaleObservation`."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        space = env.observation_space
        if not (
            isinstance(space, spaces.Box)
            and space.dtype == np.uint8
            and len(space.shape) == 3
            and space.shape[2] == 3
        ):
            raise ValueError(f"GrayscaleFrame needs a uint8 (H, W, 3) Box, got {space}")
        self.observation_space = spaces.Box(0, 255, space.shape[:2], np.uint8)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return grayscale(observation)


class ResizeFrame(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Resize a uint8 ``(H, W)`` or ``(H, W, C)`` image to ``size = (height, width)``
    by area averaging (Pillow's ``BOX`` filter)."""

    def __init__(self, env: gym.Env, size: tuple[int, int] = TRAINING_SIZE) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, size=size)
        gym.ObservationWrapper.__init__(self, env)
        size = tuple(int(s) for s in size)
        if len(size) != 2 or min(size) < 1:
            raise ValueError(f"size must be (height, width) with both >= 1, got {size}")
        space = env.observation_space
        if not (
            isinstance(space, spaces.Box) and space.dtype == np.uint8 and len(space.shape) in (2, 3)
        ):
            raise ValueError(f"ResizeFrame needs a uint8 image Box, got {space}")
        self.size = size
        shape = size + space.shape[2:]
        self.observation_space = spaces.Box(0, 255, shape, np.uint8)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return resize(observation, self.size)


class FramesAndTargets(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """`VinEnv`'s Dict -> ``{"frames": (H, W) grey, <target>: uint8 array, ...}``: the
    frame as `GrayscaleFrame` and `ResizeFrame` make it (``colour``: ``(H, W, 3)`` RGB, as
    `ResizeFrame` alone makes it), and each of ``targets``
    (`AUX_TARGETS`, shaped as `AUX_SHAPES`): depth; goal share x 255; `encode_pointgoal`."""

    def __init__(
        self,
        env: gym.Env,
        size: tuple[int, int],
        targets: tuple[str, ...],
        key: str = "rgb",
        colour: bool = False,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, size=size, targets=targets, key=key, colour=colour
        )
        gym.ObservationWrapper.__init__(self, env)
        unknown = sorted(set(targets) - set(AUX_TARGETS))
        if unknown:
            raise ValueError(f"unknown auxiliary targets {unknown}; choose from {AUX_TARGETS}")
        space = env.observation_space
        needed = [key, *(AUX_SOURCES[t] for t in targets)]
        if not isinstance(space, spaces.Dict) or not set(needed) <= set(space.spaces):
            raise ValueError(f"FramesAndTargets needs a Dict observing {needed}, got {space}")
        self.size, self.targets, self.key = tuple(size), tuple(targets), key
        self.colour = bool(colour)
        maps = {t: spaces.Box(0, 255, AUX_SHAPES[t], np.uint8) for t in targets}
        frame = self.size + ((3,) if self.colour else ())
        self.observation_space = spaces.Dict(
            {"frames": spaces.Box(0, 255, frame, np.uint8), **maps}
        )

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        rgb = observation[self.key]
        out = {"frames": resize(rgb if self.colour else grayscale(rgb), self.size)}
        for target in self.targets:
            source = observation[AUX_SOURCES[target]]
            if target == "pointgoal":
                out[target] = encode_pointgoal(source)
                continue
            if target == "goal":
                out[target] = share_map(goal_pixels(source))
                continue
            out[target] = resize(source, AUX_SIZE)
        return out


def encode_pointgoal(pointgoal: np.ndarray) -> np.ndarray:
    """`VinEnv`'s ``[distance, bearing]`` -> uint8 ``[[distance, cos, sin]]`` spanning 0-255:
    the distance up to `POINTGOAL_RANGE`, the cosine and sine from [-1, 1]. The bearing as
    a cosine and sine has no jump at +-pi to regress across."""
    distance, bearing = float(pointgoal[0]), float(pointgoal[1])
    unit = (
        min(distance / POINTGOAL_RANGE, 1.0),
        (math.cos(bearing) + 1) / 2,
        (math.sin(bearing) + 1) / 2,
    )
    return np.round(np.array([unit]) * 255).astype(np.uint8)


class LatestTargets(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """After a frame stack of `FramesAndTargets`: the frames stay stacked, each target keeps
    its latest map (what the current frame shows)."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        space = env.observation_space
        assert isinstance(space, spaces.Dict)
        self.observation_space = spaces.Dict(
            {
                key: sub if key == "frames" else spaces.Box(0, 255, sub.shape[1:], np.uint8)
                for key, sub in space.spaces.items()
            }
        )

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {key: v if key == "frames" else v[-1] for key, v in observation.items()}


class StackedColour(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """After a frame stack of RGB frames: ``(stack, H, W, 3)`` -> ``(stack * 3, H, W)``,
    the channels-first layout the networks read (each frame's red, green and blue in turn);
    in a Dict, its ``"frames"``."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        space = env.observation_space
        frames = space.spaces.get("frames") if isinstance(space, spaces.Dict) else space
        if not (isinstance(frames, spaces.Box) and len(frames.shape) == 4 and frames.shape[3] == 3):
            raise ValueError(f"StackedColour needs stacked (stack, H, W, 3) frames, got {frames}")
        stack, height, width, _ = frames.shape
        merged = spaces.Box(0, 255, (stack * 3, height, width), np.uint8)
        self.observation_space = (
            spaces.Dict({**space.spaces, "frames": merged})
            if isinstance(space, spaces.Dict)
            else merged
        )

    @staticmethod
    def merge(frames: np.ndarray) -> np.ndarray:
        stack, height, width, _ = frames.shape
        return np.ascontiguousarray(np.moveaxis(frames, 3, 1)).reshape(stack * 3, height, width)

    def observation(self, observation: Any) -> Any:
        if isinstance(observation, dict):
            return {**observation, "frames": self.merge(observation["frames"])}
        return self.merge(observation)


def wrap_for_training(
    env: gym.Env,
    *,
    size: tuple[int, int] = TRAINING_SIZE,
    stack: int = TRAINING_STACK,
    key: str = "rgb",
    targets: tuple[str, ...] = (),
    colour: bool = False,
) -> gym.Env:
    """Dict env -> ``(stack, height, width)`` uint8 grayscale frames + episode statistics;
    ``colour``: ``(stack * 3, height, width)`` RGB ones (`StackedColour`).

    Works on a `VinEnv` or on ``gymnasium.make("vin_doom/VIN-...")``; the env must
    observe ``key`` (an RGB image). ``info["episode"]`` (return ``r``, length ``l``,
    time ``t``) is added at each episode's end by `RecordEpisodeStatistics`.
    With ``targets`` (`AUX_TARGETS`; the env observes their `AUX_SOURCES`) an observation
    is a Dict: the stacked frames under ``"frames"`` and each target's latest map.
    """
    if stack < 1:
        raise ValueError("stack must be >= 1")
    if targets:
        env = FramesAndTargets(env, size, targets, key, colour)
        env = LatestTargets(FrameStackObservation(env, stack))
    else:
        env = PixelObservation(env, key)
        env = ResizeFrame(env if colour else GrayscaleFrame(env), size)
        env = FrameStackObservation(env, stack)
    if colour:
        env = StackedColour(env)
    return RecordEpisodeStatistics(env)


def make_training_env(
    scene: str = DEFAULT_SCENE,
    *,
    size: tuple[int, int] = TRAINING_SIZE,
    stack: int = TRAINING_STACK,
    frame_skip: int = 4,
    targets: tuple[str, ...] = (),
    colour: bool = False,
    **env_kwargs: Any,
) -> gym.Env:
    """A `VinEnv` on ``scene`` that observes only RGB (and the buffers of the auxiliary
    ``targets``), wrapped by `wrap_for_training`.

    A scene set (``"4bed-*"``, ``"1bed-01,1bed-02"``, see `vin_doom.envs.scene.is_scene_set`)
    makes a `vin_doom.envs.scene_set.SceneSetEnv` instead, a scene drawn per episode, under
    the same wrappers. ``env_kwargs`` go to `VinEnv` (``resolution``, ``shaping``,
    ``max_episode_steps`` ...; ``max_engines`` too for a set).
    """
    from vin_doom.envs.scene_set import make_scene_env  # the env's modules: when one is made

    if "observations" in env_kwargs:
        raise TypeError("make_training_env observes only 'rgb'; use VinEnv for other keys")
    sources = tuple(dict.fromkeys(AUX_SOURCES[t] for t in targets if t in AUX_SOURCES))
    env = make_scene_env(scene, frame_skip=frame_skip, observations=("rgb", *sources), **env_kwargs)
    return wrap_for_training(env, size=size, stack=stack, targets=targets, colour=colour)
