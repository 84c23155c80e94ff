"""Captions that change mid-episode: the composition clips' later segments
(harness.motion.segments), the windows that take their captions (CaptionDraw.segment), MIND's
``switch_captions`` and ``paraphrase`` trained end to end (tiny), and the study's fixed pairs."""

import numpy as np
import pytest
import torch

from harness.data.episodes import Episode, finalize, load_dataset, write_episode
from harness.data.windows import CaptionDraw, WindowDataset, normalizer, resample
from harness.motion.captions import mirror_caption
from harness.motion.clip import MotionClip
from harness.motion.procedural.families import FAMILIES
from harness.motion.segments import COMPOSITIONS, later_segments, library_segments, time_factor
from harness.motion.store import write_library
from harness.sim.model import build_model
from harness.sim.pose import neutral_qpos
from methods.mind.config import MINDConfig
from methods.mind.plugin import MIND, read_checkpoint
from studies.caption_switch import PAIR_LISTS, pairs_of

PARAMS = {
    "walk_then_wave": {"side": "L", "steps": 3, "tempo": "slow"},
    "turn_then_walk": {"side": "R", "steps": 4, "tempo": "fast"},
    "squat_then_jump": {"reps": 2, "height": "high"},
}
TINY = dict(width=32, depth=1, heads=2, text_layers=1, vae_width=32, vae_iters=4, vae_batch=16, iters=4,
            batch=8, warmup=2, checkpoint_every=2, train_steps=20, sample_steps=4, dropout=0.0)  # fmt: skip


def _builder(family: str, params: dict):
    return FAMILIES[family].build(dict(params), np.random.default_rng(params["seed"]))


def _frames(family: str, params: dict) -> int:
    b = _builder(family, params)
    return int(round((b.T - 1) * time_factor(b, params.get("tempo", "normal")))) + 1


@pytest.mark.parametrize("family", sorted(COMPOSITIONS))
def test_a_composition_changes_behaviour_where_its_segment_starts(family):
    params = dict(PARAMS[family], seed=7, mirrored=False, kind="composition")
    (seg,) = later_segments(family, params)
    frames = _frames(family, params)
    assert 0.2 * frames < seg.start < 0.8 * frames
    assert seg.family == COMPOSITIONS[family][1] and len(seg.captions) == len(FAMILIES[seg.family].templates(
        COMPOSITIONS[family][2](params)))  # fmt: skip
    b = _builder(family, params)
    t = seg.start / 30.0 / time_factor(b, params.get("tempo", "normal"))  # back in the builder's seconds
    lands = sorted(s.t_land for s in b.steps)
    if family == "walk_then_wave":  # every step taken before, the waving arm up only after
        assert lands[-1] <= t + 1e-9
        raised = b.upper["L"][:, 2]
        assert raised[b.t <= t].max() < 0.0 < raised.max()
        assert all("left" in c and "right" not in c for c in seg.captions)
    if family == "turn_then_walk":  # the turn's steps on the spot, then the walk's forward
        before = [s for s in b.steps if s.t_land <= t + 1e-9]
        after = [s for s in b.steps if s.t_land > t + 1e-9]
        assert len(before) == 5 and len(after) == params["steps"] + 1
        assert max(np.linalg.norm(s.xy) for s in before) < 0.3 < np.linalg.norm(after[-1].xy - before[-1].xy)
        assert any("four" in c for c in seg.captions)
        assert all("slowly" not in c for c in seg.captions)  # the fast tempo's walk
    if family == "squat_then_jump":  # the crouch over, the jumps after
        assert b.pelvis_dz[b.t < t].min() < -0.2 and b.pelvis_dz[b.t >= t].min() > -1e-3
        assert all(t < f0 for f0, _ in b.flights)
        assert any("twice" in c or "two" in c for c in seg.captions)
    mirrored = later_segments(family, dict(params, mirrored=True))[0]
    assert mirrored.start == seg.start and mirrored.captions == tuple(mirror_caption(c) for c in seg.captions)


def _library(root, seed: int = 7):
    """A library of one clip per composition (standing still: the segments read the params)."""
    q = neutral_qpos(build_model())
    clips = []
    for i, (family, p) in enumerate(sorted(PARAMS.items())):
        params = dict(p, seed=seed + i, mirrored=False, kind="composition", variant=0)
        n = _frames(family, params)
        clips.append(MotionClip.from_qpos(f"P{i:05d}", np.tile(q, (n, 1)), [f"a person does {family}"],
                                          family=family, params=params, split="train"))  # fmt: skip
    clips.append(MotionClip.from_qpos("P00009", np.tile(q, (40, 1)), ["a person claps twice"], family="clap",
                                      params={"reps": 2, "where": "chest", "tempo": "normal", "seed": 1},
                                      split="train"))  # fmt: skip
    return write_library(root, clips, {"source": "procedural", "mirror": True}, {}), clips


