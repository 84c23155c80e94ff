"""Each method's policy latency per control step on CPU, and the real-time factor of
closed-loop rollouts (policy + physics).

Latency is the time of one ``act`` call (MIND: IIP + ADiT, DDIM with CFG, VAE encoding of the
history; PDP: 10 ancestral DDPM passes of its encoder-decoder) divided by the chunk of
actions it returns. UniPhys and the planner + tracker rows (CLoSD, plan-then-track) are timed
over one whole plan (UniPhys: its 8-frame chunk; CLoSD: one 2 s plan, CFG over 10 steps, and
the 60 tracker steps that follow it), so the planner is amortised over what it plans. Weights
are freshly initialised: the cost of a forward pass does not depend on their values (CLoSD's
plans are kept near the neutral pose by its frame statistics, so the tracker sees a
reference it can follow). One torch thread, so the figure is per core.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from harness.config import load
from harness.data.windows import Normalizer
from harness.resolve import config_path
from harness.rollout.loop import Item, rollout
from harness.text import load_backbone
from methods.common.text import TokenCache
from methods.mind.config import MINDConfig
from methods.mind.model import MINDModel
from methods.mind.policy import MINDPolicy
from methods.mind.vae import IntentVAE

_CACHE = {}


def _pdp_policy(name: str):
    from harness.data.normalize import MinMax
    from methods.pdp.config import PDPConfig
    from methods.pdp.model import PDPModel
    from methods.pdp.policy import PDPPolicy

    cfg = load(PDPConfig, config_path("pdp", name))
    torch.manual_seed(0)
    backbone = load_backbone(cfg.text_encoder)
    norm = (MinMax(-np.ones(358), np.ones(358)), MinMax(-np.ones(69), np.ones(69)))
    return PDPPolicy(cfg, PDPModel(cfg, backbone.width), *norm, backbone)


def _uniphys_policy(name: str, schedule: str = "pyramid"):
    from methods.uniphys.action_vae import ActionVAE
    from methods.uniphys.config import UniPhysConfig
    from methods.uniphys.model import UniPhysModel
    from methods.uniphys.policy import UniPhysPolicy
    from methods.uniphys.train import Norm

    cfg = load(UniPhysConfig, config_path("uniphys", name))
    torch.manual_seed(0)
    backbone = load_backbone(cfg.text_encoder)
    stats = {
        "state_mean": [0.0] * 358,
        "state_std": [1.0] * 358,
        "action_mean": [0.0] * 69,
        "action_std": [1.0] * 69,
    }
    vae = ActionVAE(cfg.vae_latent, cfg.vae_width, cfg.vae_layers).eval()
    norm = Norm(stats, torch.zeros(cfg.vae_latent), torch.ones(cfg.vae_latent))
    return UniPhysPolicy(cfg, UniPhysModel(cfg, backbone.width), vae, norm, backbone, schedule=schedule)


def _closd_policy(name: str, loop: str):
    from harness.sim.env import HumanoidEnv
    from methods.closd.config import ClosdConfig
    from methods.closd.frames import anchor_of, to_frames
    from methods.closd.model import Planner
    from methods.closd.policy import ClosdPolicy

    cfg = load(ClosdConfig, config_path("closd", name))
    torch.manual_seed(0)
    backbone = load_backbone(cfg.text_encoder)
    neutral = HumanoidEnv(1).neutral_qpos[None, None]
    xy, yaw = anchor_of(neutral[:, -1])
    mean = to_frames(neutral, xy, yaw)[0, 0]
    return ClosdPolicy(cfg, Planner(cfg, backbone.width), mean, np.full_like(mean, 0.02), backbone, loop)


def _mind_policy(name: str):
    cfg = load(MINDConfig, config_path("mind", name))
    torch.manual_seed(0)
    backbone = load_backbone("minilm")
    model = MINDModel(cfg, backbone.width)
    vae = IntentVAE(cfg.latent_dim, cfg.downsample, cfg.vae_width, cfg.vae_blocks).eval()
    stats = {
        "state_mean": np.zeros(358),
        "state_std": np.ones(358),
        "action_min": -np.ones(69),
        "action_max": np.ones(69),
    }
    return MINDPolicy(cfg, model, vae, Normalizer.from_stats(stats), torch.zeros(cfg.latent_dim),
                      torch.ones(cfg.latent_dim), TokenCache(backbone))  # fmt: skip


BUILDERS = {
    "mind": _mind_policy,
    "pdp": _pdp_policy,
    "uniphys": lambda name: _uniphys_policy(name, "pyramid"),
    "uniphys_full": lambda name: _uniphys_policy(name, "full"),
    "closd": lambda name: _closd_policy(name, "closed"),
    "plan_track": lambda name: _closd_policy(name, "open"),
}


def _policy(name: str, method: str = "mind"):
    """The benchmark's policy of ``method`` with config ``name``, built once per session."""
    if (method, name) not in _CACHE:
        _CACHE[(method, name)] = BUILDERS[method](name)
    return _CACHE[(method, name)]


