"""The A2C / TS / ATS agents (vin_doom.agents.models): shapes, Eq. 3 attention, transfer API."""

from __future__ import annotations

import copy
import functools
import warnings

import pytest
import torch
from torch.distributions import Categorical

from vin_doom.agents import (
    MODEL_CLASSES,
    MODELS,
    A2CNet,
    ATSNet,
    FeatureExtractor,
    SelfAttention2d,
    TutorStudentNet,
    count_parameters,
    make_model,
)
from vin_doom.agents.models import native_bf16, resolve_precision, traced

FRAMES = 4
SIZE = (84, 84)
BATCH = 4
NAMES = ("a2c", "ts", "ats")


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


@functools.cache
def _prototype(name: str, **kwargs) -> torch.nn.Module:
    torch.manual_seed(1)
    return make_model(name, **kwargs)


def fresh(name: str, **kwargs) -> torch.nn.Module:
    """A new model, deep-copied from a cached one: orthogonal init of the 3200x512 hidden
    layer is slow, so each configuration is initialised once."""
    return copy.deepcopy(_prototype(name, **kwargs))


def frames(n: int = BATCH, size: tuple[int, int] = SIZE) -> torch.Tensor:
    return torch.randint(0, 256, (n, FRAMES, *size), dtype=torch.uint8)


