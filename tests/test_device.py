"""Where the updates run (``--device``): the CPU everywhere; CUDA where torch sees a GPU.
On test_a2c.py's toy corridor (no ViZDoom)."""

from __future__ import annotations

import pytest
import torch
from test_a2c import (  # the corridor and its helpers; _single_thread is an autouse fixture
    _single_thread,  # noqa: F401
    config,
    evaluate_success,
    run,
    same_parameters,
)

from vin_doom.agents.checkpoint import load_checkpoint, model_from_checkpoint
from vin_doom.agents.models import resolve_device
from vin_doom.agents.rollout import Rollout

CUDA = torch.cuda.is_available()


def test_rollout_to_its_own_device_is_itself():
    rollout = Rollout.empty(3, 2, (4, 84, 84), {"depth": (16, 16)})
    assert rollout.to(torch.device("cpu")) is rollout


@pytest.mark.skipif(CUDA, reason="this machine has a CUDA GPU")
def test_auto_is_the_cpu_without_a_gpu_and_trains_as_cpu_does(tmp_path):
    assert resolve_device("auto") == torch.device("cpu")
    auto = run(config(tmp_path, "auto", algo="ppo", num_minibatches=2, frames=30, device="auto"))
    cpu = run(config(tmp_path, "cpu", algo="ppo", num_minibatches=2, frames=30, device="cpu"))
    assert same_parameters(auto.model, cpu.model)


@pytest.mark.skipif(CUDA, reason="this machine has a CUDA GPU")
def test_cuda_without_a_gpu_is_refused_before_anything_is_written(tmp_path):
    with pytest.raises(ValueError, match="no CUDA GPU"):
        run(config(tmp_path, "cuda", device="cuda"))
    assert not (tmp_path / "cuda").exists()


def test_an_unknown_device_is_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown device"):
        config(tmp_path, device="tpu").check()


@pytest.mark.skipif(not CUDA, reason="needs a CUDA GPU")
@pytest.mark.parametrize("algo", ["a2c", "ppo"])
@pytest.mark.parametrize("overlap", [True, False], ids=["overlap", "synchronous"])
def test_trains_on_cuda_acts_on_the_cpu_and_evaluates_on_the_cpu(tmp_path, algo, overlap):
    cfg = config(
        tmp_path, algo, algo=algo, num_minibatches=2, device="cuda", overlap=overlap,
        num_envs=4, num_steps=16, frames=40 * 64, lr=1e-3,
    )  # fmt: skip
    result = run(cfg)
    assert next(result.model.parameters()).device.type == "cuda"
    assert all(torch.isfinite(p).all() for p in result.model.parameters())
    data = load_checkpoint(result.checkpoint)  # weights saved from the GPU load on the CPU
    assert next(model_from_checkpoint(data).parameters()).device.type == "cpu"
    assert evaluate_success(tmp_path, result.checkpoint) >= 0.9
