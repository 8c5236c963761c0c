"""The paper's three agents as torch modules: A2C, tutor-student (TS) and attention-based
tutor-student (ATS), "Fast Transfer Navigation for Autonomous Robots", Sections 3.1-3.2.

All three share one convolutional feature extractor (Fig. 2a) and one actor-critic head
(Fig. 2b, Section 3.1: A2C's actor and critic blocks):

- `A2CNet`: extractor -> flatten -> heads (the paper's A2C baseline).
- `TutorStudentNet`: a *tutor* extractor (general features, trained beforehand in other
  mazes and loaded with `load_tutor`) and a *student* extractor (locale-specific features)
  read the same observation; both maps are flattened and concatenated into the heads
  (Section 3.2, Fig. 1).
- `ATSNet`: `TutorStudentNet` whose tutor extractor is followed by the pixel-wise
  self-attention block `SelfAttention2d` (Eq. 3, Fig. 3).

Observations are ``(N, C, H, W)`` stacks of grayscale frames (4 x 84 x 84 by default, what
`vin_doom.envs.wrappers.wrap_for_training` produces); uint8 input is scaled by 1/255 inside the
model so the trainer can store and ship uint8 rollouts.

The heads follow CleanRL's ``ppo_atari.py`` / ``a2c`` agents (orthogonal init, gain sqrt(2)
for hidden layers, 0.01 for the actor, 1 for the critic; ``get_action_and_value``), so a
CleanRL-style trainer can drive any of the three models unchanged.

This module imports torch only (no gymnasium, no ViZDoom).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal, overload

import torch
from torch import nn
from torch.distributions import Categorical

from vin_doom.agents.config import MODEL_PRECISIONS, MODELS, PRECISIONS, choices
from vin_doom.doom.scenario import BUTTONS

__all__ = [
    "DEFAULT_CHANNELS",
    "DEFAULT_FRAME_SIZE",
    "DEFAULT_IN_CHANNELS",
    "DEFAULT_KERNELS",
    "DEFAULT_STRIDES",
    "HIDDEN_SIZE",
    "MODEL_CLASSES",
    "NUM_ACTIONS",
    "A2CNet",
    "ATSNet",
    "ActorCritic",
    "FeatureExtractor",
    "SelfAttention2d",
    "TutorModule",
    "TutorStudentNet",
    "count_parameters",
    "make_model",
    "native_bf16",
    "resolve_device",
    "resolve_precision",
    "sample_action",
    "traced",
]

#: Section 3.2: "every four RGB images are converted into gray images and stacked as a
#: four-channel input tensor". (Section 5.1 says three frames; the count is a parameter.)
DEFAULT_IN_CHANNELS = 4
#: (height, width) of each frame; `vin_doom.envs.wrappers.TRAINING_SIZE`.
DEFAULT_FRAME_SIZE = (84, 84)
#: The paper's actions: 0 move forward, 1 turn left, 2 turn right.
NUM_ACTIONS = len(BUTTONS)
#: Four convolution layers (Fig. 2a). The paper gives no sizes; these are the Atari (DQN)
#: kernels/strides plus one more 3x3/1 layer: 84x84 -> 20 -> 9 -> 7 -> 5, i.e. a 64x5x5 map.
DEFAULT_CHANNELS = (32, 64, 64, 64)
DEFAULT_KERNELS = (8, 4, 3, 3)
DEFAULT_STRIDES = (4, 2, 1, 1)
#: Width of the hidden Linear layer shared by actor and critic (CleanRL/Nature-DQN: 512).
HIDDEN_SIZE = 512
#: uint8 pixels are divided by this inside the model.
PIXEL_SCALE = 255.0
#: Orthogonal-init gains (CleanRL): ReLU layers, policy logits, value.
RELU_GAIN = math.sqrt(2.0)
ACTOR_GAIN = 0.01
CRITIC_GAIN = 1.0
#: Gain for the attention projections W_Q, W_K, W_V, W_O (linear maps, no ReLU after).
ATTENTION_GAIN = 1.0
#: Residual scale of the attention block at init (see `SelfAttention2d`).
DEFAULT_GAMMA_INIT = 0.0


def _orthogonal(layer: nn.Module, gain: float, bias: float = 0.0) -> nn.Module:
    """CleanRL's ``layer_init``: orthogonal weights with ``gain``, constant bias."""
    nn.init.orthogonal_(layer.weight, gain)
    if getattr(layer, "bias", None) is not None:
        nn.init.constant_(layer.bias, bias)
    return layer


