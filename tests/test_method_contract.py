"""The plugin contract (harness.methods), checked over every registered method: its declared
names and options, the policy ``harness.resolve.resolve_policy`` loads for it (the shipped
checkpoint; each method's own tests train it tiny), one batch of ``act`` through the rollout
loop's own call (optional capabilities included), the shapes, and seeded determinism."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from harness.methods import OPTIONAL, SamplingOption, available_methods, capable, load_method
from harness.resolve import resolve_policy
from harness.rollout.loop import Item, act
from harness.sim.env import HumanoidEnv
from harness.sim.state import ACTION_DIM, STATE_DIM

CAPTIONS = ["a person walks forward", "someone waves with the right hand", "a man squats down"]


def _library_clips() -> list[str]:
    from harness.motion.store import load_library

    return [c.clip_id for c in load_library("runs/motions")[:3]]


@pytest.mark.parametrize("name", sorted(available_methods()))
def test_every_registered_method_keeps_the_contract(name):
    cls = load_method(name)
    assert cls.name == name and isinstance(getattr(cls, "label", name), str)
    assert dataclasses.is_dataclass(cls.config_class)
    assert all(isinstance(o, SamplingOption) for o in cls.sampling_options)
    if name == "expert" and not Path("runs/motions/manifest.json").is_file():
        pytest.skip("the expert row reads runs/motions (harness data --source procedural --out runs/motions)")
    policy = resolve_policy(name).policy
    assert int(policy.history) >= 1 and int(policy.chunk) >= 1
    assert {"config", "data_hash"} <= set(policy.checkpoint) and isinstance(policy.options, dict)
    assert all(isinstance(getattr(policy, k), bool) for k in OPTIONAL if hasattr(policy, k))
    if capable(policy, "can_change_text"):
        assert callable(policy.change_text)
    env = HumanoidEnv(len(CAPTIONS), nthread=1)
    s0 = env.reset()
    assert s0.shape == (len(CAPTIONS), STATE_DIM)
    hist = np.repeat(s0[:, None], policy.history, axis=1)
    clips = _library_clips() if capable(policy, "needs_items") else [""] * len(CAPTIONS)
    answers = []
    for _ in range(2):  # the same seed from the same state: the same actions
        if capable(policy, "needs_items"):
            policy.begin_items([Item(c, 30, clip) for c, clip in zip(CAPTIONS, clips, strict=True)])
        with torch.inference_mode():
            policy.begin(CAPTIONS, s0, 3)
            answers.append(act(policy, hist, env))
    a = answers[0]
    assert a.shape == (len(CAPTIONS), policy.chunk, ACTION_DIM) and np.isfinite(a).all()
    np.testing.assert_array_equal(answers[0], answers[1])
