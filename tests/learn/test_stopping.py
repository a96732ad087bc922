"""Training to quality: the stop rule on hand-made quality sequences, and the learner stopping by it."""

import pytest
import torch

from hjcp.learn.config import DDPGConfig
from hjcp.learn.ddpg import train
from hjcp.learn.stopping import BUDGET, PLATEAU, REACHED, StopRule
from hjcp.systems.highway import Highway

TINY = dict(hidden_sizes=[32, 32], n_envs=16, batch_size=64, total_updates=400, warmup_steps=40,
            eval_every=50, eval_trials=40, log_every=50, probe_states=64, select_after=0.0)


def by_quality(metrics, update):
    return (metrics["val_quality"], update)


def run(rule: StopRule, qualities) -> int | None:
    """The index of the validation after which ``rule`` stops, or None."""
    for i, q in enumerate(qualities):
        if rule.observe(q, 100 * (i + 1)):
            return i
    return None


def test_the_target_must_hold_at_patience_consecutive_validations():
    assert run(StopRule(0.97, patience=2), [0.98, 0.5, 0.97, 0.99, 0.99]) == 3
    assert run(StopRule(0.97, patience=1), [0.5, 0.97]) == 1
    assert run(StopRule(0.97, patience=3), [0.98, 0.98, 0.0, 0.98, 0.98, 0.98]) == 5
    rule = StopRule(0.97, patience=2)
    assert run(rule, [0.96, 0.969, 0.9699]) is None  # just below the target never counts
    assert rule.outcome(300) == {"reason": BUDGET, "stopped_update": 300, "target": 0.97, "reached": False,
                                 "best_quality": 0.9699, "validations": 3}


def test_a_plateau_stops_when_the_best_quality_has_not_risen_for_that_many_validations():
    # best 0.9 at validation 2; validations 3, 4, 5 do not exceed it, so the rule stops after the fifth
    rule = StopRule(0.97, patience=2, plateau=3)
    assert run(rule, [0.5, 0.9, 0.9, 0.8, 0.85, 0.99]) == 4
    assert rule.outcome(500)["reason"] == PLATEAU and not rule.outcome(500)["reached"]
    assert "BELOW its quality target 0.97" in StopRule.describe(rule.outcome(500))
    # a new best restarts the count
    assert run(StopRule(0.97, plateau=2), [0.5, 0.6, 0.55, 0.7, 0.65, 0.69]) == 5
    # quality 0 (no alpha within the violation bound) is no plateau: the member is still learning to be safe
    assert run(StopRule(0.97, plateau=2), [0.0] * 6 + [0.5, 0.4, 0.3]) == 8
    # reaching the target is checked before the plateau
    rule = StopRule(0.9, patience=2, plateau=1)
    assert run(rule, [0.95, 0.95]) == 1 and rule.reason == REACHED


def test_no_target_never_stops_early_and_bad_settings_are_named():
    rule = StopRule(None, plateau=1)
    assert run(rule, [0.1] * 10) is None and rule.outcome(1000)["reason"] == BUDGET
    with pytest.raises(ValueError, match="stop_patience"):
        StopRule(0.9, patience=0)
    with pytest.raises(ValueError, match="stop_plateau"):
        StopRule(0.9, plateau=0)


class Scripted:
    """A validator whose quality follows a script, one value per validation."""

    columns = ("val_quality", "val_violation")
    quality_column = "val_quality"

    def __init__(self, qualities):
        self.qualities, self.calls = list(qualities), 0

    def __call__(self, member):
        q = self.qualities[min(self.calls, len(self.qualities) - 1)]
        self.calls += 1
        return {"val_quality": q, "val_violation": 0.0}


