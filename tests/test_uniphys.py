"""UniPhys: diffusion forcing's schedules and sampler, the action VAE, training on the shared
workspace with exact resume, the policy in the rollout loop (latent and raw actions, pyramid
and full schedules), and bad input."""

import numpy as np
import pytest
import torch

from harness.cli import main
from harness.config import ConfigError, load
from harness.resolve import config_path
from harness.rollout.loop import Item, rollout
from methods.common import checkpoint as ck
from methods.uniphys.config import UniPhysConfig
from methods.uniphys.forcing import Forcing
from methods.uniphys.plugin import UniPhys
from tests.test_evaluator import make_dataset

TINY = dict(width=32, layers=1, heads=2, ffn=64, window=16, batch=8, iters=6, vae_iters=6, vae_batch=32,
            vae_width=32, vae_layers=1, checkpoint_every=3, warmup=2, dropout=0.0)  # fmt: skip


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("uniphys_data") / "physgt")


@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    root = tmp_path_factory.mktemp("uniphys")
    return {s: UniPhys.train(data, UniPhysConfig(**TINY, action_space=s), root / s, progress=False)
            for s in ("latent", "raw")}  # fmt: skip


def test_configs_load_and_are_checked():
    paper = load(UniPhysConfig, config_path("uniphys", "paper"))
    assert (paper.width, paper.layers, paper.heads, paper.ffn, paper.window) == (768, 12, 8, 2048, 32)
    assert (paper.train_steps, paper.sample_steps, paper.guidance, paper.context, paper.horizon) == (
        50,
        5,
        2.5,
        4,
        8,
    )
    cpu = load(UniPhysConfig, config_path("uniphys", "cpu"))
    assert (
        cpu.action_space == "latent" and cpu.schedule == "pyramid" and cpu.context + cpu.horizon <= cpu.window
    )
    with pytest.raises(ConfigError, match="schedule 'zigzag'"):
        load(UniPhysConfig, None, {"schedule": "zigzag"})
    with pytest.raises(ConfigError, match="context \\+ horizon must fit"):
        load(UniPhysConfig, None, {"window": 8})


def test_pyramid_starts_a_frame_once_the_previous_is_clean():
    f = Forcing(50, 5, 5.0, 1.0, 2)
    m = f.schedule(3, "pyramid")
    assert m[0].tolist() == [5, 5, 5] and m[-1].tolist() == [0, 0, 0]
    for row in m:  # frame t + 1 leaves pure noise only after frame t is clean
        for t in range(2):
            assert row[t + 1] == 5 or row[t] == 0
    full = f.schedule(3, "full")
    assert len(full) == 6 and (full == full[:, :1]).all()
    assert f.levels.tolist() == [-1, 9, 19, 29, 39, 49]


def test_sampler_keeps_the_context_and_reaches_a_perfect_denoisers_target():
    f = Forcing(50, 5, 5.0, 1.0, 2)
    target = torch.rand(2, 3, 4) - 0.5
    context = torch.randn(2, 2, 4)
    seen_levels = []

    def perfect(x, levels, *cond):
        seen_levels.append(levels[0].tolist())
        return torch.cat([context, target], 1)

    for kind in ("pyramid", "full"):
        out = f.sample(perfect, context, 3, kind, 2.5, torch.Generator().manual_seed(0), lambda on: ())
        torch.testing.assert_close(out, target)
    assert all(lv[:2] == [2, 2] for lv in seen_levels)  # the clean context at the stabilising level


def test_training_resumes_exactly_and_policies_act(data, trained, tmp_path):
    cfg = UniPhysConfig(**TINY, action_space="latent")
    assert UniPhys.train(data, cfg, tmp_path, progress=False, stop_after=3) is None
    resumed = ck.load(UniPhys.train(data, cfg, tmp_path, progress=False))
    full = ck.load(trained["latent"])
    for k in full["model"]:
        torch.testing.assert_close(resumed["model"][k], full["model"][k], rtol=0, atol=0)
    for space in ("latent", "raw"):
        for schedule in ("pyramid", "full"):
            policy = UniPhys.load(trained[space], schedule=schedule)
            assert (policy.history, policy.chunk) == (1, 1) and policy.options["schedule"] == schedule
            rolls = rollout(policy, [[Item("a person walks", 14), Item("a person waves", 9)]], progress=False)
            assert [len(r.states) for r in rolls] == [14, 9] and all(np.isfinite(r.qpos).all() for r in rolls)
            assert len(policy.tokens) == 13  # one token per executed frame of the longest episode


def test_bad_input(trained, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["run", "--method", "uniphys", "--help"])
    text = capsys.readouterr().out
    assert "--schedule" in text and "--guidance" in text and "--sample-steps" not in text
    ckpt = ck.load(trained["latent"])
    ckpt["vae"] = None
    ck.save(tmp_path / "model.pt", ckpt)
    with pytest.raises(ck.CheckpointError, match="without its action VAE"):
        UniPhys.load(tmp_path / "model.pt")
    with pytest.raises(ValueError, match="schedule 'x'"):
        UniPhys.load(trained["raw"], schedule="x")
    from methods.mind.plugin import MIND

    with pytest.raises(ck.CheckpointError, match="a checkpoint of method 'uniphys'"):
        MIND.load(trained["raw"])
