"""DAgger episodes (``harness collect --dagger``): a trained policy drives segments of the
rollout, the expert's action is recorded at every frame, only train clips get them, and the
collection's summary keeps the expert's figures apart from theirs."""

import json
from dataclasses import replace

import numpy as np
import pytest

from harness.cli import main
from harness.data.episodes import load_dataset
from harness.expert.collect import DAGGER_MIN_PREFIX, CollectConfig, Tracker, dagger_round, episode_plan
from harness.expert.dagger import checkpoint_hash
from methods.mind.config import MINDConfig
from methods.mind.plugin import MIND
from tests.test_evaluator import make_dataset
from tests.test_expert import _family_clip, tiny_library  # noqa: F401 (a fixture)
from tests.test_mind import TINY, _lively


@pytest.fixture(scope="module")
def policy_ckpt(tmp_path_factory):
    data = make_dataset(tmp_path_factory.mktemp("dagger_data") / "physgt")
    return MIND.train(data, MINDConfig(**TINY), tmp_path_factory.mktemp("dagger_mind"), progress=False)


def _cfg(ckpt, **kw) -> CollectConfig:
    return CollectConfig(noisy=0, dagger_checkpoints=(str(ckpt),), dagger_checkpoint_hashes=(checkpoint_hash(ckpt),),
                         **kw)  # fmt: skip


def test_the_policy_drives_its_segments_and_the_expert_labels_every_frame(policy_ckpt):
    tracker = Tracker(_cfg(policy_ckpt, dagger_share=0.5, dagger_segment=4))
    _lively(tracker.drivers[0].policy)  # the tiny model's own actions are all zero
    clip = _family_clip("raise_one_arm")
    clean, _, _, _ = tracker.run(clip, "c_0", noisy=False)
    ep, _, _, force = tracker.run(clip, "c_d1", noisy=True, dagger=True)
    assert force == 0.0
    drive = tracker.drivers[0].drive
    assert drive.any() and not drive.all()
    k0 = int(np.flatnonzero(drive)[0]) * 4  # the first frame the policy drives
    assert 0 < k0 < len(ep.states) - 1
    # up to k0 the expert drove both rollouts: the same states and recorded actions
    np.testing.assert_array_equal(ep.states[: k0 + 1], clean.states[: k0 + 1])
    np.testing.assert_array_equal(ep.actions[: k0 + 1], clean.actions[: k0 + 1])
    # at k0 the expert's action for that state is recorded, the policy's was executed
    assert not np.allclose(ep.states[k0 + 1], clean.states[k0 + 1])
    assert ep.noisy and ep.noise_std == 0.0
    assert ep.extra["dagger"]["policy_frames"] == tracker.drivers[0].frames_driven(
        int(ep.extra["frames_tracked"])
    )
    again, _, _, _ = tracker.run(clip, "c_d1", noisy=True, dagger=True)
    np.testing.assert_array_equal(again.states, ep.states)
    np.testing.assert_array_equal(again.actions, ep.actions)
    other, _, _, _ = tracker.run(clip, "e_d1", noisy=True, dagger=True)  # its own segment draw
    assert not np.array_equal(other.states, ep.states)


def test_a_dagger_episode_the_expert_cannot_save_keeps_its_rows_up_to_the_margin(policy_ckpt):
    clip = _family_clip("raise_one_arm")
    # the (random-weight) policy throws the body off within frames of its first segment (from
    # frame 32 with this draw), and the expert cannot bring it back
    cfg = _cfg(policy_ckpt, dagger_share=0.25, dagger_segment=8, fail_distance=0.3, dagger_max_attempts=1)
    dropping = Tracker(cfg)
    _lively(dropping.drivers[0].policy)
    lost, _, _, _ = dropping.run(clip, "c_d1", noisy=True, dagger=True)
    assert not lost.success and "failed_at" not in lost.extra["dagger"]
    fail = len(lost.states) - 1  # the frame whose step went past the failure distance
    assert fail + 1 - 3 >= DAGGER_MIN_PREFIX
    keeping = Tracker(replace(cfg, dagger_keep_prefix=3))
    _lively(keeping.drivers[0].policy)
    kept, _, _, _ = keeping.run(clip, "c_d1", noisy=True, dagger=True)
    assert kept.success and kept.extra["dagger"]["failed_at"] == fail
    np.testing.assert_array_equal(kept.states, lost.states[: fail + 1 - 3])
    np.testing.assert_array_equal(kept.actions, lost.actions[: fail + 1 - 3])
    assert kept.max_error_mm < lost.max_error_mm  # the frames going past it are not kept
    assert kept.extra["dagger"]["policy_frames"] == keeping.drivers[0].frames_driven(len(kept.states)) > 0
    # a failure before DAGGER_MIN_PREFIX + margin rows drops the episode as before
    dropping = Tracker(replace(cfg, dagger_keep_prefix=fail + 2 - DAGGER_MIN_PREFIX))
    _lively(dropping.drivers[0].policy)
    short, _, _, _ = dropping.run(clip, "c_d1", noisy=True, dagger=True)
    assert not short.success and len(short.states) == fail + 1