def _to_float(x: torch.Tensor) -> torch.Tensor:
    """uint8 pixels -> [0, 1] floats; float input is used as given (assumed already scaled)."""
    if x.dtype == torch.uint8:
        return x.float() / PIXEL_SCALE
    if not x.is_floating_point():
        raise TypeError(f"observations must be uint8 or floating point, got {x.dtype}")
    return x


def _conv_out(size: int, kernel: int, stride: int) -> int:
    return (size - kernel) // stride + 1


class FeatureExtractor(nn.Module):
    """Four ReLU convolutions (the paper's feature extraction module, Fig. 2a).

    Returns the ``C x H x W`` feature map, not a flat vector: the attention block of ATS
    works on the map's ``H * W`` pixel embeddings (Section 3.2), so flattening is left to
    the model that consumes the features.
    """

    def __init__(
        self,
        in_channels: int = DEFAULT_IN_CHANNELS,
        channels: Sequence[int] = DEFAULT_CHANNELS,
        kernels: Sequence[int] = DEFAULT_KERNELS,
        strides: Sequence[int] = DEFAULT_STRIDES,
    ) -> None:
        super().__init__()
        if not len(channels) == len(kernels) == len(strides):
            raise ValueError(
                f"channels, kernels and strides need one entry per layer, got "
                f"{len(channels)}, {len(kernels)}, {len(strides)}"
            )
        self.in_channels = int(in_channels)
        self.channels = tuple(int(c) for c in channels)
        self.kernels = tuple(int(k) for k in kernels)
        self.strides = tuple(int(s) for s in strides)
        layers: list[nn.Module] = []
        previous = self.in_channels
        for out, kernel, stride in zip(self.channels, self.kernels, self.strides):
            layers += [_orthogonal(nn.Conv2d(previous, out, kernel, stride), RELU_GAIN), nn.ReLU()]
            previous = out
        self.net = nn.Sequential(*layers)

    @property
    def out_channels(self) -> int:
        return self.channels[-1]

    def output_shape(self, frame_size: Sequence[int]) -> tuple[int, int, int]:
        """``(C, H, W)`` of the map for ``frame_size = (height, width)`` frames.

        Raises ValueError if the frames are too small for the kernels (a map would be empty).
        """
        height, width = (int(s) for s in frame_size)
        for kernel, stride in zip(self.kernels, self.strides):
            height, width = _conv_out(height, kernel, stride), _conv_out(width, kernel, stride)
            if height < 1 or width < 1:
                raise ValueError(
                    f"frames of size {tuple(frame_size)} are too small for kernels "
                    f"{self.kernels} / strides {self.strides}"
                )
        return self.out_channels, height, width

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # NHWC input makes oneDNN pick its faster channels-last CPU kernels. The weights
        # stay NCHW, so any init (SB3's orthogonal_ included) still works on them.
        return self.net(_to_float(x.contiguous(memory_format=torch.channels_last)))


