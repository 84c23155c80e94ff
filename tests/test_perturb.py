"""Pushes (harness run --perturb): the spec, the schedule, and their effect in the rollout loop."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from harness.rollout.loop import Item, rollout
from harness.rollout.perturb import PushSpec, parse_perturb
from harness.rollout.store import load_rollouts, write_rollouts
from methods.stand.policy import StandPolicy

SPEC = PushSpec(dv=0.5, every=1.0)
ITEMS = [Item(f"caption {i}", 40 + 7 * i, f"C{i}", "f") for i in range(5)]


class SimStatePolicy(StandPolicy):
    """Holds the neutral pose and records the simulator velocities it is given."""

    needs_sim_state = True

    def begin(self, texts, initial_states, seed):
        super().begin(texts, initial_states, seed)
        self.seen = []

    def act(self, state_history, qpos, qvel):
        self.seen.append(qvel.copy())
        return super().act(state_history)


def test_specs_parse_in_both_forms():
    assert parse_perturb("push:dv=0.5,every=2") == PushSpec(0.5, 2.0)
    assert parse_perturb("push:dv=0.25") == PushSpec(0.25, 2.0)
    assert parse_perturb('{"kind": "push", "dv": 1, "every": 3}') == PushSpec(1.0, 3.0)
    assert parse_perturb(None) is None
    assert parse_perturb(str(PushSpec(0.75, 2.0))) == PushSpec(0.75, 2.0)


@pytest.mark.parametrize(
    "text, field",
    [("push:dv=fast", "dv"), ("push:dv=-1", "dv"), ("push:dv=0.5,every=0", "every"), ("push:every=2", "dv"),
     ("push:dv=0.5,evry=2", "evry"), ("shove:dv=0.5", "kind"), ('{"dv": "x"}', "dv"), ("push:dv", "dv")],
)  # fmt: skip
def test_a_bad_spec_names_its_field(text, field):
    with pytest.raises(ValueError, match=field):
        parse_perturb(text)


def test_the_schedule_is_the_episodes_own():
    a = SPEC.schedule(121, seed=3, rep=1, item=4)
    assert a == SPEC.schedule(121, seed=3, rep=1, item=4)
    assert a != SPEC.schedule(121, seed=3, rep=1, item=5) and a != SPEC.schedule(121, seed=4, rep=1, item=4)
    assert len(a) == 4 and all(1 + 30 * k <= p.frame <= 30 * (k + 1) for k, p in enumerate(a))
    assert all(abs(np.hypot(p.dx, p.dy) - 1) < 1e-12 for p in a)
    # a longer episode keeps the shorter one's pushes
    assert SPEC.schedule(200, seed=3, rep=1, item=4)[:4] == a


def _states(rolls):
    return [r.states for r in rolls]


def test_pushes_are_reproducible_change_the_states_and_do_not_depend_on_the_batch():
    reps = [ITEMS, ITEMS[::-1]]
    a = rollout(StandPolicy(), reps, batch=10, seed=1, progress=False, perturb=SPEC)
    b = rollout(StandPolicy(), reps, batch=10, seed=1, progress=False, perturb=SPEC)
    small = rollout(StandPolicy(), reps, batch=3, seed=1, progress=False, perturb=SPEC)
    plain = rollout(StandPolicy(), reps, batch=10, seed=1, progress=False)
    assert all(np.array_equal(x, y) for x, y in zip(_states(a), _states(b), strict=True))
    # the same episode gets the same pushes (and so the same states) whatever the batching
    assert [r.pushes for r in a] == [r.pushes for r in small]
    assert all(np.array_equal(x, y) for x, y in zip(_states(a), _states(small), strict=True))
    assert all(r.pushes and r.pushes[0][0] >= 1 for r in a) and all(r.pushes is None for r in plain)
    for r, p in zip(a, plain, strict=True):
        first = r.pushes[0][0]
        assert np.array_equal(r.states[:first], p.states[:first])  # identical up to the first push
        assert not np.array_equal(r.states[first], p.states[first])
    other = rollout(StandPolicy(), reps, batch=10, seed=2, progress=False, perturb=SPEC)
    assert [r.pushes for r in other] != [r.pushes for r in a]


def test_a_sim_state_policy_sees_the_pushed_velocity():
    items = [Item("x", 60, "C0", "f")]
    pushed, plain = SimStatePolicy(), SimStatePolicy()
    (r,) = rollout(pushed, [items], seed=0, progress=False, perturb=SPEC)
    rollout(plain, [items], seed=0, progress=False)
    f, dx, dy = r.pushes[0]
    # call k acts on the state of frame k: the push of frame f is in the qvel of call f
    assert np.array_equal(pushed.seen[f - 1], plain.seen[f - 1])
    np.testing.assert_allclose(pushed.seen[f][0, :2] - plain.seen[f][0, :2], [0.5 * dx, 0.5 * dy], atol=1e-12)
    np.testing.assert_array_equal(pushed.seen[f][0, 2:], plain.seen[f][0, 2:])


def test_the_pushes_are_stored_with_each_rollout(tmp_path):
    rolls = rollout(StandPolicy(), [ITEMS[:2]], seed=0, progress=False, perturb=SPEC)
    write_rollouts(tmp_path / "p", rolls, {"method": "stand"})
    table = load_rollouts(tmp_path / "p").table
    assert [json.loads(x) for x in table["pushes"]] == [[list(p) for p in r.pushes] for r in rolls]
    plain = rollout(StandPolicy(), [ITEMS[:2]], seed=0, progress=False)
    write_rollouts(tmp_path / "q", plain, {"method": "stand"})
    assert "pushes" not in pq.read_table(tmp_path / "q" / "rollouts.parquet").column_names


def test_the_recording_logs_the_pushes(tmp_path):
    from harness.rollout.replay import log_rollout_set

    rolls = rollout(StandPolicy(), [ITEMS[:2]], seed=0, progress=False, perturb=SPEC)
    manifest = {"method": "stand", "provenance": {"config": {"perturb": SPEC.to_dict()}}}
    write_rollouts(tmp_path / "p", rolls, manifest)
    assert log_rollout_set(load_rollouts(tmp_path / "p"), tmp_path / "p.rrd").stat().st_size > 0
