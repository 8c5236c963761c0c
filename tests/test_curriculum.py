"""The start-distance curriculum's rule (`vin_doom.agents.curriculum`); the trainer's use of
it is in tests/test_ppo.py (it widens as the corridor is learnt, and resumes exactly)."""

from vin_doom.agents.config import A2CConfig
from vin_doom.agents.curriculum import GROWTH, WINDOW, Curriculum


def test_it_widens_when_its_last_episodes_succeed_up_to_every_start():
    curriculum = Curriculum(share=0.3, target=0.8)
    for _ in range(WINDOW - 1):
        curriculum.count(1.0)
    assert not curriculum.widen()  # too few episodes yet
    curriculum.count(1.0)
    assert curriculum.widen() and curriculum.share == 0.3 * GROWTH
    assert curriculum.recent == []  # the next share is judged on its own episodes
    for success in [1.0] * 79 + [0.0] * 21:  # 0.79 < 0.8
        curriculum.count(success)
    assert not curriculum.widen() and curriculum.share == 0.3 * GROWTH
    for _ in range(WINDOW):
        curriculum.count(1.0)
    assert curriculum.widen() and curriculum.share == 1.0  # capped
    for _ in range(WINDOW):
        curriculum.count(1.0)
    assert not curriculum.widen() and curriculum.share == 1.0


def test_a_slow_start_at_a_share_does_not_hold_it_back_once_learnt():
    # Many failures first, then the agent has learnt: the recent episodes decide, not all
    # the episodes at the share (whose rate would stay under the target for long).
    curriculum = Curriculum(share=0.1, target=0.8)
    for _ in range(1000):
        curriculum.count(0.0)
    assert not curriculum.widen()
    for _ in range(WINDOW):
        curriculum.count(1.0)
    assert curriculum.widen() and curriculum.share == 0.1 * GROWTH


def test_its_state_round_trips():
    curriculum = Curriculum(share=0.1, target=0.5)
    for success in (1.0, 0.0, 1.0):
        curriculum.count(success)
    again = Curriculum(share=1.0, target=0.5)
    again.load(curriculum.state())
    assert again == curriculum


def test_it_is_done_at_every_start_with_a_full_window_there():
    curriculum = Curriculum(share=0.5, target=0.8)
    for _ in range(WINDOW):
        curriculum.count(1.0)
    assert not curriculum.done()  # a full window, at half the starts
    assert curriculum.widen() and curriculum.share == 1.0
    assert not curriculum.done()  # every start, no episode finished there yet
    for _ in range(WINDOW):
        curriculum.count(0.0)
    assert curriculum.done()  # done says where the episodes come from, not how they went


def test_the_sparse_reward_turns_the_curriculum_on_and_the_a2c_models_aux_losses():
    for model in ("a2c", "ts", "ats"):
        assert A2CConfig(model=model, shaping=0.0).resolved().curriculum is True
        assert A2CConfig(model=model).resolved().curriculum is False  # shaping 1
        assert A2CConfig(model=model, shaping=0.5).resolved().curriculum is False
    sparse_a2c = A2CConfig(model="a2c", shaping=0.0).resolved()
    assert (sparse_a2c.aux_depth, sparse_a2c.aux_goal, sparse_a2c.aux_pointgoal) == (1, 1, 0)
    assert A2CConfig(model="ats", shaping=0.0).resolved().aux_weights == {}
    assert A2CConfig(model="a2c").resolved().aux_weights == {}
    assert A2CConfig(model="a2c", algo="a2c", shaping=0.0).resolved().aux_depth == 1
    # an explicit value wins, and what a checkpoint stores is resolved
    explicit = A2CConfig(model="a2c", shaping=0.0, curriculum=False, aux_goal=0.0).resolved()
    assert (explicit.curriculum, explicit.aux_depth, explicit.aux_goal) == (False, 1, 0)
    assert A2CConfig(curriculum=True).resolved().curriculum is True
    assert A2CConfig(shaping=0.0).as_dict()["curriculum"] is True
    assert "1.0 for the a2c model" in A2CConfig.help("aux_goal")
