"""PDP: its network, DDPM sampler, EMA warm-up, training on the shared workspace (with exact
resume), the plugin in the rollout loop, its own sampling flags, and bad input."""

import numpy as np
import pytest
import torch

from harness.cli import main
from harness.config import ConfigError, load
from harness.resolve import config_path
from harness.rollout.loop import Item, rollout
from methods.common import checkpoint as ck
from methods.common.diffusion import Diffusion
from methods.common.ema import EMA
from methods.pdp.config import PDPConfig
from methods.pdp.model import PDPModel
from methods.pdp.plugin import PDP
from tests.test_evaluator import make_dataset

TINY = dict(width=32, enc_layers=1, dec_layers=2, heads=2, batch=16, iters=6, checkpoint_every=3, warmup=2)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("pdp_data") / "physgt")


@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    with pytest.warns(UserWarning, match="no noisy-execution episodes"):
        return PDP.train(data, PDPConfig(**TINY), tmp_path_factory.mktemp("pdp"), progress=False)


def test_configs_load_and_bad_fields_are_named():
    paper = load(PDPConfig, config_path("pdp", "paper"))
    assert (paper.width, paper.enc_layers, paper.dec_layers, paper.heads, paper.batch) == (256, 2, 4, 4, 512)
    assert (paper.obs_history, paper.action_horizon, paper.execute, paper.train_steps) == (4, 2, 1, 10)
    assert (paper.lr, paper.beta1, paper.beta2, paper.weight_decay, paper.warmup) == (
        1e-4,
        0.9,
        0.95,
        1e-3,
        100,
    )
    cpu = load(PDPConfig, config_path("pdp", "cpu"))
    assert cpu.text_cond == "film_obs" and cpu.text_dropout == 0.0 and cpu.include_noisy
    with pytest.raises(ConfigError, match=r"unknown PDPConfig field\(s\) \['hip_hidden'\]"):
        load(PDPConfig, config_path("pdp", "cpu"), {"hip_hidden": "noisy"})  # a MIND field
    with pytest.raises(ConfigError, match="text_cond 'adaln'"):
        load(PDPConfig, None, {"text_cond": "adaln"})


def _model(**kw) -> PDPModel:
    torch.manual_seed(0)
    return PDPModel(PDPConfig(**{**TINY, "p_drop_attn": 0.0, **kw}), 8).eval()


def test_decoder_is_causal_and_film_text_reaches_the_actions_only_through_the_history():
    m = _model()
    x, k, obs = torch.randn(2, 2, 69), torch.tensor([3, 7]), torch.randn(2, 4, 358)
    s, on = torch.randn(2, 8), torch.ones(2, dtype=torch.bool)
    y = m(x, k, obs, s, on)
    x2 = x.clone()
    x2[:, 1] += 1.0  # the next action's noisy input does not change the current one's output
    y2 = m(x2, k, obs, s, on)
    torch.testing.assert_close(y[:, 0], y2[:, 0])
    assert not torch.allclose(y[:, 1], y2[:, 1])
    assert not torch.allclose(m(x, k, obs, torch.randn(2, 8), on), y)  # the caption matters
    # with text masked the sentence is ignored (the learned null sentence is used)
    off = torch.zeros(2, dtype=torch.bool)
    torch.testing.assert_close(m(x, k, obs, s, off), m(x, k, obs, torch.randn(2, 8), off))
    # film_obs: no text in the decoder's memory; crossattn needs the tokens
    assert m.text_proj is None
    with pytest.raises(ValueError, match="needs the caption's tokens"):
        _model(text_cond="crossattn")(x, k, obs, s, on)


def test_public_code_head_bug_is_not_copied():
    m = _model()
    assert all(layer.multihead_attn.num_heads == 2 for layer in m.decoder.layers)


def test_ddpm_sampler_with_a_perfect_denoiser_and_guidance():
    d = Diffusion(10, 10)
    target = torch.rand(3, 2, 5) * 2 - 1
    out = d.ddpm_sample(lambda x, k, on: target[: len(x)] if len(x) == 3 else torch.cat([target, target]),
                        (3, 2, 5), 1.0, torch.Generator().manual_seed(0), clip=1.0)  # fmt: skip
    torch.testing.assert_close(out, target)  # the last (k = 0) step returns x0 itself
    c, u = torch.full((2, 1, 3), 0.5), torch.full((2, 1, 3), 0.2)
    guided = d.ddpm_sample(lambda x, k, on: torch.where(on[:, None, None], c[:1].expand_as(x), u[:1].expand_as(x)),
                           (2, 1, 3), 2.0, torch.Generator().manual_seed(0), clip=1.0)  # fmt: skip
    torch.testing.assert_close(guided, u + 2.0 * (c - u))


def test_ema_power_warmup_is_diffusion_policys():
    net = torch.nn.Linear(1, 1)
    ema = EMA(net, 0.9999, power=0.75)
    decays = []
    for _ in range(4):
        ema.update(net)
        decays.append(ema.current_decay())
    assert (
        decays[0] == 0.0
        and decays[1] == pytest.approx(1 - 2**-0.75)
        and decays[2] == pytest.approx(1 - 3**-0.75)
    )
    assert EMA(net, 0.99).current_decay() == 0.99


def test_training_resumes_exactly_and_the_policy_acts_in_the_loop(data, trained, tmp_path):
    ckpt = ck.read_final(trained, "pdp")
    assert ckpt["iteration"] == TINY["iters"] and ckpt["data_hash"] == data.data_hash
    cfg = PDPConfig(**TINY)
    with pytest.warns(UserWarning):
        assert PDP.train(data, cfg, tmp_path, progress=False, stop_after=3) is None
        resumed = ck.load(PDP.train(data, cfg, tmp_path, progress=False))
    for k in ckpt["ema"]:
        torch.testing.assert_close(resumed["ema"][k], ckpt["ema"][k], rtol=0, atol=0)
    policy = PDP.load(trained)
    assert (policy.history, policy.chunk, policy.options) == (4, 1, {"guidance": 1.0})
    rolls = rollout(policy, [[Item("a person walks", 6), Item("a person waves", 4)]], progress=False)
    assert [len(r.states) for r in rolls] == [6, 4]
    assert all(np.isfinite(r.qpos).all() for r in rolls)


def test_run_flags_are_the_methods_own_and_checkpoints_are_not_mixed(trained, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["run", "--method", "pdp", "--help"])
    text = capsys.readouterr().out
    assert "sampling options of method pdp" in text and "--guidance" in text and "--sample-steps" not in text
    with pytest.raises(SystemExit) as exc:
        main(["run", "--method", "pdp", "--sample-steps", "4", "--ckpt", str(trained)])
    assert exc.value.code == 2 and "unrecognized arguments: --sample-steps" in capsys.readouterr().err
    from methods.mind.plugin import MIND

    with pytest.raises(ck.CheckpointError, match="a checkpoint of method 'pdp'.*not 'mind'"):
        MIND.load(trained)
    with pytest.raises(ValueError, match="needs a checkpoint trained with text masking"):
        PDP.load(trained, guidance=2.5)
