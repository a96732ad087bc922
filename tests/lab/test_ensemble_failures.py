import pytest
import torch

from conftest import ColumnMember
from hjcp.lab.ensemble_failures import active_member_changes, diagnose, handoffs, releases
from hjcp.systems.highway import X_F, X_L, Y_E, Highway
from hjcp.safety.filters import EnsembleFilter
from hjcp.core.seeding import stream


def test_active_member_changes_skip_nominal_gaps():
    assert active_member_changes(torch.tensor([-1, 0, 0, -1, 1, 1, -1, 1, 0])) == 2  # 0 -> 1, 1 -> 0
    assert active_member_changes(torch.tensor([-1, -1, 2])) == 0
    assert active_member_changes(torch.tensor([], dtype=torch.long)) == 0


def members():
    a, b = ColumnMember(X_L, 0.3, offset=1.0), ColumnMember(X_F, 0.7, offset=-0.2)
    a.gamma = b.gamma = 0.9
    return a, b


def test_releases_name_the_argmax_member_at_the_next_state():
    env = Highway()
    a, b = members()
    filt = EnsembleFilter([a, b], [0.0, 0.0], "multiple", env=env)
    states = env.sample_initial(6, generator=stream("test", 3))
    sources = torch.tensor([-1, 0, -1, -1, 1])
    counts = releases(filt, states, sources, 0, 5)
    expected = filt.lower_bounds(states[torch.tensor([1, 3, 4])]).argmax(0).tolist()
    assert sum(counts.values()) == 3 and counts == __import__("collections").Counter(expected)
    assert releases(filt, states, sources, 1, 2) == {}  # a window without nominal steps


def test_diagnose_counts_only_ensemble_only_failures():
    env = Highway()
    a, b = members()
    x0 = env.sample_initial(200, generator=stream("test", 4))
    ens = EnsembleFilter([a, b], [0.0, 0.0], "multiple", env=env)
    same = diagnose(env, ens, [ens], x0)  # the "member" is the ensemble itself: no trial can qualify
    assert same.trials == 0 and same.released_steps == 0


def test_handoffs_count_the_safe_steps_after_a_release_and_those_another_member_took():
    env = Highway()
    a, b = members()
    filt = EnsembleFilter([a, b], [0.0, 0.0], "multiple", env=env)
    states = env.sample_initial(7, generator=stream("test", 5))
    releaser = filt.lower_bounds(states).argmax(0).tolist()  # releaser[t]: whose bound released nominal step t - 1
    # steps 1, 3 and 6 follow a nominal step; 1 and 6 are taken by their releaser, 3 by the other member
    sources = torch.tensor([-1, releaser[1], -1, 1 - releaser[3], 1 - releaser[4], -1, releaser[6]])
    assert handoffs(filt, states, sources, 7) == (3, 1)
    assert handoffs(filt, states, sources, 4) == (2, 1)  # only steps 1 and 3 lie before step 4
    assert handoffs(filt, states, torch.full((7,), -1), 7) == (0, 0)


class Moving:
    """V(x) = sign * x[:, col] + offset (sign 0: a constant); pi_safe brakes and steers by u."""

    def __init__(self, col, sign, offset, u):
        self.col, self.sign, self.offset, self.u = col, sign, offset, u

    def value(self, x):
        return self.sign * x[:, self.col] + self.offset

    def action(self, x):
        return torch.tensor([-0.5, self.u], dtype=x.dtype).expand(x.shape[0], 2).clone()


def test_a_committed_ensemble_never_hands_a_release_to_another_member():
    from hjcp.core.rollout import simulate

    env = Highway()
    # Member 0 vouches until the ego passes y = 6 and its bound then falls below member 1's constant -0.01, so
    # the step after its last release is where the paper's argmax hands control to member 1.
    ensemble = [Moving(Y_E, -1.0, 6.0, 0.3), Moving(Y_E, 0.0, -0.01, -0.3)]
    x0 = env.sample_initial(100, generator=stream("test", 6))
    totals = {}
    for strategy in ("multiple", "committed"):
        filt = EnsembleFilter(ensemble, [0.0, 0.0], strategy, env=env)
        out = simulate(env, filt, x0, record=True)
        counts = [handoffs(filt, out.states[:, i], out.sources[:, i], int(out.steps[i])) for i in range(100)]
        totals[strategy] = tuple(map(sum, zip(*counts)))
    assert totals["committed"][0] > 50 and totals["committed"][1] == 0
    assert totals["multiple"][1] > totals["multiple"][0] / 2  # the paper's strategy hands most of them over


def test_split_filter_is_the_papers_ensemble_or_one_members_algorithm1_at_its_ends():
    from hjcp.lab.ensemble_failures import SplitFilter

    env = Highway()
    ensemble = [Moving(Y_E, -1.0, 3.0, 0.3), Moving(Y_E, 0.0, -0.01, -0.3), ColumnMember(X_F, 0.7, offset=0.5)]
    x = env.sample_initial(400, generator=stream("test", 7))
    paper = EnsembleFilter(ensemble, [0.1, 0.0, 0.2], "multiple", env=env).decide(x)
    split = SplitFilter(ensemble, [0.1, 0.0, 0.2], env=env).decide(x)
    assert torch.equal(paper.source, split.source) and torch.equal(paper.action, split.action)
    assert 0 < int((paper.source == -1).sum()) < 400  # both kinds of step occur
    for j, q in enumerate([0.1, 0.0, 0.2]):
        alone = EnsembleFilter([ensemble[j]], [q], env=env).decide(x)
        own = SplitFilter(ensemble, [0.1, 0.0, 0.2], release=j, fallback=j, env=env).decide(x)
        assert torch.equal(alone.source == -1, own.source == -1) and torch.equal(alone.action, own.action)
    with pytest.raises(ValueError, match="fallback = 3 names no member of 3"):
        SplitFilter(ensemble, [0.0] * 3, fallback=3, env=env)
