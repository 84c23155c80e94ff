"""Joined episodes (``harness collect --joins K``, harness.motion.joins): two library clips
joined into one reference with a transition, tracked by the expert, their second part a
segment whose captions MIND's ``switch_captions`` draws like a composition's."""

import json

import numpy as np
import pytest

from harness.cli import main
from harness.data.episodes import load_dataset
from harness.data.windows import CaptionDraw, WindowDataset
from harness.expert.collect import CollectConfig, episode_plan, join_index
from harness.motion.clip import MotionClip
from harness.motion.joins import Partners, join_clips
from harness.motion.store import load_library
from harness.sim import rotations as rot
from methods.mind.train import joined_segments
from tests.test_expert import tiny_library  # noqa: F401 (a fixture)


def _turned(clip: MotionClip, yaw: float, shift=(2.0, -1.0)) -> MotionClip:
    """``clip`` turned by ``yaw`` about the vertical and moved: another heading and place."""
    q = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    pos = clip.root_pos @ rot.yaw_mat(np.array(yaw)).T + np.array([*shift, 0.0])
    return MotionClip(clip.clip_id + "t", pos, rot.quat_mul(np.broadcast_to(q, clip.root_quat.shape), clip.root_quat),
                      clip.joint_quat, clip.captions, family=clip.family, split=clip.split)  # fmt: skip


def test_a_join_continues_where_the_first_clip_ends_with_the_second_re_anchored(tiny_library):  # noqa: F811
    clips = load_library(tiny_library)
    a = clips[0]
    b = _turned(next(c for c in clips if c.family != a.family), 1.0)
    j = join_clips(a, b, blend=10)
    start = a.num_frames
    assert j.num_frames == a.num_frames + 10 + b.num_frames and j.params["join"]["start"] == start
    assert j.params["join"]["family"] == b.family and j.params["join"]["captions"] == b.captions
    assert j.family == a.family and j.split == a.split and j.clip_id == f"{a.clip_id}_then_{b.clip_id}"
    np.testing.assert_allclose(j.root_pos[:start], a.root_pos)
    np.testing.assert_allclose(j.joint_quat[:start], a.joint_quat)
    second = start + 10
    # the second clip begins where the first ended, facing its way, at its own height
    np.testing.assert_allclose(j.root_pos[second, :2], a.root_pos[-1, :2], atol=1e-9)
    assert abs(j.root_pos[second, 2] - b.root_pos[0, 2]) < 1e-9
    assert abs(rot.heading_angle(j.root_quat[second]) - rot.heading_angle(a.root_quat[-1])) < 1e-6
    # and moves as it did, turned: its displacements keep their lengths, its joints their rotations
    np.testing.assert_allclose(np.linalg.norm(np.diff(j.root_pos[second:], axis=0), axis=1),
                               np.linalg.norm(np.diff(b.root_pos, axis=0), axis=1), atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(j.joint_quat[second:], b.joint_quat)
    # the transition: no step larger than the whole change spread over it
    q = j.to_qpos()[start - 1 : second + 1, 7:]
    steps = np.abs(np.diff(q, axis=0)).max(axis=1)
    assert steps.max() <= np.abs(q[-1] - q[0]).max() / 11 * 1.5 + 1e-6
    assert all(c.endswith(b.captions[i % len(b.captions)].rstrip(". ")) for i, c in enumerate(j.captions))
    with pytest.raises(ValueError, match="blend -1"):
        join_clips(a, b, blend=-1)


def test_the_partner_is_of_another_family_drawn_from_the_seed(tiny_library):  # noqa: F811
    clips = [c for c in load_library(tiny_library) if c.split == "train"]
    c = clips[0]
    picks = [Partners(clips).of(c, k, 0) for k in range(1, 9)]
    assert all(p.family != c.family and p.split == c.split for p in picks)
    assert [p.clip_id for p in picks] == [
        Partners(list(reversed(clips))).of(c, k, 0).clip_id for k in range(1, 9)
    ]
    assert len({p.family for p in picks}) > 1
    assert Partners([x for x in clips if x.family == c.family]).of(c, 1, 0) is None


def test_only_train_clips_get_joined_episodes_and_a_config_without_them_is_unchanged(tiny_library):  # noqa: F811
    clips = load_library(tiny_library)
    train = next(c for c in clips if c.split == "train")
    held = next(c for c in clips if c.split != "train")
    cfg = CollectConfig(noisy=1, joins=2)
    assert [e for e, _, _ in episode_plan(train, cfg)][-2:] == [f"{train.clip_id}_j1", f"{train.clip_id}_j2"]
    assert all(join_index(e) is None for e, _, _ in episode_plan(held, cfg))
    assert [join_index(e) for e, _, _ in episode_plan(train, cfg)] == [None, None, 1, 2]
    assert "joins" not in CollectConfig().to_dict() and CollectConfig(joins=1).to_dict()["joins"] == 1


def test_collect_with_joins_tracks_them_and_their_second_part_is_a_segment(tiny_library, tmp_path, capsys):  # noqa: F811
    common = ["--motions", str(tiny_library), "--clips", "10", "--noisy", "0", "--workers", "1", "--quiet"]
    base, joined, fresh = tmp_path / "base", tmp_path / "joined", tmp_path / "fresh"
    assert main(["collect", *common, "--out", str(base)]) == 0
    assert main(["collect", *common, "--out", str(joined), "--base", str(base), "--joins", "1"]) == 0
    data = load_dataset(joined)
    eps = data.episodes
    joins = eps[eps["episode_id"].map(lambda e: join_index(e) is not None)]
    n_train = int((load_dataset(base).episodes["split"] == "train").sum())
    assert len(joins) == n_train > 0 and set(joins["split"]) == {"train"}
    summary = json.loads((joined / "summary.json").read_text())
    assert summary["join_episodes"] == n_train and summary["episodes"] == len(eps) - n_train
    assert summary["base_episodes_linked"] == len(eps) - n_train
    segs = joined_segments(data)
    for row in joins.itertuples():
        info = json.loads(row.extra)["join"]
        assert (
            row.clip_id == f"{info['first']}_then_{info['then']}"
            and segs[row.clip_id][0].start == info["start"]
        )
        assert row.family != info["family"]
    kept = joins[joins["success"]]
    assert len(kept) > 0  # some joins are tracked through the change
    # a window in a kept join's second part, drawn with segment captions, says the second clip's words
    on = WindowDataset(data, "train", seed=0, captions=CaptionDraw(segment=1.0), segments=segs)
    clip_of = eps["clip_id"].to_dict()
    hits = [on[i] for i in range(len(on)) if clip_of[int(on.win_episode[i])] in segs
            and int(on.win_t[i]) >= segs[clip_of[int(on.win_episode[i])]][0].start]  # fmt: skip
    assert hits and all(
        h["segment"] == 1 and h["text"] in segs[clip_of[h["episode"]]][0].captions for h in hits
    )
    # linked base + joins = the same dataset as collecting every episode again
    assert main(["collect", *common, "--out", str(fresh), "--joins", "1"]) == 0
    assert load_dataset(fresh).data_hash == data.data_hash
    with pytest.raises(SystemExit):
        main(["collect", *common, "--out", str(tmp_path / "bad"), "--joins", "-1"])
    assert "--joins must be >= 0" in capsys.readouterr().err
