"""MIND and the shared diffusion core: sampler, DiT, intent VAE, training with resume, the
policy in the harness rollout loop, ablation switches, text encoders and bad input."""

import json
import warnings

import numpy as np
import pytest
import torch

from evaluators.evaluator import Evaluator
from harness.cli import main
from harness.method_commands import val_items
from harness.methods import available_methods, load_method
from harness.rollout.loop import Item, rollout
from harness.rollout.store import load_rollouts
from harness.sim.state import joint_angles
from harness.text import load_backbone
from methods.common.diffusion import Diffusion, cosine_alpha_bar
from methods.common.dit import DiT
from methods.common.text import TokenCache
from methods.mind.config import MINDConfig
from methods.mind.plugin import MIND, CheckpointError, read_checkpoint
from methods.mind.train import LAST, Trainer
from methods.mind.vae import IntentVAE
from tests.test_evaluator import make_dataset

TINY = dict(width=32, depth=1, heads=2, text_layers=1, vae_width=32, vae_iters=6, vae_batch=16, iters=6,
            batch=8, warmup=2, checkpoint_every=3, train_steps=20, sample_steps=4, dropout=0.0)  # fmt: skip


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("mind_data") / "physgt")


@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("mind")
    return MIND.train(data, MINDConfig(**TINY), out, progress=False)


def _exit(argv, capsys) -> tuple[int, str]:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return exc.value.code, capsys.readouterr().err


def test_cosine_schedule_and_ddim_with_a_perfect_denoiser():
    ab = cosine_alpha_bar(100)
    assert torch.all(ab[1:] < ab[:-1]) and 0.99 < ab[0] <= 1.0 and ab[-1] < 1e-3
    d = Diffusion(100, 10)
    assert d.timesteps[0] == 99 and d.timesteps[-1] == 0
    target = torch.randn(3, 4, 5)

    def perfect(x, k, on):
        return target[: len(x)] if len(x) == 3 else torch.cat([target, target]), torch.zeros(len(x), 4, 8)

    x0, hidden, hidden_u = d.sample(perfect, (3, 4, 5), guidance=1.0)
    torch.testing.assert_close(x0, target)
    assert hidden.shape == (3, 4, 8) and hidden_u is None


def test_classifier_free_guidance_combines_the_two_branches():
    d = Diffusion(10, 1)  # one step: the output is the guided x0 itself
    c, u = torch.full((2, 1, 3), 2.0), torch.full((2, 1, 3), 1.0)

    def branches(x, k, on):
        return torch.where(on[:, None, None], torch.full_like(x, 2.0), torch.full_like(x, 1.0)), x

    for w in (0.0, 1.0, 3.5):
        x0, _, _ = d.sample(branches, (2, 1, 3), guidance=w)
        torch.testing.assert_close(x0, u + w * (c - u))


def test_inpainting_keeps_the_known_prefix_and_shows_it_to_the_denoiser():
    d = Diffusion(100, 6)
    known = torch.randn(2, 1, 3)
    seen = []

    def echo(x, k, on):  # predicts x0 as the input itself: what it was shown
        seen.append((int(k[0]), x.clone()))
        return x, x

    x0, _, _ = d.sample(
        echo, (2, 4, 3), guidance=1.0, generator=torch.Generator().manual_seed(0), known=known
    )
    torch.testing.assert_close(x0[:, :1], known)
    # at the last pass (k = 0) the known positions are almost clean: sqrt(abar_0) known + small noise
    k_last, x_last = seen[-1]
    assert k_last == 0 and torch.allclose(x_last[:, :1], known, atol=0.2)
    # the first pass sees them at the noisiest level, not clean
    assert not torch.allclose(seen[0][1][:, :1], known, atol=0.2)
    free, _, _ = d.sample(echo, (2, 4, 3), guidance=1.0, generator=torch.Generator().manual_seed(0))
    assert not torch.allclose(free[:, :1], known)


def test_dit_ignores_padded_memory_tokens():
    torch.manual_seed(0)
    net = DiT(6, 4, 16, 2, 2).eval()
    for p in net.parameters():  # leave adaLN-Zero's identity start, so the test sees the attention
        torch.nn.init.normal_(p, std=0.1)
    x, k = torch.randn(2, 4, 6), torch.tensor([3, 7])
    mem = torch.randn(2, 5, 16)
    pad = torch.zeros(2, 5, dtype=torch.bool)
    extra = torch.cat([mem, torch.randn(2, 3, 16)], 1)
    extra_pad = torch.cat([pad, torch.ones(2, 3, dtype=torch.bool)], 1)
    a, ha = net(x, k, mem, pad)
    b, hb = net(x, k, extra, extra_pad)
    torch.testing.assert_close(a, b)
    torch.testing.assert_close(ha, hb)
    assert ha.shape == (2, 4, 16)