def params_of(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


def test_registry_and_factory():
    assert {"a2c": A2CNet, "ts": TutorStudentNet, "ats": ATSNet} == MODEL_CLASSES
    assert tuple(MODEL_CLASSES) == MODELS
    small = (52, 52)  # the smallest square frames the default kernels accept: a 64x1x1 map
    assert type(make_model("TS", frame_size=small)) is TutorStudentNet
    assert not make_model("ts", frame_size=small).uses_attention
    assert make_model("ats", frame_size=small).uses_attention
    with pytest.raises(ValueError, match="unknown model"):
        make_model("dqn")
    with pytest.raises(TypeError):
        ATSNet(attention=False)


def test_extractor_map_shape():
    extractor = FeatureExtractor()
    assert extractor.output_shape(SIZE) == (64, 5, 5)
    assert extractor(frames()).shape == (BATCH, 64, 5, 5)
    assert extractor.output_shape((120, 160)) == tuple(extractor(frames(2, (120, 160))).shape[1:])
    with pytest.raises(ValueError, match="too small"):
        extractor.output_shape((30, 30))


@pytest.mark.parametrize("name", NAMES)
def test_shapes(name):
    model = fresh(name)
    x = frames()
    logits, value = model(x)
    assert logits.shape == (BATCH, 3) and value.shape == (BATCH, 1)
    action, log_prob, entropy, value2 = model.get_action_and_value(x)
    assert action.shape == log_prob.shape == entropy.shape == (BATCH,)
    assert action.dtype == torch.int64 and ((action >= 0) & (action < 3)).all()
    assert (log_prob <= 0).all() and (entropy >= 0).all()
    assert torch.allclose(value2, value) and torch.allclose(model.get_value(x), value)
    with pytest.raises(ValueError, match="expected observations of shape"):
        model(frames(2, (64, 64)))


@pytest.mark.parametrize("name", NAMES)
def test_act_samples_the_policy_and_returns_the_value(name):
    model = fresh(name)
    x = frames(1).expand(2000, -1, -1, -1)  # one observation, 2000 draws of its action
    with torch.no_grad():
        model.actor.bias.copy_(torch.tensor([2.0, 0.0, -2.0]))  # a skewed policy
        action, log_prob, value = model.act(x)
        logits, expected_value = model(x[:1])
    assert action.shape == log_prob.shape == value.shape == (2000,)
    assert action.dtype == torch.int64
    assert torch.allclose(log_prob, torch.log_softmax(logits[0], 0)[action], atol=1e-6)
    assert torch.allclose(value, expected_value.expand(2000, 1).flatten(), atol=1e-6)
    freq = torch.bincount(action, minlength=3).float() / 2000
    probs = torch.softmax(logits[0], dim=0)
    assert (freq - probs).abs().max() < 0.05, (freq, probs)  # 5 sigma at n=2000


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
@pytest.mark.parametrize("name", NAMES)
def test_traced_forward_computes_the_models_numbers_and_follows_its_weights(name, precision):
    model = fresh(name)
    model.precision = precision
    if name == "ats":
        with torch.no_grad():
            model.tutor.attention.gamma.fill_(0.5)  # the attention block contributes
    policy = traced(model, frames(2))
    assert policy is not model  # a trace, not the eager fallback
    with torch.no_grad():
        x = frames(2)
        for got, expected in zip(policy(x), model(x), strict=True):
            assert torch.equal(got, expected)
        for p in model.parameters():  # what the trainer's weight copy does
            p.add_(0.01 * torch.randn_like(p))
        x = frames(2)
        for got, expected in zip(policy(x), model(x), strict=True):
            assert torch.equal(got, expected)


@pytest.mark.parametrize("name", NAMES)
def test_bf16_precision_runs_the_extractors_in_bfloat16(name):
    model = fresh(name)
    if name == "ats":
        with torch.no_grad():
            model.tutor.attention.gamma.fill_(0.5)
    x = frames()
    logits, value = model(x)
    model.precision = "bf16"
    seen = []
    handles = [
        m.register_forward_hook(lambda m, i, o: seen.append(o.dtype))
        for m in model.modules()
        if isinstance(m, torch.nn.Conv2d)
    ]
    logits_bf, value_bf = model(x)
    for handle in handles:
        handle.remove()
    assert set(seen) == {torch.bfloat16}
    assert logits_bf.dtype == value_bf.dtype == torch.float32  # the heads stay float32
    assert all(p.dtype == torch.float32 for p in model.parameters())
    assert torch.allclose(value_bf, value, atol=0.05) and not torch.equal(value_bf, value)
    assert torch.allclose(logits_bf, logits, atol=0.01)
    with pytest.raises(ValueError, match="unknown precision"):
        model.precision = "fp16"


def test_resolve_precision():
    assert resolve_precision("fp32") == "fp32" and resolve_precision("bf16") == "bf16"
    assert resolve_precision("auto") == ("bf16" if native_bf16() else "fp32")
    with pytest.raises(ValueError, match="choose auto, fp32 or bf16"):
        resolve_precision("half")


def test_traced_hides_only_the_deprecation_of_jit_trace():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        traced(fresh("a2c"), frames(2))
        warnings.warn("another deprecation", DeprecationWarning, stacklevel=1)
    assert [str(w.message) for w in caught] == ["another deprecation"]


@pytest.mark.parametrize("name", NAMES)
def test_other_stack_and_size(name):
    model = fresh(name, in_channels=3, frame_size=(60, 80), num_actions=5)
    logits, value = model(torch.rand(2, 3, 60, 80))
    assert logits.shape == (2, 5) and value.shape == (2, 1)


@pytest.mark.parametrize("name", NAMES)
def test_uint8_equals_scaled_float(name):
    model = fresh(name)
    if name == "ats":  # let the attention contribute
        with torch.no_grad():
            model.tutor.attention.gamma.fill_(0.5)
    x = frames()
    logits_u8, value_u8 = model(x)
    logits_f, value_f = model(x.float() / 255)
    assert torch.allclose(logits_u8, logits_f, atol=1e-6)
    assert torch.allclose(value_u8, value_f, atol=1e-6)
    # ... and float input is not rescaled a second time.
    logits_raw, _ = model(x.float())
    assert not torch.allclose(logits_raw, logits_f)


def test_initial_policy_is_near_uniform():
    """CleanRL's actor init (orthogonal, gain 0.01): initial logits are tiny."""
    for name in NAMES:
        logits, _ = fresh(name)(frames())
        assert logits.abs().max() < 0.1


@pytest.mark.parametrize("name", NAMES)
def test_log_prob_of_given_action(name):
    model = fresh(name)
    x = frames()
    action = torch.tensor([0, 1, 2, 1])
    got_action, log_prob, entropy, value = model.get_action_and_value(x, action)
    assert torch.equal(got_action, action)
    logits, value_ref = model(x)
    by_hand = torch.log_softmax(logits, dim=-1).gather(1, action[:, None]).squeeze(1)
    dist = Categorical(logits=logits)
    assert torch.allclose(log_prob, by_hand, atol=1e-6)
    assert torch.allclose(log_prob, dist.log_prob(action), atol=1e-6)
    assert torch.allclose(entropy, dist.entropy(), atol=1e-6)
    assert torch.allclose(value, value_ref)


# -- attention (Eq. 3) ----------------------------------------------------------------------


def attention_by_hand(block: SelfAttention2d, x: torch.Tensor):
    """Eq. 3 written out per pixel embedding, independent of the module's reshapes."""
    _, _, h, w = x.shape
    tokens = torch.stack([x[:, :, i, j] for i in range(h) for j in range(w)], dim=1)
    q = tokens @ block.query.weight.T
    k = tokens @ block.key.weight.T
    v = tokens @ block.value.weight.T
    a = torch.softmax(torch.einsum("nid,njd->nij", q, k) / block.key_dim**0.5, dim=-1)
    z = a @ v
    out_tokens = tokens + block.gamma * (z @ block.out.weight.T + block.out.bias)
    out = torch.empty_like(x)
    for idx in range(h * w):
        out[:, :, idx // w, idx % w] = out_tokens[:, idx]
    return out, a


def test_attention_weights_are_distributions():
    block = SelfAttention2d(16, key_dim=8)
    x = torch.randn(3, 16, 5, 7)
    out, a = block(x, return_attention=True)
    assert out.shape == x.shape
    assert a.shape == (3, 35, 35)
    assert (a >= 0).all()
    assert torch.allclose(a.sum(-1), torch.ones(3, 35), atol=1e-5)


def test_attention_identity_at_init_and_residual_after():
    block = SelfAttention2d(16)
    assert block.gamma.item() == 0.0
    x = torch.randn(2, 16, 5, 5)
    assert torch.equal(block(x), x)
    with torch.no_grad():
        block.gamma.fill_(0.5)
    out = block(x)
    assert not torch.allclose(out, x)
    ref, _ = attention_by_hand(block, x)
    assert torch.allclose(out, ref, atol=1e-5)
    assert torch.allclose(SelfAttention2d(16, gamma_init=1.0).gamma, torch.tensor(1.0))


def test_attention_matches_eq3_by_hand():
    block = SelfAttention2d(8, key_dim=4, value_dim=6, gamma_init=0.7)
    x = torch.randn(2, 8, 3, 4)  # non-square, so an H/W mix-up cannot pass
    out, a = block(x, return_attention=True)
    ref_out, ref_a = attention_by_hand(block, x)
    assert torch.allclose(a, ref_a, atol=1e-6)
    assert torch.allclose(out, ref_out, atol=1e-5)


def test_attention_is_permutation_equivariant():
    """No positional encoding: permuting the H*W pixels permutes output and A alike."""
    block = SelfAttention2d(16, key_dim=8, gamma_init=1.0)
    n, c, h, w = 2, 16, 4, 6
    x = torch.randn(n, c, h, w)
    perm = torch.randperm(h * w)

    def permute(t: torch.Tensor) -> torch.Tensor:
        return t.flatten(2)[:, :, perm].reshape(n, c, h, w)

    out, a = block(x, return_attention=True)
    out_p, a_p = block(permute(x), return_attention=True)
    assert torch.allclose(out_p, permute(out), atol=1e-5)
    assert torch.allclose(a_p, a[:, perm][:, :, perm], atol=1e-6)
    # The convolutional extractor, by contrast, is not: the property is the attention's.
    extractor = FeatureExtractor(4, (8, 16), (3, 3), (1, 1))
    y = torch.rand(n, 4, h + 4, w + 4)
    flat_perm = torch.randperm((h + 4) * (w + 4))
    y_p = y.flatten(2)[:, :, flat_perm].reshape_as(y)
    assert not torch.allclose(
        extractor(y_p).flatten(2).sort(-1).values, extractor(y).flatten(2).sort(-1).values
    )


def test_tutor_attention_weights_from_model():
    model = fresh("ats")
    a = model.tutor_attention(frames())
    assert a.shape == (BATCH, 25, 25)
    assert torch.allclose(a.sum(-1), torch.ones(BATCH, 25), atol=1e-5)
    with pytest.raises(RuntimeError, match="no attention"):
        fresh("ts").tutor_attention(frames())


def test_ats_equals_ts_at_init():
    """gamma = 0: an ATS with the TS's weights computes the TS's outputs exactly."""
    ts, ats = fresh("ts"), fresh("ats")
    ats.load_state_dict(ts.state_dict(), strict=False)
    x = frames()
    for a, b in zip(ts(x), ats(x)):
        assert torch.equal(a, b)


# -- gradients and transfer -----------------------------------------------------------------


def loss_of(model, x: torch.Tensor) -> torch.Tensor:
    _, log_prob, entropy, value = model.get_action_and_value(x, torch.tensor([0, 1, 2, 0]))
    return -(log_prob.mean()) + 0.5 * value.pow(2).mean() - 0.01 * entropy.mean()


def nonzero_grad(module: torch.nn.Module) -> bool:
    return all(p.grad is not None and p.grad.abs().sum() > 0 for p in module.parameters())


@pytest.mark.parametrize("name", ["ts", "ats"])
def test_gradients_reach_tutor_student_and_heads(name):
    model = fresh(name)
    if name == "ats":
        with torch.no_grad():
            model.tutor.attention.gamma.fill_(0.5)
    loss_of(model, frames()).backward()
    assert nonzero_grad(model.tutor.extractor)
    assert nonzero_grad(model.student)
    assert nonzero_grad(model.hidden) and nonzero_grad(model.actor) and nonzero_grad(model.critic)
    if name == "ats":
        assert nonzero_grad(model.tutor.attention)  # W_Q, W_K, W_V, W_O, gamma


def test_attention_gradients_at_gamma_zero():
    """Documented: at gamma == 0 only gamma gets a gradient; one Adam step turns it on."""
    model = fresh("ats")
    attention = model.tutor.attention
    loss_of(model, frames()).backward()
    assert attention.gamma.grad.abs() > 0
    for layer in (attention.query, attention.key, attention.value, attention.out):
        assert torch.count_nonzero(layer.weight.grad) == 0
    torch.optim.Adam(model.parameters(), lr=1e-3).step()
    assert attention.gamma.item() != 0.0
    model.zero_grad()
    loss_of(model, frames()).backward()
    assert nonzero_grad(attention)


@pytest.mark.parametrize("name", ["ts", "ats"])
def test_frozen_tutor_stays_frozen(name):
    model = fresh(name)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    x = frames()

    def step():
        optimizer.zero_grad()
        loss_of(model, x).backward()
        optimizer.step()

    # One unfrozen step first, so Adam holds momentum for the tutor, then a backward without
    # zero_grad: freezing must still keep Adam from moving the tutor.
    step()
    loss_of(model, x).backward()
    model.freeze_tutor()
    assert model.tutor_frozen and not model.tutor.training
    model.train()
    assert model.training and model.student.training and not model.tutor.training
    tutor, student = params_of(model.tutor), params_of(model.student)
    optimizer.step()
    step()
    assert same(params_of(model.tutor), tutor), "frozen tutor moved"
    assert not same(params_of(model.student), student), "student did not train"
    assert all(not p.requires_grad and p.grad is None for p in model.tutor.parameters())

    model.unfreeze_tutor()
    assert not model.tutor_frozen and model.tutor.training
    step()
    assert not same(params_of(model.tutor), tutor), "unfrozen tutor did not train"


def test_parameter_counts_and_freezing():
    counts = {}
    for name in NAMES:
        model = fresh(name)
        c = count_parameters(model)
        counts[name] = c
        print(f"\n{name}: {c}")
        assert c["total"] == sum(p.numel() for p in model.parameters())
        assert c["total"] == c["extractor"] + c["tutor"] + c["student"] + c["heads"]
        assert c["trainable"] == c["total"]
        assert 0 <= c["attention"] <= c["tutor"]
        if name == "a2c":
            continue
        model.freeze_tutor()
        frozen = count_parameters(model)
        assert frozen["trainable"] == c["total"] - c["tutor"]
        assert {k: v for k, v in frozen.items() if k != "trainable"} == {
            k: v for k, v in c.items() if k != "trainable"
        }
    a2c, ts, ats = counts["a2c"], counts["ts"], counts["ats"]
    assert a2c["tutor"] == a2c["student"] == a2c["attention"] == 0
    assert ts["attention"] == 0
    assert ts["tutor"] == ts["student"] == a2c["extractor"]
    assert ats["tutor"] - ts["tutor"] == ats["attention"] == ats["total"] - ts["total"]
    # W_Q, W_K, W_V (64x64 each, no bias), W_O (64x64 + bias), gamma.
    assert ats["attention"] == 3 * 64 * 64 + 64 * 64 + 64 + 1


@pytest.mark.parametrize("name", ["ts", "ats"])
def test_load_tutor_transfers(name):
    source, target = fresh(name), fresh(name)
    if name == "ats":
        with torch.no_grad():
            source.tutor.attention.gamma.fill_(0.3)
    student_before = params_of(target.student)
    heads_before = params_of(target.hidden)
    target.freeze_tutor()
    target.load_tutor(source.tutor_state_dict())
    assert same(params_of(target.tutor), params_of(source.tutor))
    assert same(params_of(target.student), student_before)
    assert same(params_of(target.hidden), heads_before)
    assert target.tutor_frozen and all(not p.requires_grad for p in target.tutor.parameters())
    x = frames()
    assert torch.equal(source.tutor(x), target.tutor(x))
    # A copy, not an alias: training the source later does not change the target.
    saved = source.tutor_state_dict()
    with torch.no_grad():
        next(source.tutor.parameters()).add_(1.0)
    assert not torch.equal(next(iter(saved.values())), next(source.tutor.parameters()))


def test_load_tutor_mismatch_is_a_clear_error():
    ts, ats = fresh("ts"), fresh("ats")
    with pytest.raises(ValueError, match=r"TS \(no attention\).*unexpected keys.*attention"):
        ts.load_tutor(ats.tutor_state_dict())
    with pytest.raises(ValueError, match=r"ATS \(with attention\).*missing keys.*attention"):
        ats.load_tutor(ts.tutor_state_dict())
    with pytest.raises(ValueError, match="shape mismatches"):
        ts.load_tutor(
            fresh("ts", in_channels=3, frame_size=(60, 80), num_actions=5).tutor_state_dict()
        )
    before = copy.deepcopy(ts.tutor_state_dict())
    assert all(torch.equal(before[k], v) for k, v in ts.tutor_state_dict().items())
