"""vin-doom: floor plans to ViZDoom navigation scenarios (the VIN environment of
"Fast Transfer Navigation for Autonomous Robots") and the agents trained in them.

Importing the package registers the Gymnasium ids ``vin_doom/VIN-v0`` (scene
``"1bed"`` unless ``scene=`` says otherwise) and ``vin_doom/VIN-1bed-v0`` ..
``vin_doom/VIN-4bed-v0`` (each set's canonical test scene). Entry points are
strings, so nothing heavy (ViZDoom, the env module) is imported until
``gymnasium.make``.

Truncation is the env's own (``max_episode_steps``, default 2100 tics /
``frame_skip``), so the specs carry no ``max_episode_steps`` and ``gymnasium.make``
adds no `TimeLimit`. ``gymnasium.make(id, max_episode_steps=N)`` still works: it
adds gymnasium's `TimeLimit(N)`, which truncates first when N is below the env's
own limit; to raise the limit pass ``frame_skip`` or use ``VinEnv(max_episode_steps=N)``.
Vector envs: `vin_doom.envs.vector.make_vector_env`, or ``gymnasium.make_vec(id, n,
vectorization_mode="async")``.
"""

import gymnasium as _gym

from vin_doom.plans.sets import DEFAULT_SCENE, SETS

__version__ = "0.1.0"

ENV_ID = "vin_doom/VIN-v0"


def _register() -> None:
    # VIN-<set>-v0 is each set's canonical test scene (the wads folder's alias of the set).
    specs = {ENV_ID: DEFAULT_SCENE, **{f"vin_doom/VIN-{s}-v0": s for s in SETS}}
    for env_id, scene in specs.items():
        if env_id not in _gym.registry:
            _gym.register(
                env_id,
                entry_point="vin_doom.envs.env:VinEnv",
                kwargs={"scene": scene},
                max_episode_steps=None,
                reward_threshold=None,
                nondeterministic=False,
            )


_register()