def test_only_train_clips_get_dagger_episodes_and_old_configs_stay_as_they_were(policy_ckpt):
    clip = _family_clip("raise_one_arm")
    cfg = _cfg(policy_ckpt)
    ids = [eid for eid, _, _ in episode_plan(replace(clip, split="train"), cfg)]
    assert ids == [f"{clip.clip_id}_0", f"{clip.clip_id}_d1"]
    assert [eid for eid, _, _ in episode_plan(replace(clip, split="test"), cfg)] == [f"{clip.clip_id}_0"]
    assert not [k for k in CollectConfig().to_dict() if k.startswith("dagger")]
    assert cfg.to_dict()["dagger_checkpoint_hashes"] == [checkpoint_hash(policy_ckpt)]
    two = replace(cfg, dagger_checkpoints=(str(policy_ckpt),) * 2)
    ids = [eid for eid, _, _ in episode_plan(replace(clip, split="train"), two)]
    assert ids[-2:] == [f"{clip.clip_id}_d1", f"{clip.clip_id}_d2"] and dagger_round(ids[-1]) == 2


def test_collect_with_dagger_reports_them_apart(tiny_library, policy_ckpt, tmp_path):  # noqa: F811
    out = tmp_path / "d"
    argv = ["collect", "--motions", str(tiny_library), "--out", str(out), "--clips", "6", "--noisy", "0",
            "--workers", "1", "--quiet", "--dagger-ckpt", str(policy_ckpt)]  # fmt: skip
    assert main(argv) == 0
    table = load_dataset(out).episodes
    dagger = table[table["episode_id"].str.endswith("_d1")]
    clean = table[~table["episode_id"].str.endswith("_d1")]
    assert len(clean) == 6 and set(dagger["clip_id"]) == set(clean[clean["split"] == "train"]["clip_id"])
    assert len(dagger) > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 6 and summary["dagger_episodes"] == len(dagger)
    assert summary["success_rate"] == pytest.approx(clean["success"].mean(), abs=1e-4)
    assert summary["dagger_success_rate"] == pytest.approx(dagger["success"].mean(), abs=1e-4)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["collect_config"]["dagger_checkpoint_hashes"] == [checkpoint_hash(policy_ckpt)]
    assert summary["dagger_success_rate_by_round"] == {"1": summary["dagger_success_rate"]}


@pytest.mark.parametrize(
    "extra,message",
    [
        (["--dagger-ckpt", "CKPT", "--dagger-ckpt", "nowhere.pt"], "nowhere.pt: no checkpoint here"),
        (["--dagger-ckpt", "CKPT", "--dagger-share", "0"], "--dagger-share must be in (0, 1]"),
        (["--dagger-ckpt", "CKPT", "--dagger-segment", "0"], "--dagger-segment must be >= 1"),
        (["--dagger-ckpt", "CKPT", "--dagger-method", "nope"], "unknown method 'nope'"),
        (["--dagger-ckpt", "CKPT", "--dagger-keep-prefix", "-1"], "--dagger-keep-prefix must be >= 0"),
        (["--dagger-keep-prefix", "30"], "--dagger-keep-prefix needs --dagger-ckpt"),
    ],
)
def test_collect_dagger_bad_input(tiny_library, policy_ckpt, tmp_path, capsys, extra, message):  # noqa: F811
    extra = [str(policy_ckpt) if e == "CKPT" else e for e in extra]
    with pytest.raises(SystemExit) as exc:
        main(["collect", "--motions", str(tiny_library), "--out", str(tmp_path / "d"), "--quiet", *extra])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_a_dagger_round_on_a_base_collects_only_its_own_episodes(tiny_library, policy_ckpt, tmp_path, capsys):  # noqa: F811
    common = ["--motions", str(tiny_library), "--clips", "6", "--noisy", "0", "--workers", "1", "--quiet"]
    dagger = ["--dagger-ckpt", str(policy_ckpt)]
    base, r1, fresh = tmp_path / "base", tmp_path / "r1", tmp_path / "fresh"
    assert main(["collect", *common, "--out", str(base)]) == 0
    assert main(["collect", *common, "--out", str(r1), "--base", str(base), *dagger]) == 0
    linked = sorted((base / "episodes").glob("*.npz"))
    for path in linked:
        assert (r1 / "episodes" / path.name).stat().st_ino == path.stat().st_ino
    summary = json.loads((r1 / "summary.json").read_text())
    assert summary["base_episodes_linked"] == len(linked) == 6 and summary["dagger_episodes"] > 0
    manifest = json.loads((r1 / "manifest.json").read_text())
    assert manifest["base"]["data_hash"] == load_dataset(base).data_hash
    # the same dataset as collecting every episode again
    assert main(["collect", *common, "--out", str(fresh), *dagger]) == 0
    assert load_dataset(r1).data_hash == load_dataset(fresh).data_hash
    # a base of another job is refused, naming it and what differs; round 2 may take round 1
    capsys.readouterr()
    two = [*dagger, *dagger]
    for k, (argv, message) in enumerate(
        [
            (["--noisy", "1", *two], f"--base {r1}: another collect config (noisy differ)"),
            (["--dagger-share", "0.5", *two], "another collect config (dagger_share differ)"),
            (["--seed", "3", *two], "another collect config (seed differ)"),
            (["--base", str(tmp_path / "none"), *two], f"--base {tmp_path / 'none'}: no manifest.json"),
            (
                [],
                "DAgger checkpoints ['"
                + checkpoint_hash(policy_ckpt)
                + "'] are not the first of this job's []",
            ),
        ]
    ):
        with pytest.raises(SystemExit) as exc:
            main(["collect", *common, "--out", str(tmp_path / f"bad{k}"), "--base", str(r1), *argv])
        assert exc.value.code == 2
        assert message in capsys.readouterr().err
