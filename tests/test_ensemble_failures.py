import torch

from conftest import ColumnMember
from hjcp.ensemble_failures import active_member_changes, diagnose, releases
from hjcp.env import X_F, X_L, Highway
from hjcp.filters import EnsembleFilter
from hjcp.seeding import stream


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