@pytest.mark.slow
def test_training_stops_at_the_rule_with_the_weights_of_a_run_without_it():
    # Stopping only truncates: the weights at the stop are those of the same run trained to that update, so
    # the rule cannot change what a member would have been, only how long it trains.
    env = Highway()
    script = [0.5, 0.98, 0.6, 0.99, 0.975, 0.2, 0.2, 0.2]
    stopped = train(DDPGConfig(**TINY, stop_quality=0.97, stop_patience=2), 3, env=env, log=lambda line: None,
                    validate=Scripted(script), rank=by_quality)
    assert stopped.stop == {"reason": REACHED, "stopped_update": 250, "target": 0.97, "reached": True,
                            "best_quality": 0.99, "validations": 5}
    assert stopped.history["update"].max() == 250 and stopped.selected_update == 200  # the best of those validated
    assert stopped.member.info["training_stop"] == stopped.stop
    plain = train(DDPGConfig(**{**TINY, "total_updates": 400}), 3, env=env, log=lambda line: None,
                  validate=Scripted(script), rank=by_quality)
    assert plain.stop["reason"] == BUDGET and plain.history["update"].max() == 400
    assert plain.selected_update == 200  # the same script ranks update 200 first there too
    for mod in ("actor", "critic"):
        a, b = getattr(stopped.member, mod).state_dict(), getattr(plain.member, mod).state_dict()
        assert all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.slow
def test_a_plateau_below_the_target_trains_again_from_fresh_streams_and_keeps_the_better_attempt():
    """Attempt 0 plateaus at 0.5 (3 validations, stopped at update 150); attempt 1, on restart streams, reaches
    the target; the member is attempt 1's, whose weights are not attempt 0's, and its outcome lists both."""
    env = Highway()
    cfg = DDPGConfig(**TINY, stop_quality=0.97, stop_patience=2, stop_plateau=2, stop_restarts=2)
    script = Scripted([0.5, 0.5, 0.5, 0.9, 0.98, 0.99])  # attempt 0: 3 calls; attempt 1: the rest
    lines = []
    result = train(cfg, 3, env=env, log=lines.append, validate=script, rank=by_quality)
    assert script.calls == 6 and result.stop["attempt"] == 1
    assert [a["reason"] for a in result.stop["attempts"]] == [PLATEAU, REACHED]
    assert result.stop["attempts"][0]["stopped_update"] == 150 and result.stop["reason"] == REACHED
    assert result.member.info["training_stop"] == result.stop
    assert any("training again from fresh streams (attempt 1 of at most 3)" in line for line in lines)
    assert result.history["update"].max() == 150  # attempt 1's own log: three validations, every 50 updates
    first = train(DDPGConfig(**TINY, stop_quality=0.97, stop_patience=2, stop_plateau=2), 3, env=env,
                  log=lambda line: None, validate=Scripted([0.5] * 3), rank=by_quality)
    assert first.stop["reason"] == PLATEAU
    a, b = result.member.actor.state_dict(), first.member.actor.state_dict()
    assert not all(torch.equal(a[k], b[k]) for k in a)  # a fresh attempt, not the first one again
    # a first attempt that reaches the target has the weights of a run without restarts
    again = train(cfg, 3, env=env, log=lambda line: None, validate=Scripted([0.98, 0.99]), rank=by_quality)
    plain = train(DDPGConfig(**TINY, stop_quality=0.97, stop_patience=2, stop_plateau=2), 3, env=env,
                  log=lambda line: None, validate=Scripted([0.98, 0.99]), rank=by_quality)
    assert again.stop["attempts"] == [plain.stop] and again.stop["attempt"] == 0
    a, b = again.member.actor.state_dict(), plain.member.actor.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.slow
def test_when_every_attempt_plateaus_the_best_one_is_kept():
    env = Highway()
    cfg = DDPGConfig(**TINY, stop_quality=0.97, stop_patience=2, stop_plateau=2, stop_restarts=1)
    result = train(cfg, 3, env=env, log=lambda line: None,
                   validate=Scripted([0.5, 0.5, 0.5, 0.5, 0.8, 0.8, 0.8]), rank=by_quality)
    assert result.stop["attempt"] == 1 and result.stop["best_quality"] == 0.8
    assert [a["reason"] for a in result.stop["attempts"]] == [PLATEAU, PLATEAU]
    result = train(cfg, 3, env=env, log=lambda line: None,
                   validate=Scripted([0.8, 0.8, 0.8, 0.8, 0.5, 0.5]), rank=by_quality)
    assert result.stop["attempt"] == 0 and result.stop["best_quality"] == 0.8