def _record_latency(benchmark, steps: int) -> None:
    """Per control step figures of a benchmark whose call covers ``steps`` control steps."""
    if benchmark.stats is None:  # --benchmark-disable: the call ran once as a smoke test, unmeasured
        return
    per_step = benchmark.stats["mean"] / steps
    benchmark.extra_info["latency_ms_per_control_step"] = per_step * 1000
    benchmark.extra_info["control_steps_per_second"] = 1.0 / per_step
    benchmark.extra_info["torch_threads"] = 1


@pytest.mark.parametrize("batch", [1, 32])
@pytest.mark.parametrize("config", ["cpu", "paper"])
@pytest.mark.parametrize("method", ["mind", "pdp", "uniphys", "uniphys_full", "closd", "plan_track"])
def test_policy_latency(benchmark, method, config, batch):
    torch.set_num_threads(1)
    policy = _policy(config, method)
    hist = np.zeros((batch, policy.history, 358))
    with torch.inference_mode():
        policy.begin(["a person walks forward and waves"] * batch, hist[:, -1], 0)
        if method in ("closd", "plan_track"):
            from harness.sim.env import HumanoidEnv

            env = HumanoidEnv(batch)
            env.reset()
            qpos, qvel, steps = env.qpos, env.qvel, policy.cfg.replan_every

            def one_plan():  # a plan and the tracker steps it feeds
                policy.begin(["a person walks forward and waves"] * batch, hist[:, -1], 0)
                for _ in range(steps):
                    policy.act(hist, qpos, qvel)

            benchmark.pedantic(one_plan, rounds=2, warmup_rounds=0)
            return _record_latency(benchmark, steps)
        if method.startswith("uniphys"):
            # one chunk of `horizon` control steps: the plan, then the decodes that follow it
            for _ in range(policy.cfg.warmup_steps):
                policy.act(hist)
            steps = policy.cfg.horizon
            benchmark.pedantic(lambda: [policy.act(hist) for _ in range(steps)], rounds=2 if config == "paper" else 5,
                               warmup_rounds=1)  # fmt: skip
            return _record_latency(benchmark, steps)
        benchmark.pedantic(lambda: policy.act(hist), rounds=5 if config == "paper" else 20, warmup_rounds=1)
    _record_latency(benchmark, policy.chunk)


@pytest.mark.parametrize("batch", [1, 32])
@pytest.mark.parametrize("method", ["mind", "pdp", "uniphys", "uniphys_full", "closd", "plan_track"])
def test_closed_loop_real_time_factor(benchmark, method, batch):
    """cpu config, 2 s episodes: simulated seconds per wall second (policy + physics)."""
    torch.set_num_threads(1)
    policy = _policy("cpu", method)
    items = [Item("a person waves", 60)] * batch
    benchmark.pedantic(
        lambda: rollout(policy, [items], batch=batch, progress=False, nthread=1), rounds=2, warmup_rounds=0
    )
    if benchmark.stats is None:
        return
    benchmark.extra_info["real_time_factor"] = 2.0 / benchmark.stats["mean"]
    benchmark.extra_info["sim_seconds_per_wall_second_all_envs"] = 2.0 * batch / benchmark.stats["mean"]