@pytest.mark.parametrize("downsample", [1, 2, 4])
def test_intent_vae_is_causal_and_downsamples(downsample):
    torch.manual_seed(0)
    vae = IntentVAE(latent=8, downsample=downsample, width=16).eval()
    x = torch.randn(2, 16, 358)
    mean, logvar = vae.encode(x)
    assert mean.shape == (2, 16 // downsample, 8) and logvar.shape == mean.shape
    assert vae.decode(mean).shape == x.shape
    y = x.clone()
    y[:, 8:] = torch.randn(2, 8, 358)  # change the second half only
    changed = vae.encode(y)[0]
    keep = 8 // downsample
    torch.testing.assert_close(changed[:, :keep], mean[:, :keep])
    assert not torch.allclose(changed[:, keep:], mean[:, keep:])


def test_training_writes_a_final_checkpoint_and_resumes_exactly(data, trained, tmp_path):
    ckpt = read_checkpoint(trained, "mind")
    assert ckpt["iteration"] == TINY["iters"] and ckpt["data_hash"] == data.data_hash
    assert not (trained.parent / LAST).exists() and "opt" not in ckpt
    # stopped after 3 joint iterations (a preempted job), then rerun: the same weights
    cfg = MINDConfig(**TINY)
    assert Trainer(data, cfg, tmp_path, False, None).run(stop_after=3) is None
    assert (tmp_path / LAST).exists() and not (tmp_path / "model.pt").exists()
    with pytest.raises(CheckpointError, match="unfinished training run"):
        read_checkpoint(tmp_path / LAST, "mind")
    resumed = torch.load(Trainer(data, cfg, tmp_path, False, None).run(), weights_only=False)
    full = torch.load(trained, weights_only=False)
    for k in full["ema"]:
        torch.testing.assert_close(resumed["ema"][k], full["ema"][k], rtol=0, atol=0)
    # a resume point of another config is refused
    (tmp_path / "other").mkdir()
    Trainer(data, cfg, tmp_path / "other", False, None).run(stop_after=1)
    with pytest.raises(ValueError, match="another method, config or dataset"):
        Trainer(data, MINDConfig(**{**TINY, "lr": 0.5}), tmp_path / "other", False, None).run()


def test_policy_rolls_out_in_physics_deterministically(trained):
    policy = load_method("mind").load(trained)
    assert (policy.history, policy.chunk) == (16, 4)
    with torch.no_grad():  # a few iterations leave the zero-initialised outputs near 0: wake them
        for p in policy.model.parameters():
            p.add_(0.05 * torch.randn_like(p))
    items = [Item("a person waves", 9, "c0", "f0"), Item("a person jumps", 6, "c1", "f1")]
    a = rollout(policy, [items, items], batch=2, seed=3, progress=False)
    b = rollout(policy, [items, items], batch=2, seed=3, progress=False)
    c = rollout(policy, [items, items], batch=2, seed=4, progress=False)
    assert [r.states.shape for r in a] == [(9, 358), (6, 358), (9, 358), (6, 358)]
    assert [(r.rep, r.item) for r in a] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    np.testing.assert_array_equal(a[0].states, b[0].states)
    assert not np.array_equal(a[0].states[-1], c[0].states[-1])
    np.testing.assert_allclose(a[0].states[0], a[1].states[0])  # both from the neutral pose
    assert all(r.fall_frame == -1 or r.fallen for r in a)


@pytest.mark.parametrize(
    "switch",
    [
        {"text_cond": "adaln"},
        {"use_iip": False},
        {"use_hip": False},
        {"use_vae": False},
        {"latent_dim": 16, "downsample": 2},
        {"action_space": "delta"},
        {"state_adaln": True},
        {"state_adaln": True, "text_cond": "adaln"},
        {"elapsed_time": True},
        {"elapsed_time": True, "use_iip": False},
    ],
)
def test_ablation_switches_train_and_act(data, tmp_path, switch):
    path = MIND.train(
        data, MINDConfig(**{**TINY, "iters": 2, "vae_iters": 2, **switch}), tmp_path, progress=False
    )
    policy = MIND.load(path)
    history = np.asarray(data.states[:16], np.float64)[None]  # real states: "delta" reads joint angles
    policy.begin(["a person waves"], history[:, 0], 0)
    actions = policy.act(history)
    assert actions.shape == (1, 4, 69) and np.isfinite(actions).all()
    assert (policy.model.iip is None) == (switch.get("use_iip") is False)
    assert (policy.model.hip is None) == (switch.get("use_hip") is False)
    assert (policy.model.state_ada is not None) == bool(switch.get("state_adaln"))
    assert (policy.model.clock is not None) == bool(switch.get("elapsed_time"))


def test_history_noise_perturbs_only_the_joint_stage(data, tmp_path):
    base = dict(TINY, iters=2, checkpoint_every=2)
    a = torch.load(MIND.train(data, MINDConfig(**base), tmp_path / "a", progress=False), weights_only=False)
    b = torch.load(
        MIND.train(data, MINDConfig(**base, history_noise=0.5), tmp_path / "b", progress=False),
        weights_only=False,
    )
    for k in a["vae"]:  # the VAE stage is trained before the noise is used: unchanged
        torch.testing.assert_close(a["vae"][k], b["vae"][k], rtol=0, atol=0)
    assert any(not torch.equal(a["ema"][k], b["ema"][k]) for k in a["ema"])
    with pytest.raises(ValueError, match="history_noise -0.1 must be >= 0"):
        MINDConfig(**TINY, history_noise=-0.1)


def test_extra_ema_decays_are_the_checkpoints_their_own_ema_decay_trains(data, tmp_path):
    base = dict(TINY, iters=4, checkpoint_every=2, ema_decay=0.5)
    both = MIND.train(data, MINDConfig(**base, ema_extra=[0.9]), tmp_path / "both", progress=False)
    # stopped halfway and resumed, the extra average continues where it was
    Trainer(data, MINDConfig(**base, ema_extra=[0.9]), tmp_path / "resumed", False, None).run(stop_after=2)
    resumed = Trainer(data, MINDConfig(**base, ema_extra=[0.9]), tmp_path / "resumed", False, None).run()
    alone = MIND.train(data, MINDConfig(**{**base, "ema_decay": 0.9}), tmp_path / "alone", progress=False)
    a, b = torch.load(both, weights_only=False), torch.load(alone, weights_only=False)
    extra = torch.load(both.parent / "model_ema0.9.pt", weights_only=False)
    again = torch.load(resumed.parent / "model_ema0.9.pt", weights_only=False)
    assert extra["config"] == b["config"] and extra["key"] == b["key"] and "ema_extra" not in a
    for k in b["ema"]:
        torch.testing.assert_close(extra["ema"][k], b["ema"][k], rtol=0, atol=0)
        torch.testing.assert_close(again["ema"][k], b["ema"][k], rtol=0, atol=0)
    assert any(not torch.equal(a["ema"][k], b["ema"][k]) for k in b["ema"])
    assert MIND.load(both.parent / "model_ema0.9.pt").cfg.ema_decay == 0.9
    for bad, msg in (
        ([1.5], r"decays in \(0, 1\)"),
        ([0.5], "repeats ema_decay 0.5"),
        ("x", "a list of decays"),
    ):
        with pytest.raises(ValueError, match=msg):
            MINDConfig(**base, ema_extra=bad)


def test_family_sampling_draws_every_family_equally_often(data):
    from methods.mind.train import Batches

    cache = TokenCache(load_backbone("minilm"))
    fam = data.episodes["family"]
    draws = {}
    for how in ("frames", "family"):
        b = Batches(data, MINDConfig(**TINY, sampling=how), cache)
        idx = b.draw(np.random.default_rng(0), 20000)
        draws[how] = fam.loc[b.windows.win_episode[idx]].value_counts(normalize=True)
    frames = fam.loc[b.windows.win_episode].value_counts(normalize=True)  # the same windows either way
    assert len(frames) >= 2 and frames.max() > 1.4 * frames.min()  # the fixture's families differ
    # about 500 draws per family: a share is within 0.005 of its expectation (4 sigma)
    np.testing.assert_allclose(draws["frames"][frames.index], frames, atol=0.005)
    np.testing.assert_allclose(draws["family"], 1 / len(frames), atol=0.005)
    with pytest.raises(ValueError, match="sampling 'clip'"):
        MINDConfig(**TINY, sampling="clip")


def test_delta_actions_are_targets_minus_the_joint_angles_of_the_state(data):
    from methods.mind.actions import ActionCodec, fit_delta
    from methods.mind.train import Batches

    cfg = MINDConfig(**TINY, action_space="delta")
    batches = Batches(data, cfg, TokenCache(load_backbone(cfg.text_encoder)))
    items = [batches.windows[i] for i in range(8)]
    acts, now = batches._raw([it["actions"] for it in items], [it["history"][-1] for it in items])
    codec = batches.codec
    x = codec.encode(acts, now)
    np.testing.assert_allclose(codec.decode(x, now), acts, atol=1e-6)
    # the model's target is the z-scored delta from the current joint angles
    q = joint_angles(now, data.stats["action_mean"], data.stats["action_std"])
    np.testing.assert_allclose(x * codec.delta.std + codec.delta.mean, acts - q[:, None], atol=1e-6)
    fitted = fit_delta(acts, now, data.stats)
    np.testing.assert_allclose(fitted["mean"], (acts - q[:, None]).reshape(-1, 69).mean(0))
    absolute = ActionCodec("absolute", batches.norm, data.stats)
    np.testing.assert_allclose(absolute.decode(absolute.encode(acts, now), now), acts, atol=1e-5)
    with pytest.raises(ValueError, match="action_space 'joint': 'absolute' or 'delta'"):
        MINDConfig(**TINY, action_space="joint")


def test_captions_empty_refused_long_truncated_with_a_warning(trained):
    policy = MIND.load(trained)
    with pytest.raises(ValueError, match="caption 1 is empty"):
        policy.begin(["a person waves", "  "], np.zeros((2, 358)), 0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        policy.begin(["a person waves " * 40], np.zeros((1, 358)), 0)
    assert any("truncated" in str(w.message) for w in caught)


def test_clip_text_encoder_from_a_local_directory(data, tmp_path):
    from transformers import CLIPTextConfig, CLIPTextModel, CLIPTokenizer

    from harness.text import load_backbone

    # no package ships CLIP weights: a tiny random CLIPTextModel with a minimal BPE vocabulary
    # (vocab.json + merges.txt), saved the way a user would save ViT-L/14's text encoder
    vocab = {
        "<|startoftext|>": 0,
        "<|endoftext|>": 1,
        "a</w>": 2,
        "person</w>": 3,
        "waves</w>": 4,
        "jumps</w>": 5,
    }
    for i, ch in enumerate("abcdefghijklmnopqrstuvwxyz"):
        vocab.setdefault(ch, 6 + i)
        vocab.setdefault(ch + "</w>", 40 + i)
    (tmp_path / "vocab.json").write_text(json.dumps(vocab))
    (tmp_path / "merges.txt").write_text("#version: 0.2\n")
    tok = CLIPTokenizer(str(tmp_path / "vocab.json"), str(tmp_path / "merges.txt"))
    tok.save_pretrained(tmp_path / "clip")
    cfg = CLIPTextConfig(vocab_size=len(vocab) + 10, hidden_size=24, intermediate_size=48, num_hidden_layers=1,
                         num_attention_heads=2, max_position_embeddings=32, eos_token_id=1, bos_token_id=0)  # fmt: skip
    CLIPTextModel(cfg).save_pretrained(tmp_path / "clip")
    backbone = load_backbone(f"clip:{tmp_path / 'clip'}")
    feats, mask = backbone.tokens(["a person waves", "a person jumps"])
    assert feats.shape[0] == 2 and feats.shape[2] == 24 and mask.dtype == torch.bool
    path = MIND.train(data, MINDConfig(**{**TINY, "iters": 2, "vae_iters": 2, "text_encoder": f"clip:{tmp_path / 'clip'}"}),
                      tmp_path / "run", progress=False)  # fmt: skip
    policy = MIND.load(path)
    policy.begin(["a person waves"], np.zeros((1, 358)), 0)
    assert policy.act(np.zeros((1, 16, 358))).shape == (1, 4, 69)
    with pytest.raises(ValueError, match="no CLIP text model here"):
        load_backbone(f"clip:{tmp_path}")


def test_bad_method_config_and_checkpoint_are_clear_errors(trained, tmp_path, capsys):
    assert "mind" in available_methods()
    code, err = _exit(["run", "--method", "nope"], capsys)
    assert code == 2 and "unknown method 'nope'; known: closd, " in err and ", mind, pdp, plan_track, " in err
    code, err = _exit(["train", "--method", "mind", "--config", "nope"], capsys)
    assert code == 2 and "no config 'nope'" in err and "cpu" in err and "paper" in err
    code, err = _exit(["train", "--method", "mind", "--set", "widht=3"], capsys)
    assert code == 2 and "unknown MINDConfig field(s) ['widht']" in err
    code, err = _exit(["train", "--method", "mind", "--set", "text_cond=film"], capsys)
    assert code == 2 and "text_cond 'film'" in err
    code, err = _exit(["run", "--method", "mind", "--guidance", "-2"], capsys)
    assert code == 2 and "--guidance -2.0: must be >= 0" in err
    code, err = _exit(["run", "--method", "mind", "--temperature", "-1"], capsys)
    assert code == 2 and "--temperature -1.0: must be >= 0" in err
    code, err = _exit(["run", "--method", "mind", "--no-such-option", "1"], capsys)
    assert code == 2 and "unrecognized arguments: --no-such-option" in err
    code, err = _exit(["train", "--method", "mind", "--set", "action_guidance=fast"], capsys)
    assert code == 2 and "MINDConfig.action_guidance expects float, got 'fast'" in err
    code, err = _exit(["train", "--method", "mind", "--set", "action_guidance=-1"], capsys)
    assert code == 2 and "action_guidance -1.0 must be >= 0" in err
    torch.save({"kind": "harness.method/1", "method": "pdp"}, tmp_path / "pdp.pt")
    with pytest.raises(CheckpointError, match="a checkpoint of method 'pdp', not 'mind'"):
        MIND.load(tmp_path / "pdp.pt")
    torch.save({"kind": "something else"}, tmp_path / "x.pt")
    with pytest.raises(CheckpointError, match="not a harness method checkpoint"):
        MIND.load(tmp_path / "x.pt")
    with pytest.raises(CheckpointError, match="no checkpoint here"):
        MIND.load(tmp_path / "missing")


def test_harness_run_end_to_end(data, trained, tmp_path, capsys):
    """train-evaluator -> run: rollouts, every metric, summary fields, a valid recording."""
    import subprocess

    from evaluators.contrastive import EvaluatorConfig
    from evaluators.training import train_evaluator
    from tests.test_evaluator import TINY as EV_TINY

    train_evaluator(
        data, tmp_path / "ev", EvaluatorConfig(**{**EV_TINY, "epochs": 2}), reps=2, progress=False
    )
    out = tmp_path / "run"
    argv = ["run", "--method", "mind", "--ckpt", str(trained), "--evaluator", str(tmp_path / "ev"), "--out", str(out),
            "--reps", "2", "--quiet", "--mm-texts", "3", "--mm-gens", "10"]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "mind" and summary["comparable"] is True
    assert summary["label"] == "MIND" and (out / "metrics.md").read_text().startswith("# MIND\n")
    for key in ("top1", "top2", "top3", "fid", "mm_dist", "diversity", "multimodality"):
        assert set(summary["metrics"][key]) == {"mean", "ci"}, key
    assert summary["metrics"]["pairs_per_rep"] == 40 and summary["rollouts"] == 80
    assert 0.0 <= summary["fall_rate"] <= 1.0 and "floating_mm" in summary["physics"]
    # per-family fall rates over the library families of the test clips, consistent with the total
    table = load_rollouts(out).group("main")
    assert (
        set(summary["fall_rate_by_family"]) == set(table["family"])
        and "" not in summary["fall_rate_by_family"]
    )
    counts = table["family"].value_counts()
    fell = sum(summary["fall_rate_by_family"][f] * n for f, n in counts.items())
    assert fell == pytest.approx(summary["fall_rate"] * len(table))
    assert summary["provenance"]["command"].startswith("harness run --method mind")
    rrd = out / "rollouts.rrd"
    assert summary["rrd"] == str(rrd) and rrd.stat().st_size > 0
    verify = subprocess.run(["rerun", "rrd", "verify", str(rrd)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    assert main(["replay", "--rollouts", str(out), "--out", str(tmp_path / "r.rrd"), "--limit", "2"]) == 0
    assert (tmp_path / "r.rrd").stat().st_size > 0

    # a validation run: the val captions of the evaluator's dataset, their Phys-GT as FID reference
    val = tmp_path / "val"
    argv = ["run", "--method", "mind", "--ckpt", str(trained), "--evaluator", str(tmp_path / "ev"), "--out", str(val),
            "--reps", "1", "--quiet", "--split", "val", "--data", str(data.root), "--action-guidance", "1"]  # fmt: skip
    assert main(argv) == 0
    vs = json.loads((val / "summary.json").read_text())
    assert (
        vs["split"] == "val"
        and vs["sampling"]["action_guidance"] == 1.0
        and vs["sampling"]["guidance"] == 3.5
    )
    val_clips = sorted(data.split_episodes("val", clean_only=True)["clip_id"])
    assert sorted(load_rollouts(val).table["clip_id"]) == val_clips
    # the FID reference of a val run embeds the val Phys-GT episodes, in the items' order
    ev = Evaluator.load(tmp_path / "ev")
    items, reference = val_items(ev, str(data.root))
    rows = data.split_episodes("val", clean_only=True)
    assert [it["episode_id"] for it in items] == list(rows["episode_id"])
    states = [data.states[data.episode_rows(e)] for e in rows["episode_id"]]
    np.testing.assert_allclose(reference, ev.embed_motions(states))
    code, err = _exit(["eval", "--rollouts", str(val), "--evaluator", str(tmp_path / "ev")], capsys)
    assert code == 2 and "rollouts of the val split" in err
    other = make_dataset(tmp_path / "other", seed=1)
    argv[argv.index(str(data.root))] = str(other.root)
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert (
        exc.value.code == 2
        and "a validation run needs the evaluator's own dataset" in capsys.readouterr().err
    )


def test_action_guidance_follows_guidance_unless_set(trained):
    assert MIND.load(trained).action_guidance == 3.5
    assert MIND.load(trained, guidance=0.0).action_guidance == 0.0  # text masked everywhere
    p = MIND.load(trained, action_guidance=1.0)
    assert (p.guidance, p.action_guidance) == (3.5, 1.0)


def _lively(policy):
    """The tiny model's EMA weights barely left their zero-initialised output layers, so its
    actions are all 0 whatever the noise; random weights (the same for every load) make them
    depend on the draw, which is what these tests compare."""
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for param in policy.model.parameters():
            param.copy_(0.3 * torch.randn(param.shape, generator=gen))
    return policy


def test_execute_runs_the_head_of_the_same_chunk_and_replans_sooner(trained):
    full, head = _lively(MIND.load(trained)), _lively(MIND.load(trained, execute=2))
    assert (full.chunk, head.chunk) == (4, 2)
    hist = np.repeat(np.random.default_rng(0).normal(size=(2, 1, 358)), 16, axis=1)
    for p in (full, head):
        p.begin(["a person waves", "a person jumps"], hist[:, 0], seed=5)
    chunk = full.act(hist)
    assert np.abs(chunk).max() > 0 and not np.array_equal(chunk[:, 0], chunk[:, 1])
    np.testing.assert_array_equal(head.act(hist), chunk[:, :2])  # same draw, its first 2
    items = [Item("a person waves", 9, "c0", "f0")]
    (r,) = rollout(head, [items], batch=1, seed=3, progress=False)
    assert r.states.shape == (9, 358)  # 9 frames from 2-action chunks: the loop cuts the last one
    for bad in (5, 0):
        with pytest.raises(ValueError, match=f"execute {bad}"):
            MIND.load(trained, execute=bad)
    with pytest.raises(ValueError, match="execute 0"):
        MINDConfig(**{**TINY, "execute": 0})


def test_elapsed_time_is_the_windows_frame_in_training_and_counted_by_the_policy(data, tmp_path):
    from methods.mind.train import Batches

    cfg = MINDConfig(**{**TINY, "iters": 2, "vae_iters": 2, "elapsed_time": True})
    b = Batches(data, cfg, TokenCache(load_backbone("minilm")))
    batch = b.sample(np.random.default_rng(0), 64, 0)
    idx = b.draw(np.random.default_rng(0), 64)  # the windows that batch drew
    np.testing.assert_array_equal(batch["frame"].numpy(), b.windows.win_t[idx])
    assert batch["frame"].min() < cfg.history <= batch["frame"].max()  # padded and unpadded windows
    policy = _lively(MIND.load(MIND.train(data, cfg, tmp_path, progress=False)))
    hist = np.repeat(np.random.default_rng(0).normal(size=(2, 1, 358)), 16, axis=1)
    texts = ["a person waves", "a person jumps"]
    policy.begin(texts, hist[:, 0], seed=5)
    assert policy.frame.tolist() == [0, 0]
    at0 = policy.act(hist)
    assert policy.frame.tolist() == [4, 4]
    policy.begin(texts, hist[:, 0], seed=5)
    policy.frame = np.array([0, 90])
    later = policy.act(hist)
    np.testing.assert_allclose(later[0], at0[0], atol=1e-6)  # same draw, same frame
    assert np.abs(later[1] - at0[1]).max() > 1e-3  # same draw and history, 3 s later: the clock acts
    (r,) = rollout(policy, [[Item("a person waves", 9, "c0", "f0")]], batch=1, seed=3, progress=False)
    assert policy.frame.tolist() == [8]  # asked at frames 0 and 4, each time with the newest state
    with pytest.raises(ValueError, match="frame index"):
        policy.model.adit_forward(torch.zeros(1, 4, 69), torch.zeros(1, dtype=torch.long),
                                  policy.text_c, torch.zeros(1, 16, 358), None, None)  # fmt: skip


def test_teacher_forcing_tells_a_clocked_policy_each_windows_frame(tmp_path):
    from studies.teacher_forced import action_error, windows

    data = _acting_dataset(tmp_path / "physgt")
    win = windows(data, "val", 32, 16, 4, seed=0)
    seen = {}

    class Clocked(_ExpertLookup):
        frame = np.zeros(0, np.int64)

        def act(self, state_history):
            seen["frame"] = self.frame.copy()
            return super().act(state_history)

    assert action_error(Clocked(data), win)["rms_rad"] == 0.0
    np.testing.assert_array_equal(seen["frame"], win["frames"])
    h = win["history"]
    for f, x in zip(win["frames"], h, strict=True):  # the FIFO padding says which frame it is
        pad = max(0, 15 - int(f))
        assert (x[:pad] == x[pad]).all() and (pad == 15 or not (x[pad + 1] == x[pad]).all())
    assert win["frames"].min() < 15 < win["frames"].max()


def test_overlap_continues_the_previous_chunks_unexecuted_actions(trained):
    policy = _lively(MIND.load(trained, execute=3, overlap=1))
    assert (policy.chunk, policy.overlap) == (3, 1)
    rng = np.random.default_rng(0)
    hist = np.repeat(rng.normal(size=(2, 1, 358)), 16, axis=1)
    policy.begin(["a person waves", "a person jumps"], hist[:, 0], seed=5)
    first = policy.act(hist)
    planned = policy._tail.copy()  # the 4th action of the first chunk, not executed
    second = policy.act(hist + rng.normal(scale=0.1, size=hist.shape))
    np.testing.assert_allclose(second[:, 0], planned[:, 0], atol=1e-5)
    assert not np.allclose(second[:, 1], first[:, 1])
    # a new episode starts without a plan to continue
    policy.begin(["a person waves", "a person jumps"], hist[:, 0], seed=5)
    np.testing.assert_array_equal(policy.act(hist), first)
    items = [Item("a person waves", 11, "c0", "f0")]
    (r,) = rollout(policy, [items], batch=1, seed=3, progress=False)
    assert r.states.shape == (11, 358)
    with pytest.raises(ValueError, match="overlap 1: at most chunk - execute"):
        MIND.load(trained, overlap=1)  # the whole chunk runs: nothing is left to overlap
    with pytest.raises(ValueError, match="overlap -1 must be >= 0"):
        MINDConfig(**{**TINY, "execute": 3, "overlap": -1})


def test_temperature_scales_the_starting_noise(trained):
    hist = np.repeat(np.random.default_rng(0).normal(size=(2, 1, 358)), 16, axis=1)

    def draw(policy, seed):
        policy.begin(["a person waves", "a person jumps"], hist[:, 0], seed=seed)
        return policy.act(hist)

    default, cold = _lively(MIND.load(trained)), _lively(MIND.load(trained, temperature=0.0))
    assert (default.temperature, cold.temperature) == (1.0, 0.0)
    # at temperature 0 DDIM (eta = 0) starts from zeros: the seed no longer matters
    np.testing.assert_array_equal(draw(cold, 1), draw(cold, 2))
    assert not np.array_equal(draw(default, 1), draw(default, 2))
    warm = _lively(MIND.load(trained, temperature=0.5))
    assert not np.array_equal(draw(default, 1), draw(warm, 1))
    np.testing.assert_array_equal(draw(default, 1), draw(_lively(MIND.load(trained, temperature=1.0)), 1))
    with pytest.raises(ValueError, match="temperature -0.5 must be >= 0"):
        MIND.load(trained, temperature=-0.5)


class _ExpertLookup:
    """A Policy that answers with the expert's recorded actions for the state it is in."""

    history, chunk = 16, 4

    def __init__(self, data):
        self.states, self.actions = np.asarray(data.states), np.asarray(data.actions)

    def begin(self, texts, initial_states, seed):
        pass

    def act(self, state_history):
        idx = [int(np.flatnonzero((self.states == s).all(1))[0]) for s in state_history[:, -1]]
        return np.stack([self.actions[i : i + self.chunk] for i in idx]).astype(np.float64)


def _acting_dataset(root):
    """make_dataset's layout, with a distinct random action in every frame."""
    from dataclasses import replace

    from harness.data.episodes import finalize, load_dataset, write_episode
    from tests.test_evaluator import _episode

    rng, order = np.random.default_rng(3), []
    for fam in range(6):
        signature = rng.normal(size=358)
        for k, split in enumerate(("train", "val", "val")):
            ep = _episode(rng, fam, k, split, signature)
            ep = replace(ep, actions=rng.normal(size=ep.actions.shape).astype(np.float32))
            write_episode(root, ep)
            order.append(ep.episode_id)
    finalize(root, order, {"synthetic": True})
    return load_dataset(root)


def test_teacher_forced_error_is_zero_for_the_expert_and_finite_for_mind(trained, tmp_path, capsys):
    from studies.teacher_forced import action_error, main, windows

    data = _acting_dataset(tmp_path / "physgt")
    win = windows(data, "val", 24, 16, 4, seed=0)
    assert win["history"].shape == (24, 16, 358) and win["actions"].shape == (24, 4, 69)
    zero = action_error(_ExpertLookup(data), win)
    assert zero["rms_rad"] == 0.0 and zero["legs_rms_rad"] == 0.0
    # one frame late is not the expert: the alignment of history and chunk is what is checked
    late = _ExpertLookup(data)
    late.actions = np.roll(late.actions, 1, axis=0)
    assert action_error(late, win)["rms_rad"] > 0.5
    out = tmp_path / "tf.json"
    assert main(["--ckpt", str(trained), "--data", str(data.root), "--windows", "8", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["windows"] == 8 and np.isfinite(res["rms_rad"]) and res["rms_rad"] > 0
    assert res["provenance"]["command"].startswith("python -m studies.teacher_forced --ckpt")
    with pytest.raises(SystemExit) as exc:  # bad input: a message naming it, exit 2
        main(["--ckpt", str(tmp_path / "none.pt"), "--data", str(data.root)])
    assert exc.value.code == 2 and "none.pt: no checkpoint here" in capsys.readouterr().err


def test_dit_prepared_memory_gives_the_same_values_bit_for_bit():
    """Sampling projects a memory's keys and values once (``DiT.prepare``) for all of its
    passes; the result must be what ``nn.MultiheadAttention`` gives for the same memory."""
    torch.manual_seed(0)
    dit = DiT(69, 4, 32, 2, 4).eval()
    for block in dit.blocks:  # adaLN-Zero starts every block as the identity: make them act
        torch.nn.init.normal_(block.ada[1].weight, std=0.05)
    torch.nn.init.normal_(dit.out.weight, std=0.05)
    x, k = torch.randn(5, 4, 69), torch.randint(0, 100, (5,))
    memory, pad = torch.randn(5, 11, 32), torch.zeros(5, 11, dtype=torch.bool)
    pad[:, 8:] = True
    cond = torch.randn(5, 32)
    a, ha = dit(x, k, memory, pad, cond)  # with gradients on: the path training takes
    with torch.inference_mode():
        b, hb = dit(x, k, cond=cond, prepared=dit.prepare(memory, pad))
    assert torch.equal(a.detach(), b) and torch.equal(ha.detach(), hb)


def test_iip_loss_leaves_out_intent_tokens_past_the_episode_end(data):
    """Near an episode's end the window repeats the last state: those intent tokens get no
    weight in IIP's loss (iip_future_mask), so IIP does not learn to hold still there."""
    from methods.mind.train import Trainer as MindTrainer

    cfg = MINDConfig(**TINY)
    tr = MindTrainer(data, cfg, "/nonexistent-not-written", False, None)
    rng = np.random.default_rng(0)
    b = tr.batches.sample(rng, 64, 0)
    d = cfg.downsample
    weight = b["future_mask"].view(64, -1, d).all(-1)
    frames_left = b["future_mask"].sum(1)
    # a token is kept exactly when its last frame is a real future frame
    assert torch.equal(weight.sum(1), frames_left // d)
    assert (~weight).any(), "the sample should reach some episode ends"


def test_the_text_masked_chain_has_no_text_in_mixed_guidance(trained):
    """HIP and IIP at scale 1 and ADiT guided: ADiT's text-masked branch must get HIP's and
    IIP's hidden states from text-masked samples, not their text-conditioned ones."""
    policy = MIND.load(trained, guidance=1.0, action_guidance=2.0)
    policy.begin(["a person waves", "a person jumps"], np.zeros((2, 358)), 0)
    assert not torch.equal(policy.hip_u, policy.hip_c)
    both = MIND.load(trained, guidance=1.0, action_guidance=1.0)
    both.begin(["a person waves", "a person jumps"], np.zeros((2, 358)), 0)
    assert torch.equal(both.hip_u, both.hip_c)  # unguided: no masked branch is ever run