def test_a_target_without_a_quality_column_is_refused():
    class NoQuality:
        columns = ("val_success",)

        def __call__(self, member):
            return {"val_success": 1.0}

    with pytest.raises(ValueError, match="stop_quality needs a validate step"):
        train(DDPGConfig(**TINY, stop_quality=0.9), 3, env=Highway(), log=lambda line: None, validate=NoQuality())


def test_progress_lines_give_the_update_rate_elapsed_time_left_and_latest_validation(monkeypatch):
    from hjcp.learn import ddpg

    cfg = DDPGConfig(**{**TINY, "total_updates": 10_000, "stop_quality": 0.97})
    assert ddpg.progress_line(2_500, cfg, 20.0, 125.0, "update 2,000: val_quality 0.5") == (
        "update 2,500/10,000 (25%)  125 updates/s  20 s so far, at most 60 s to go  "
        "last validation: update 2,000: val_quality 0.5")
    # without a stop rule the run goes to the cap, so the time left is no bound
    plain = DDPGConfig(**{**TINY, "total_updates": 10_000})
    assert "20 s so far, 60 s to go" in ddpg.progress_line(2_500, plain, 20.0, 125.0, "-")
    # a real run logs them from its first steps on, before any validation
    monkeypatch.setattr(ddpg, "PROGRESS_EVERY_S", 0.0)
    lines = []
    train(DDPGConfig(**{**TINY, "total_updates": 120, "eval_every": 100, "select_after": 0.5}), 3, env=Highway(),
          log=lines.append, validate=Scripted([0.5]), rank=by_quality)
    progress = [line for line in lines if "so far" in line]
    assert progress[0].startswith("update 0/120 (0%)")
    assert "last validation: none yet (the first at update 100)" in progress[0]
    assert any("last validation: update 100: val_quality 0.5" in line for line in progress)


def test_the_training_log_grows_row_by_row_and_the_finished_log_has_its_bytes(tmp_path, monkeypatch):
    """While a member trains, seed{S}.train.csv.partial holds every row logged so far; at the end the finished
    log replaces it, byte for byte what the growing file last held."""
    from hjcp.pipeline import train_member as tm

    snapshots = []
    append = tm._append_row

    def watched(path, row):
        append(path, row)
        snapshots.append(path.read_bytes())

    monkeypatch.setattr(tm, "_append_row", watched)
    out = tmp_path / "seed3.pt"
    tm.train_member(3, {**TINY, "total_updates": 150, "select_after": 0.5, "select_by": "success"}, out,
                    log=lambda line: None)
    final = (tmp_path / "seed3.train.csv").read_bytes()
    rows = final.decode().splitlines()
    assert len(snapshots) == len(rows) - 1 == 3  # updates 50, 100 (validated) and 150 (the last, validated)
    for i, snapshot in enumerate(snapshots):  # each snapshot is the header and the rows so far, no more
        assert snapshot.decode().splitlines() == rows[:i + 2]
    assert snapshots[-1] == final
    assert not (tmp_path / "seed3.train.csv.partial").exists()


def test_on_a_terminal_training_draws_a_bar_instead_of_progress_lines(monkeypatch, capsys):
    from hjcp.learn import ddpg

    monkeypatch.setattr(ddpg, "PROGRESS_EVERY_S", 0.0)
    bars, make_bar = [], ddpg._training_bar
    monkeypatch.setattr(ddpg, "_training_bar", lambda cfg, seed: bars.append(make_bar(cfg, seed)) or bars[-1])
    lines = []
    train(DDPGConfig(**{**TINY, "total_updates": 120, "eval_every": 100, "select_after": 0.5}), 3, env=Highway(),
          log=lines.append, validate=Scripted([0.5]), rank=by_quality, bar=True)
    assert not [line for line in lines if "so far" in line]  # the bar takes the lines' place
    (bar,) = bars
    assert bar.n == bar.total == 120 and "val_quality 0.5" in bar.postfix  # every update, and the validation
    assert "member 3" in capsys.readouterr().err  # drawn on stderr
