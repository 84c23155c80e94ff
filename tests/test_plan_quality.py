"""studies.plan_quality: the figures of a 2 s piece on pieces whose answers are known, and the
diagnostic end to end on a tiny motion library with a tiny (untrained) planner checkpoint."""

import json

import numpy as np
import pytest
import torch

from studies.plan_quality import PIECE, Pieces, main, run


@pytest.fixture(scope="module")
def pieces():
    return Pieces()


def _held(q0, n=PIECE):
    return np.repeat(q0[None], n, 0)


def test_figures_of_known_pieces(pieces, neutral):
    from harness.expert.reference import Reference
    from harness.motion.clip import MotionClip

    still = pieces.figures(neutral, _held(neutral))
    assert still["jump_2f_m"] == 0 and still["speed_m_s"] == 0 and still["drop_2f_m"] == 0
    assert abs(still["lowest_median_mm"]) < 1 and still["penetration_mm"] == 0 and still["floating_mm"] == 0
    assert still["airborne_frames"] == 0 and still["jump_logic_flights"] == 0

    tele = _held(neutral)
    tele[:, 0] += 0.3  # at the second frame the root is 0.3 m on, then stays: a teleport
    tele[0, 0] -= 0.15  # the first frame halfway, as the 15 -> 30 fps interpolation makes it
    f = pieces.figures(neutral, tele)
    assert f["jump_2f_m"] == pytest.approx(0.3) and f["speed_m_s"] == pytest.approx(0.0, abs=1e-12)

    walk = _held(neutral)
    walk[:, 0] += np.arange(1, PIECE + 1) / 30  # 1 m/s from the start
    f = pieces.figures(neutral, walk)
    assert f["jump_2f_m"] == pytest.approx(2 / 30) and f["speed_m_s"] == pytest.approx(1.0)

    for lift, frames, flights in ((0.05, PIECE, 1), (0.05, 4, 0)):
        up = _held(neutral)
        up[:frames, 2] += lift  # the whole body lifted: off the floor for `frames` frames
        f = pieces.figures(neutral, up)
        ref = Reference.from_clip(MotionClip.from_qpos("p", np.concatenate([neutral[None], up]), ["p"]),
                                  pieces.model)  # fmt: skip
        assert f["airborne_frames"] == frames == sum(b - a for a, b in ref.flights)
        assert f["jump_logic_flights"] == flights  # 4 frames < sync_min_frames (6): no jump logic
    assert f["lowest_median_mm"] == pytest.approx(0.0, abs=1)
    up = _held(neutral)
    up[:, 2] += 0.05
    assert pieces.figures(neutral, up)["lowest_median_mm"] == pytest.approx(50, abs=0.5)
    assert pieces.figures(neutral, up)["floating_mm"] == pytest.approx(45, abs=0.5)  # 5 mm tolerance

    sunk = _held(neutral)
    sunk[:, 2] -= 0.02  # feet 20 mm under the floor for the whole piece
    f = pieces.figures(neutral, sunk)
    assert f["lowest_median_mm"] == pytest.approx(-20, abs=0.5)
    assert f["penetration_mm"] == pytest.approx(15, abs=0.5) and f["drop_2f_m"] == pytest.approx(-0.02)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A 29-clip library (every clip in train) and an untrained planner saved as a final checkpoint."""
    from harness.motion.library import LibraryConfig, build_procedural_library
    from harness.text import load_backbone
    from methods.closd.config import ClosdConfig
    from methods.closd.model import Planner
    from methods.common import checkpoint as ck

    root = tmp_path_factory.mktemp("plan_quality")
    build_procedural_library(
        root / "motions", LibraryConfig(clips=29, seed=2, mirror=False), workers=1, progress=False
    )
    cfg = ClosdConfig(width=32, layers=1, heads=2, ffn=64, dropout=0.0, iters=10, ema_decay=0.9)
    width = load_backbone(cfg.text_encoder).width
    torch.manual_seed(cfg.seed)  # as the trainer makes its initial weights
    planner = Planner(cfg, width)
    ck.save(root / "model.pt", {
        "kind": ck.KIND, "method": "closd", "key": "tiny", "config": cfg.to_dict(), "data_hash": None,
        "text_width": width, "ema": planner.state_dict(), "frame_mean": [0.0] * 78, "frame_std": [1.0] * 78,
        "stage": "planner", "iteration": cfg.iters, "train_seconds": 0.0, "history": [], "provenance": {},
    })  # fmt: skip
    return root


def test_the_diagnostic_end_to_end(tiny):
    from harness.motion.store import load_library

    out = tiny / "pq.json"
    s = run(str(tiny / "model.pt"), str(tiny / "motions"), str(out), guidance=2.0, seeds=(0, 1), plans=2,
            closed_per_family=1, split="train", max_clips=4, texts=("someone walks straight ahead",),
            probe=True)  # fmt: skip
    saved = json.loads(out.read_text())
    assert saved["guidance"] == 2.0 and saved["provenance"]["config"]["guidance"] == 2.0
    clips = load_library(tiny / "motions")[:4]
    captions = {(c, cl.family) for cl in clips for c in cl.captions}
    fig = s["figures"]
    assert fig["neutral"]["all"]["n"] == 2 * len(captions)  # every distinct caption, once per seed
    assert fig["open_loop"]["all"]["n"] == len(captions)  # the replan, from the first seed
    assert s["closed_loop"]["rollouts"] == len({cl.family for cl in clips}) == fig["closed_loop"]["all"]["n"]
    assert set(fig["open_loop"]["by_boundary"]) == {"1"} and set(fig["neutral"]["by_boundary"]) == {"0"}
    # the library's own figures: its clips' first 2 s and the next, as they are
    for fam in {cl.family for cl in clips}:
        own = [cl.to_qpos() for cl in clips if cl.family == fam]
        want = [np.linalg.norm(q[PIECE * j + 2, :3] - q[PIECE * j, :3]) for q in own for j in range(2)
                if PIECE * j + PIECE < len(q)]  # fmt: skip
        got = fig["library"]["by_family"][fam]
        assert got["n"] == len(want) and got["jump_2f_m"]["mean"] == pytest.approx(np.mean(want))
        assert fig["neutral"]["by_family"][fam]["speed_over_library"] is None or np.isfinite(
            fig["neutral"]["by_family"][fam]["speed_over_library"]
        )
    assert set(s["texts"]["someone walks straight ahead"]["by_seed"]) == {"0", "1"}
    probe = s["probe"]
    # the EMA probe re-makes the initial weights from the seed: an EMA that is exactly those
    # weights is unchanged when their share is taken out (up to the round-off of (v - s v) / (1 - s),
    # which ten sampling steps carry to about 1e-6 of the jump; another init would move it by its size)
    assert probe["ema"]["initial_share"] == pytest.approx(0.9**10)
    assert probe["ema"]["jump_2f_m"]["shipped"] == pytest.approx(
        probe["ema"]["jump_2f_m"]["without_initial_share"], rel=1e-4
    )
    assert probe["interpolation"]["jump_1f_m"] == pytest.approx(
        probe["interpolation"]["jump_2f_m"] / 2, rel=0.2
    )


def test_cli(tiny, tmp_path, capsys):
    with pytest.raises(SystemExit) as err:
        main(["--help"])
    assert err.value.code == 0 and "--guidance" in capsys.readouterr().out
    out = tmp_path / "pq.json"
    assert main(["--ckpt", str(tiny / "model.pt"), "--motions", str(tiny / "motions"), "--split", "train",
                 "--max-clips", "1", "--seeds", "3", "--plans", "1", "--guidance", "1", "--out", str(out)]) == 0  # fmt: skip
    s = json.loads(out.read_text())
    assert s["seeds"] == [3] and s["guidance"] == 1.0 and s["closed_loop"] is None
    assert "plan_quality" in s["provenance"]["command"]
    with pytest.raises(SystemExit):
        main(["--motions", str(tiny / "motions"), "--split", "test", "--ckpt", str(tiny / "model.pt")])
