"""Who runs the updates (A2C or PPO): the training loop itself, or a background thread.

Both learners have one interface. `Learner.submit` hands over a rollout and returns the
losses of the update that finished meanwhile, if one did; `Learner.wait` waits for an update
still in flight and returns its losses; `Learner.close` ends the learner. `Learner.actor`
is the module that collects the rollouts.

- `SyncLearner` updates inside `submit`, which returns that update's losses; the actor is
  the model itself (strict A2C), and `wait` has nothing to wait for.
- `ThreadedLearner` updates in a thread while the loop collects the next rollout; `submit`
  first waits for the previous update and returns its losses. The actor is a gradient-free
  copy of the model that takes the model's weights each time an update finishes, so the
  policy that acts lags one update behind (as in A3C).

Either runs a distributed run's updates (`vin_doom.agents.distributed`): `gradient_step`
averages the ranks' gradients, and every rank runs the same updates in the same order, so
their collectives match whichever thread runs them.
"""

from __future__ import annotations

import contextlib
import copy
import signal
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import torch
from torch import nn

from vin_doom.agents import distributed

#: The logged losses of one update.
Losses = dict[str, float]
#: One update: a rollout in, its losses out.
Update = Callable[[Any], Losses]


class Learner:
    """Runs ``update(rollout)`` for each submitted rollout; see the module docstring."""

    def __init__(self, actor: nn.Module, update: Update) -> None:
        self.actor = actor
        self._update = update

    def submit(self, rollout: Any) -> Losses | None:
        """Train on ``rollout`` (its returns computed); the losses of the update that
        finished meanwhile (this one, or the previous one), or None."""
        raise NotImplementedError

    def wait(self) -> Losses | None:
        """The losses of the update still in flight, once it is done; None if none is."""
        return None

    def close(self) -> None:
        """Release what the learner holds (an update in flight completes first)."""

    def __enter__(self) -> Learner:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


class SyncLearner(Learner):
    """Each update runs in `submit`; a Ctrl-C during it is held until its Adam step is done
    (a checkpoint never holds half an optimizer step). The actor is the model on the CPU;
    a model on a GPU acts through a CPU copy that takes its weights after each update (a
    rollout's batch of a few observations is no work for a GPU, and the envs are here)."""

    def __init__(self, model: nn.Module, update: Update, threads: int | None = None) -> None:
        on_cpu = all(p.device.type == "cpu" for p in model.parameters())
        super().__init__(model if on_cpu else behaviour_copy(model), update)
        self._model = model
        self._threads = threads

    def submit(self, rollout: Any) -> Losses | None:
        with signals_deferred(), torch_threads(self._threads):
            losses = self._update(rollout)
        if self.actor is not self._model:
            copy_weights(self._model, self.actor)
        return losses


class ThreadedLearner(Learner):
    """Each update runs in a background thread; `submit` first waits for the previous one,
    so one update at most is in flight and the actor never reads half-updated weights."""

    def __init__(self, model: nn.Module, update: Update) -> None:
        super().__init__(behaviour_copy(model), update)
        self._model = model
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="vin-learner")
        self._running: Future[Losses] | None = None

    def submit(self, rollout: Any) -> Losses | None:
        losses = self.wait()
        self._running = self._pool.submit(self._update, rollout)
        return losses

    def wait(self) -> Losses | None:
        if self._running is None:
            return None
        losses = self._running.result()
        self._running = None
        copy_weights(self._model, self.actor)
        return losses

    def close(self) -> None:
        self._pool.shutdown(wait=True)


def gradient_step(
    loss: torch.Tensor | None,
    optimizer: torch.optim.Optimizer,
    params: list[nn.Parameter],
    max_norm: float,
    weight: float = 1.0,
) -> torch.Tensor:
    """Backpropagate ``loss``, clip the gradient norm of ``params`` to ``max_norm``, take the
    optimizer step; returns the norm before clipping. Both algorithms' updates end so.

    In a distributed run (`vin_doom.agents.distributed`) the gradients of all ranks are
    averaged between backward and the clip, each rank's weighted by ``weight``, the samples
    its loss averages over (None and 0: a rank with none this step); every rank then clips
    and steps alike. No rank with a sample: no step."""
    optimizer.zero_grad(set_to_none=True)
    if loss is not None:
        loss.backward()
    if distributed.active() and distributed.average_gradients(params, weight) == 0:
        return torch.zeros(())
    grad_norm = nn.utils.clip_grad_norm_(params, max_norm)
    optimizer.step()
    return grad_norm


def value_error(error: torch.Tensor, huber: float | None) -> torch.Tensor:
    """The value loss of each step's ``error`` (prediction - return), before either
    algorithm's own factor: ``error**2``, or past ``huber`` the line that continues it with
    its slope there (``2 * huber * |error| - huber**2``), so one surprising return moves the
    critic, and the features it shares, a bounded amount."""
    squared = error**2
    if huber is None:
        return squared
    size = error.abs()
    return torch.where(size <= huber, squared, 2 * huber * size - huber**2)


@contextlib.contextmanager
def torch_threads(count: int | None) -> Iterator[None]:
    """torch's intra-op threads set to ``count`` inside (None: left as they are)."""
    if count is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def make_learner(
    model: nn.Module,
    update: Update,
    overlap: bool,
    actor_precision: str | None = None,
    update_threads: int | None = None,
) -> Learner:
    """`ThreadedLearner` if ``overlap``, else `SyncLearner` (its updates on
    ``update_threads`` threads); an actor that is a CPU copy of the model computes in
    ``actor_precision`` (the model's own, on a GPU, may not suit the CPU)."""
    if overlap:
        learner: Learner = ThreadedLearner(model, update)
    else:
        learner = SyncLearner(model, update, update_threads)
    if actor_precision is not None and learner.actor is not model:
        learner.actor.precision = actor_precision
    return learner


def behaviour_copy(model: nn.Module) -> nn.Module:
    """A gradient-free copy of ``model``, on the CPU, that collects rollouts while ``model``
    learns."""
    actor = copy.deepcopy(model).to("cpu")
    for p in actor.parameters():
        p.requires_grad_(False)
    return actor


@torch.no_grad()
def copy_weights(source: nn.Module, target: nn.Module) -> None:
    """``target``'s parameters and buffers := ``source``'s, in place."""
    for mine, theirs in zip(target.parameters(), source.parameters()):
        mine.copy_(theirs)
    for mine, theirs in zip(target.buffers(), source.buffers()):
        mine.copy_(theirs)


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold a Ctrl-C and a SIGTERM that Python handles (as `vin train`'s does) until the
    block is done (main thread only), then hand it to the handler it was meant for."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    # An ignored Ctrl-C (an experiment's pool worker) stays ignored.
    held = [n for n in (signal.SIGINT, signal.SIGTERM) if callable(signal.getsignal(n))]
    received: list[int] = []
    previous = {
        number: signal.signal(number, lambda number, frame: received.append(number))
        for number in held
    }
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
    if received:  # the handler raises, or (a distributed run's) notes a stop request
        previous[received[0]](received[0], None)