class SelfAttention2d(nn.Module):
    """Pixel-wise self-attention over a ``C x H x W`` map (Section 3.2, Eq. 3, Fig. 3).

    The map is split into ``H * W`` embeddings ``X_i`` of size ``C`` (one per pixel, along
    the channel axis). Each is projected by learned matrices ``W_Q, W_K, W_V`` to a query,
    key and value; ``A = softmax(Q K^T / sqrt(d))`` over the ``H * W`` keys (Eq. 3, ``d`` the
    key dimension) and ``Z = A V`` aggregates similar features globally, relieving the
    locality of convolutions. ``Z`` is projected back to ``C`` channels by ``W_O`` and merged
    residually::

        out = X + gamma * W_O Z

    The paper does not say how ``Z`` re-enters the network; the residual form with a learned
    scalar ``gamma`` is SAGAN's (Zhang et al., 2019). ``gamma`` starts at 0 by default, so at
    init ATS computes exactly what TS computes and the attention is blended in only as far as
    training finds it useful. Consequence: at ``gamma == 0`` only ``gamma`` itself gets a
    gradient (W_Q/W_K/W_V/W_O get exactly zero); after the first optimizer step moves
    ``gamma`` off 0 they train too (Adam normalises the small gradient scale away). Pass
    ``gamma_init=1.0`` for a plain, always-on residual attention.

    No positional encoding is added (the paper mentions none), so the block is equivariant to
    permutations of the ``H * W`` positions; spatial layout is known only through the conv
    features themselves.
    """

    def __init__(
        self,
        channels: int,
        key_dim: int | None = None,
        value_dim: int | None = None,
        gamma_init: float = DEFAULT_GAMMA_INIT,
    ) -> None:
        super().__init__()
        self.channels = int(channels)
        #: ``d`` of Eq. 3; defaults to the embedding size C.
        self.key_dim = int(key_dim) if key_dim is not None else self.channels
        self.value_dim = int(value_dim) if value_dim is not None else self.channels
        if min(self.channels, self.key_dim, self.value_dim) < 1:
            raise ValueError("channels, key_dim and value_dim must be >= 1")
        # "mapping matrices W_Q, W_K and W_V": linear maps without bias.
        self.query = _orthogonal(nn.Linear(self.channels, self.key_dim, bias=False), ATTENTION_GAIN)
        self.key = _orthogonal(nn.Linear(self.channels, self.key_dim, bias=False), ATTENTION_GAIN)
        self.value = _orthogonal(
            nn.Linear(self.channels, self.value_dim, bias=False), ATTENTION_GAIN
        )
        self.out = _orthogonal(nn.Linear(self.value_dim, self.channels), ATTENTION_GAIN)
        self.gamma = nn.Parameter(torch.tensor(float(gamma_init)))
        self.scale = 1.0 / math.sqrt(self.key_dim)

    @overload
    def forward(self, x: torch.Tensor, return_attention: Literal[False] = ...) -> torch.Tensor: ...

    @overload
    def forward(
        self, x: torch.Tensor, return_attention: Literal[True]
    ) -> tuple[torch.Tensor, torch.Tensor]: ...

    def forward(
        self, x: torch.Tensor, return_attention: bool = False
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """``x``: ``(N, C, H, W)`` -> ``(N, C, H, W)``; with ``return_attention`` also the
        attention matrix ``A`` of shape ``(N, H*W, H*W)`` (row i: query pixel i's
        distribution over all key pixels, rows sum to 1)."""
        n, c, h, w = x.shape
        if c != self.channels:
            raise ValueError(f"expected {self.channels} channels, got {c}")
        tokens = x.flatten(2).transpose(1, 2)  # (N, HW, C): pixel i's embedding X_i
        q, k, v = self.query(tokens), self.key(tokens), self.value(tokens)
        attention = torch.softmax(q @ k.transpose(1, 2) * self.scale, dim=-1)  # Eq. 3
        z = attention @ v  # (N, HW, value_dim)
        merged = tokens + self.gamma * self.out(z)
        out = merged.transpose(1, 2).reshape(n, c, h, w)
        return (out, attention) if return_attention else out


class ActorCritic(nn.Module):
    """A2C's two head blocks (Section 3.1) over a subclass's flat features.

    Subclasses implement `features` (observation -> ``(N, feature_dim)``) and call
    ``super().__init__(feature_dim, ...)``. Heads: ``Linear(feature_dim, hidden) + ReLU``
    shared, then the actor (``num_actions`` logits of a Categorical policy) and the critic
    (one state value). The API is CleanRL's, so a CleanRL-style A2C/PPO loop drives it.
    """

    def __init__(
        self,
        feature_dim: int,
        obs_shape: tuple[int, int, int],
        num_actions: int = NUM_ACTIONS,
        hidden_size: int = HIDDEN_SIZE,
    ) -> None:
        super().__init__()
        self.obs_shape = tuple(int(s) for s in obs_shape)
        self.num_actions = int(num_actions)
        self.feature_dim = int(feature_dim)
        self.hidden = nn.Sequential(
            _orthogonal(nn.Linear(self.feature_dim, hidden_size), RELU_GAIN), nn.ReLU()
        )
        self.actor = _orthogonal(nn.Linear(hidden_size, self.num_actions), ACTOR_GAIN)
        self.critic = _orthogonal(nn.Linear(hidden_size, 1), CRITIC_GAIN)
        #: Auxiliary heads (`add_aux_heads`): target name -> a linear map of the hidden layer.
        self.aux_heads = nn.ModuleDict()
        self.aux_shapes: dict[str, tuple[int, int]] = {}
        self._precision = "fp32"

    def add_aux_heads(self, shapes: Mapping[str, Sequence[int]]) -> None:
        """One head per auxiliary target (``name -> (height, width)`` of its map), each a
        linear map of the shared hidden layer, so that its loss shapes the features the
        actor and critic read. Added after the other layers: the initial weights of those
        do not depend on whether there are heads."""
        hidden_size = self.critic.in_features
        for name, shape in shapes.items():
            height, width = (int(s) for s in shape)
            self.aux_heads[name] = nn.Linear(hidden_size, height * width)
            self.aux_shapes[name] = (height, width)

    @property
    def precision(self) -> str:
        """``"fp32"``, or ``"bf16"``: the feature extractors (convolutions, attention) run
        under bfloat16 autocast, the heads and the weights stay float32 (see `MODEL_PRECISIONS`)."""
        return self._precision

    @precision.setter
    def precision(self, value: str) -> None:
        if value not in MODEL_PRECISIONS:
            raise ValueError(f"unknown precision {value!r}; choose {choices(MODEL_PRECISIONS)}")
        self._precision = value

    def features(self, x: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def _check(self, x: torch.Tensor) -> None:
        if x.dim() != 4 or tuple(x.shape[1:]) != self.obs_shape:
            raise ValueError(
                f"expected observations of shape (N, {', '.join(map(str, self.obs_shape))}), "
                f"got {tuple(x.shape)}"
            )

    def _hidden(self, x: torch.Tensor) -> torch.Tensor:
        self._check(x)
        bf16 = self._precision == "bf16"
        with torch.autocast(x.device.type, dtype=torch.bfloat16, enabled=bf16):
            features = self.features(x)
        return self.hidden(features.float())

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(logits (N, num_actions), value (N, 1))``."""
        hidden = self._hidden(x)
        return self.actor(hidden), self.critic(hidden)

    def get_value(self, x: torch.Tensor) -> torch.Tensor:
        """Critic only: ``(N, 1)`` state values (bootstrapping the last rollout step)."""
        return self.critic(self._hidden(x))

    def act(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(action (N,), log_prob (N,), value (N,))``: a sampled action, its
        log-probability and the state value, for rollouts.

        `get_action_and_value` without the entropies and the `Categorical` (whose argument
        checks are slow at a rollout's small batch) a rollout does not need.
        """
        return sample_action(*self(x))

    def get_action_and_value(
        self, x: torch.Tensor, action: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(action (N,), log_prob (N,), entropy (N,), value (N, 1))``.

        Samples from the policy when ``action`` is None; otherwise scores the given actions
        (the ``log pi(a_t | s_t)`` of the policy gradient, Eq. 2).
        """
        action, log_prob, entropy, value, _ = self.evaluate_actions(x, action)
        return action, log_prob, entropy, value

    def evaluate_actions(
        self, x: torch.Tensor, action: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """`get_action_and_value` and the auxiliary heads' predictions from the same hidden
        layer: ``name -> (N, height, width)`` (empty without heads)."""
        hidden = self._hidden(x)
        dist = Categorical(logits=self.actor(hidden))
        if action is None:
            action = dist.sample()
        predictions = {
            name: head(hidden).view(-1, *self.aux_shapes[name])
            for name, head in self.aux_heads.items()
        }
        return action, dist.log_prob(action), dist.entropy(), self.critic(hidden), predictions


def sample_action(
    logits: torch.Tensor, value: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """`ActorCritic.act` from the outputs of a forward pass (of the model or its `traced`)."""
    log_probs = torch.log_softmax(logits, dim=-1)
    action = torch.multinomial(log_probs.exp(), 1)
    return action.squeeze(1), log_probs.gather(1, action).squeeze(1), value.squeeze(1)


def traced(model: ActorCritic, example: torch.Tensor) -> Callable[..., Any]:
    """``model``'s forward as a TorchScript trace, for acting without gradients.

    The trace reads the model's own parameters (a later in-place weight update is seen) and
    computes the same numbers; it skips the Python of each op and module call, a large share
    of the forward pass at the batch of a rollout step. It is fixed to ``example``'s shape
    and dtype and to ``model.precision``. Where the trace fails, the model itself is returned.
    """
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)  # the baked-in shape checks
        # Deprecated for torch.compile/torch.export, but neither is as fast at this batch.
        warnings.filterwarnings(
            "ignore", r"`torch\.jit\.trace(_method)?` is deprecated", DeprecationWarning
        )
        try:
            return torch.jit.trace(model, example, check_trace=False)
        except Exception:  # eager is always correct, only slower
            return model


class A2CNet(ActorCritic):
    """The A2C baseline: one extractor -> flatten -> heads."""

    def __init__(
        self,
        in_channels: int = DEFAULT_IN_CHANNELS,
        frame_size: Sequence[int] = DEFAULT_FRAME_SIZE,
        num_actions: int = NUM_ACTIONS,
        hidden_size: int = HIDDEN_SIZE,
        channels: Sequence[int] = DEFAULT_CHANNELS,
    ) -> None:
        extractor = FeatureExtractor(in_channels, channels)
        map_shape = extractor.output_shape(frame_size)
        obs_shape = (int(in_channels), *(int(s) for s in frame_size))
        super().__init__(math.prod(map_shape), obs_shape, num_actions, hidden_size)
        self.extractor = extractor

    def features(self, x: torch.Tensor) -> torch.Tensor:
        return self.extractor(x).flatten(1)


class TutorModule(nn.Module):
    """The tutor: a feature extractor, followed in ATS by `SelfAttention2d`.

    Kept as one module so its ``state_dict`` is exactly what is transferred between mazes.
    """

    def __init__(
        self,
        in_channels: int,
        channels: Sequence[int],
        attention: bool,
        key_dim: int | None = None,
        gamma_init: float = DEFAULT_GAMMA_INIT,
    ) -> None:
        super().__init__()
        self.extractor = FeatureExtractor(in_channels, channels)
        self.attention: SelfAttention2d | None = (
            SelfAttention2d(self.extractor.out_channels, key_dim, gamma_init=gamma_init)
            if attention
            else None
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        features = self.extractor(x)
        return features if self.attention is None else self.attention(features)


class TutorStudentNet(ActorCritic):
    """Tutor-student network (Section 3.2; Zeng et al. [12]); ``attention=True`` is ATS.

    The tutor extracts general features and is meant to be trained beforehand in other mazes
    (`tutor_state_dict` / `load_tutor`), then frozen (`freeze_tutor`) or fine-tuned; the
    student extracts locale-specific features of the current maze. Both read the same
    observation and their flattened maps are concatenated into the actor-critic heads.
    """

    def __init__(
        self,
        in_channels: int = DEFAULT_IN_CHANNELS,
        frame_size: Sequence[int] = DEFAULT_FRAME_SIZE,
        num_actions: int = NUM_ACTIONS,
        hidden_size: int = HIDDEN_SIZE,
        channels: Sequence[int] = DEFAULT_CHANNELS,
        attention: bool = False,
        key_dim: int | None = None,
        gamma_init: float = DEFAULT_GAMMA_INIT,
    ) -> None:
        tutor = TutorModule(in_channels, channels, attention, key_dim, gamma_init)
        student = FeatureExtractor(in_channels, channels)
        tutor_dim = math.prod(tutor.extractor.output_shape(frame_size))
        student_dim = math.prod(student.output_shape(frame_size))
        obs_shape = (int(in_channels), *(int(s) for s in frame_size))
        super().__init__(tutor_dim + student_dim, obs_shape, num_actions, hidden_size)
        self.tutor = tutor
        self.student = student
        self.uses_attention = bool(attention)
        self._tutor_frozen = False

    def features(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.tutor(x).flatten(1), self.student(x).flatten(1)], dim=1)

    def tutor_attention(self, x: torch.Tensor) -> torch.Tensor:
        """ATS only: the tutor's attention matrix ``(N, H*W, H*W)`` for ``x`` (visualisation)."""
        if self.tutor.attention is None:
            raise RuntimeError("this model has no attention block (attention=False)")
        self._check(x)
        _, weights = self.tutor.attention(self.tutor.extractor(x), return_attention=True)
        return weights

    # -- transfer -----------------------------------------------------------------------

    @property
    def tutor_frozen(self) -> bool:
        return self._tutor_frozen

    def freeze_tutor(self) -> None:
        """Stop training the tutor: ``requires_grad=False``, eval mode, stale grads dropped.

        Grads are set to None because optimizers (Adam included) still step any parameter
        whose ``.grad`` is not None, momentum and weight decay moving it even with a zero
        gradient; with ``.grad is None`` they skip it.
        """
        for p in self.tutor.parameters():
            p.requires_grad_(False)
            p.grad = None
        self._tutor_frozen = True
        self.tutor.eval()

    def unfreeze_tutor(self) -> None:
        """Fine-tune the tutor again (``requires_grad=True``, mode follows the model's)."""
        for p in self.tutor.parameters():
            p.requires_grad_(True)
        self._tutor_frozen = False
        self.tutor.train(self.training)

    def train(self, mode: bool = True) -> TutorStudentNet:
        """As `nn.Module.train`, but a frozen tutor stays in eval mode."""
        super().train(mode)
        if self._tutor_frozen:
            self.tutor.eval()
        return self

    def tutor_state_dict(self) -> dict[str, torch.Tensor]:
        """The tutor's parameters (extractor, and attention for ATS), detached copies."""
        return {k: v.detach().clone() for k, v in self.tutor.state_dict().items()}

    def load_tutor(self, state_dict: Mapping[str, torch.Tensor]) -> None:
        """Load a tutor trained elsewhere (e.g. another maze); keeps the frozen state.

        Raises ValueError naming the missing, unexpected and mis-shaped keys if the tutor
        does not fit (e.g. an ATS tutor, which has attention weights, into a TS model, or a
        tutor trained on a different frame stack).
        """
        problems = state_dict_mismatch(self.tutor.state_dict(), state_dict)
        if problems:
            kind = "ATS (with attention)" if self.uses_attention else "TS (no attention)"
            raise ValueError(f"tutor does not fit this {kind} model: {problems}")
        self.tutor.load_state_dict(dict(state_dict), strict=True)


def state_dict_mismatch(
    expected: Mapping[str, torch.Tensor], given: Mapping[str, torch.Tensor], limit: int = 4
) -> str | None:
    """Why ``given`` does not load into a module whose state is ``expected``, in one line
    (missing keys, unexpected keys, shape mismatches; ``limit`` of each), or None if it fits."""
    missing = sorted(set(expected) - set(given))
    unexpected = sorted(set(given) - set(expected))
    mismatched = [
        f"{k}: {tuple(given[k].shape)} vs {tuple(expected[k].shape)}"
        for k in sorted(set(expected) & set(given))
        if tuple(given[k].shape) != tuple(expected[k].shape)
    ]

    def few(items: list[str]) -> str:
        more = f", ... {len(items) - limit} more" if len(items) > limit else ""
        return f"[{', '.join(items[:limit])}{more}]"

    problems = [
        f"{label} {few(items)}"
        for label, items in (
            ("missing keys", missing),
            ("unexpected keys", unexpected),
            ("shape mismatches (given vs expected)", mismatched),
        )
        if items
    ]
    return "; ".join(problems) or None


class ATSNet(TutorStudentNet):
    """Attention-based tutor-student net (the paper's ATS): `TutorStudentNet` with
    ``attention=True`` (the tutor's map goes through `SelfAttention2d`)."""

    def __init__(self, **kwargs: Any) -> None:
        if "attention" in kwargs:
            raise TypeError("ATSNet always has attention; use TutorStudentNet for attention=False")
        super().__init__(attention=True, **kwargs)


#: Each of `MODELS`' names -> its network class.
MODEL_CLASSES: dict[str, type[ActorCritic]] = dict(zip(MODELS, (A2CNet, TutorStudentNet, ATSNet)))


def make_model(
    name: str,
    in_channels: int = DEFAULT_IN_CHANNELS,
    frame_size: Sequence[int] = DEFAULT_FRAME_SIZE,
    num_actions: int = NUM_ACTIONS,
    **kwargs: Any,
) -> ActorCritic:
    """Build ``"a2c"``, ``"ts"`` or ``"ats"`` (case-insensitive) for the given observations.

    Extra keywords go to the model (``hidden_size``, ``channels``; ``key_dim``,
    ``gamma_init`` for ATS).
    """
    key = name.lower()
    if key not in MODEL_CLASSES:
        raise ValueError(f"unknown model {name!r}; choose {choices(MODELS)}")
    return MODEL_CLASSES[key](
        in_channels=in_channels, frame_size=frame_size, num_actions=num_actions, **kwargs
    )


def native_bf16() -> bool:
    """Whether this CPU has bfloat16 instructions (AVX512-BF16 or AMX on x86, BF16 on ARM);
    without them bf16 is emulated and slower than fp32."""
    capabilities = torch.cpu.get_capabilities()
    return any(bool(capabilities.get(name)) for name in ("avx512_bf16", "amx_bf16", "bf16"))


def resolve_device(device: str) -> torch.device:
    """``"auto"`` -> CUDA when torch sees a GPU, else the CPU; ``"cuda"`` without one is a
    ValueError."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("device cuda: torch sees no CUDA GPU (use --device cpu or auto)")
    return torch.device(device)


def resolve_precision(precision: str, device: torch.device | str = "cpu") -> str:
    """``"auto"`` -> ``"bf16"`` where the device computes it natively (`native_bf16` on the
    CPU; ``torch.cuda.is_bf16_supported`` on a GPU), else ``"fp32"``; others as given."""
    if precision == "auto":
        if torch.device(device).type == "cuda":
            return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
        return "bf16" if native_bf16() else "fp32"
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; choose {choices(PRECISIONS)}")
    return precision


def _numel(params: Any) -> int:
    return sum(p.numel() for p in params)


def count_parameters(model: nn.Module) -> dict[str, int]:
    """Parameter counts by part.

    Keys: ``total``, ``trainable`` (``requires_grad``), ``extractor`` (A2C's single
    extractor), ``tutor`` (the whole tutor module, attention included), ``attention`` (the
    tutor's attention block, a subset of ``tutor``), ``student`` and ``heads`` (everything
    else: hidden layer, actor, critic). ``total == extractor + tutor + student + heads``.
    """
    counts = {"extractor": 0, "tutor": 0, "attention": 0, "student": 0, "heads": 0}
    for name, p in model.named_parameters():
        top = name.split(".", 1)[0]
        part = top if top in ("extractor", "tutor", "student") else "heads"
        counts[part] += p.numel()
        if name.startswith("tutor.attention."):
            counts["attention"] += p.numel()
    return {
        "total": _numel(model.parameters()),
        "trainable": _numel(p for p in model.parameters() if p.requires_grad),
        **counts,
    }
