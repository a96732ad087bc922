import torch

from conftest import ColumnMember
from hjcp.core.protocols import NOMINAL, Controller, Decision
from hjcp.systems.highway import X_F, Highway
from hjcp.safety.filters import EnsembleFilter
from hjcp.core.nominal import NominalController
from hjcp.systems.highway import nominal_action
from hjcp.core.rollout import ENDED, simulate


class Recorder(Controller):
    """pi_nom that records which trials it was asked about, with a scripted source per step."""

    def __init__(self, script=None):
        self.script, self.seen, self.t = script, [], 0

    def reset(self, n):
        self.seen, self.t = [], 0

    def decide(self, x, rows=None):
        self.seen.append(rows.tolist())
        src = self.script[self.t] if self.script else NOMINAL
        self.t += 1
        return Decision(nominal_action(x), torch.full((x.shape[0],), src, dtype=torch.long))


def x0_batch(n=300, seed=0):
    return Highway().sample_initial(n, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)


def test_outcomes_partition_and_margin_is_min_over_visited_states():
    env = Highway()
    out = simulate(env, NominalController(env), x0_batch(), record=True)
    total = out.violated.long() + out.success.long() + out.timed_out.long()
    assert bool((total == 1).all())
    h = env.margin(out.states)  # (H + 1, n)
    for i in range(len(out)):
        T = out.steps[i].item()
        assert out.margin_min[i].item() == h[: T + 1, i].min().item()
        assert out.violated[i].item() == (h[: T + 1, i].min().item() <= 0)
        assert out.violated[i].item() == (h[T, i].item() <= 0)  # the trial stopped at its first failure


def test_ended_trials_stop_changing_and_are_not_asked_again():
    env = Highway()
    ctrl = Recorder()
    out = simulate(env, ctrl, x0_batch(), record=True)
    for i in range(len(out)):
        T = out.steps[i].item()
        assert bool((out.states[T:, i] == out.states[T, i]).all())
        assert bool((out.sources[T:, i] == ENDED).all())
        asked = sum(i in rows for rows in ctrl.seen)
        assert asked == T
    # the loop stopped once all had ended
    assert len(ctrl.seen) == out.steps.max().item()


def test_batched_equals_one_trial_at_a_time():
    env = Highway()
    x0 = x0_batch(40, seed=1)
    batched = simulate(env, NominalController(env), x0)
    for i in range(40):
        one = simulate(env, NominalController(env), x0[i : i + 1])
        assert one.steps.item() == batched.steps[i].item()
        assert one.violated.item() == batched.violated[i].item()
        assert one.margin_min.item() == batched.margin_min[i].item()


def test_initial_failure_counts_with_zero_steps():
    env = Highway()
    x0 = x0_batch(3)
    x0[0, 3] = -0.1  # off the road at t = 0
    out = simulate(env, Recorder(), x0)
    assert out.violated[0].item() and out.steps[0].item() == 0
    assert out.margin_min[0].item() == env.margin(x0[:1]).item()


def test_success_and_timeout():
    env = Highway()
    x0 = x0_batch(2)
    x0[:, 1] = -50.0  # front vehicle already behind: nothing to hit
    x0[:, 8] = 100.0  # lateral far ahead
    x0[:, 3], x0[:, 6] = 1.0, 1.5707963  # centred and aligned
    x0[0, 4] = 19.5  # close to the goal
    x0[1, 5] = 0.0
    out = simulate(env, NominalController(env), x0, horizon=5)
    assert out.success.tolist() == [True, False]
    assert out.timed_out.tolist() == [False, True]
    assert out.steps[1].item() == 5


def test_safe_steps_and_switch_counts_follow_the_reported_source():
    env = Highway()
    x0 = x0_batch(1)
    x0[0, 1], x0[0, 8], x0[0, 3], x0[0, 6] = -50.0, 100.0, 1.0, 1.5707963
    script = [NOMINAL, 0, 0, 1, NOMINAL, NOMINAL]
    out = simulate(env, Recorder(script), x0, horizon=6)
    assert out.steps.item() == 6
    assert out.safe_steps.item() == 3
    assert out.switches.item() == 3  # nom->0, 0->1, 1->nom
    assert out.safe_fraction.item() == 0.5


def test_filter_rollout_counts_match_recorded_sources():
    env = Highway()
    m = ColumnMember(X_F, 0.2, offset=0.6)  # x_f in [0, 1]: safe policy for 60% of trials
    f = EnsembleFilter([m], [0.0], "single", env=Highway())
    out = simulate(env, f, x0_batch(), record=True)
    src = out.sources
    assert torch.equal(out.safe_steps, ((src != NOMINAL) & (src != ENDED)).sum(0))
    frame = out.to_frame()
    assert len(frame) == 300
    assert frame.safe_fraction.between(0, 1).all()