def _dataset(root, motions, manifest_extra: dict | None = None):
    manifest, clips, path = motions
    rng = np.random.default_rng(0)
    order = []
    for clip in clips:
        for cid in (clip.clip_id, "M" + clip.clip_id):
            frames = clip.num_frames - 1  # an episode has a state per clip frame but the last
            caps = list(clip.captions) + [f"someone does {clip.family} well"]
            ep = Episode(
                episode_id=f"{cid}_0", clip_id=cid, split="train", family=clip.family, captions=caps, noisy=False,
                noise_std=0.0, success=True, gmpjpe_mm=10.0, max_error_mm=20.0, seconds=frames / 30,
                states=rng.normal(size=(frames, 358)).astype(np.float32),
                actions=rng.uniform(-0.5, 0.5, size=(frames, 69)).astype(np.float32),
                body_pos=rng.normal(size=(frames, 24, 3)).astype(np.float32), lowest=np.zeros(frames, np.float32),
                qpos=rng.normal(size=(frames, 76)).astype(np.float32),
            )  # fmt: skip
            write_episode(root, ep)
            order.append(ep.episode_id)
    extra = {"motion_library": str(path), "motion_data_hash": manifest["data_hash"]}
    finalize(root, order, {**extra, **(manifest_extra or {})})
    return load_dataset(root)


@pytest.fixture(scope="module")
def motions(tmp_path_factory):
    root = tmp_path_factory.mktemp("switch") / "motions"
    return (*_library(root), root)


@pytest.fixture(scope="module")
def world(motions, tmp_path_factory):
    data = _dataset(tmp_path_factory.mktemp("switch_data") / "physgt", motions)
    return data, library_segments(motions[2])


def test_windows_in_a_later_segment_take_its_captions_and_off_is_unchanged(world):
    data, segments = world
    assert set(segments) == {f"{m}P0000{i}" for m in ("", "M") for i in range(3)}  # compositions only
    plain = WindowDataset(data, "train", seed=3)
    off = WindowDataset(data, "train", seed=3, captions=CaptionDraw(segment=0.0), segments=segments)
    on = WindowDataset(data, "train", seed=3, captions=CaptionDraw(segment=1.0), segments=segments)
    clip_of = data.episodes["clip_id"].to_dict()
    switched = 0
    for i in range(len(plain)):
        a, b, c = plain[i], off[i], on[i]
        assert a.keys() == b.keys() and "segment" not in a and a["text"] == b["text"]
        assert torch.equal(a["history"], c["history"]) and torch.equal(a["actions"], c["actions"])
        segs = segments.get(clip_of[a["episode"]], [])
        if segs and a["t"] >= segs[0].start:
            assert c["segment"] == 1 and c["text"] in segs[0].captions
            switched += 1
        else:
            assert c["segment"] == 0 and c["text"] == a["text"]
    assert switched > 100
    # the segment's HIP target: its own states, resampled as a whole episode's
    k = next(k for k, segs in enumerate(on._segments) if segs)
    lo, hi = on.segment_bounds(k, 1)
    row = int(on._ep_row[k])
    off_k = int(on._offset[k])
    want = resample(
        normalizer(data).norm_state(np.asarray(data.states[off_k + lo : off_k + hi], np.float64)), 16
    )
    np.testing.assert_allclose(on.segment_sequences(16)[(row, 1)], want.astype(np.float32))
    assert hi == int(on._frames[k]) and lo == segments[clip_of[row]][0].start
    with pytest.raises(ValueError, match="needs segments"):
        WindowDataset(data, "train", captions=CaptionDraw(segment=0.5))
    with pytest.raises(ValueError, match=r"CaptionDraw.segment = 2"):
        CaptionDraw(segment=2)


def test_mind_trains_with_switch_captions_and_paraphrases_and_old_configs_load(world, tmp_path):
    data, _ = world
    cfg = MINDConfig(**TINY, paraphrase=0.5, paraphrases_per_caption=3, switch_captions=0.5)
    ckpt = read_checkpoint(MIND.train(data, cfg, tmp_path / "on", progress=False), "mind")
    assert ckpt["config"]["switch_captions"] == 0.5 and ckpt["config"]["paraphrases_per_caption"] == 3
    policy = MIND.load(tmp_path / "on" / "model.pt")
    assert policy.cfg.paraphrase == 0.5 and policy.can_change_text
    # off: the key of a config from before the fields (a resume point, a pipeline stage) is unchanged
    plain = MINDConfig(**TINY)
    assert not {"paraphrase", "paraphrases_per_caption", "switch_captions"} & set(plain.to_dict())
    assert MINDConfig(**plain.to_dict()) == plain  # a checkpoint without the fields loads with them off
    with pytest.raises(ValueError, match="switch_captions 1.5: a probability"):
        MINDConfig(**TINY, switch_captions=1.5)
    with pytest.raises(ValueError, match="paraphrases_per_caption = 0"):
        MINDConfig(**TINY, paraphrase=0.2, paraphrases_per_caption=0)


def test_switch_captions_need_the_library_the_data_came_from(motions, tmp_path):
    for extra, match in (({"motion_library": ""}, "field motion_library"),
                         ({"motion_data_hash": "0" * 16}, "field motion_data_hash")):  # fmt: skip
        data = _dataset(tmp_path / match.split()[-1], motions, extra)
        with pytest.raises(ValueError, match=match):
            MIND.train(data, MINDConfig(**TINY, switch_captions=0.5), tmp_path / "x", progress=False)


def test_the_studys_pair_lists_are_disjoint_and_fixed():
    a, b = (set(PAIR_LISTS[k]) for k in ("choose", "report"))
    assert not a & b and len(a) == len(b) == 6 and a | b <= set(FAMILIES)
    for name in PAIR_LISTS:
        pairs = pairs_of(name)
        assert len(pairs) == 30 == len(set(pairs)) and all(x != y for x, y in pairs)
    with pytest.raises(ValueError, match="--pairs"):
        pairs_of("both")
