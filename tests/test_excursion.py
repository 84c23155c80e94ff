"""``python -m studies.excursion``: how far out each family goes, a run against Phys-GT."""

import json

import numpy as np
import pytest

from evaluators.physics import root_excursion
from harness.rollout.store import Rollout, write_rollouts
from studies.excursion import MIN_REFERENCE_M, compare, main
from tests.test_evaluator import make_dataset


def _path(xs: list[float]) -> np.ndarray:
    """Body positions (T, 24, 3) whose pelvis moves along x through ``xs``."""
    pos = np.zeros((len(xs), 24, 3), np.float32)
    pos[:, 0, 0] = xs
    pos[:, :, 2] = 0.9
    return pos


def _rollout(family: str, xs: list[float], item: int, fall_frame: int = -1) -> Rollout:
    t = len(xs)
    return Rollout(caption=f"a person does {family}", states=np.zeros((t, 358), np.float32), body_pos=_path(xs),
                   qpos=np.zeros((t, 76), np.float32), item=item, family=family, fallen=fall_frame >= 0,
                   fall_frame=fall_frame)  # fmt: skip


def test_root_excursion_is_the_farthest_point_not_the_end():
    out_and_back = [0.0, 0.1, 0.3, 0.2, 0.0]
    assert root_excursion(_path(out_and_back)) == pytest.approx(0.3)
    assert root_excursion(_path([1.0, 1.0])) == 0.0  # measured from the start, not the origin
    assert root_excursion(np.zeros((0, 24, 3))) == 0.0


def test_excursion_cuts_a_fall_compares_with_physgt_and_leaves_in_place_families_without_a_ratio(
    tmp_path, capsys
):
    data = make_dataset(tmp_path / "physgt")
    test = data.split_episodes("test", clean_only=True)
    expect = {
        row.family: root_excursion(data.body_pos[row.row_offset : row.row_offset + row.row_count])
        for row in test.itertuples()
    }  # one test episode per family
    fam, other = sorted(expect)[:2]
    # a standing rollout that fell at frame 40 after sliding 5 m: only its first 40 - 15 frames count
    slide = [0.0] * 10 + [0.2] * 15 + list(np.linspace(0.2, 5.0, 20)) + [5.0] * 5
    rollouts = [
        _rollout(fam, slide, 0, fall_frame=40),
        _rollout(fam, [0.0, 0.4, 0.6, 0.6], 1),
        _rollout(fam, [0.0, 0.1], 2),
        _rollout("not_in_physgt", [0.0, 1.0], 3),
    ]
    write_rollouts(tmp_path / "run", rollouts, {"method": "test"})
    assert main([str(tmp_path / "run"), "--physgt", str(tmp_path / "physgt"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    run = out[fam]["run"]
    assert run == {"rollouts": 3, "falls": 1, "excursion_m": pytest.approx(0.2)}  # median of 0.2, 0.6, 0.1
    assert out[fam]["physgt"]["excursion_m"] == pytest.approx(expect[fam], rel=1e-6)
    assert out[fam]["ratio"] == pytest.approx(0.2 / expect[fam], rel=1e-6)
    assert out[other]["run"] is None and out[other]["ratio"] is None
    assert out["not_in_physgt"]["physgt"] is None
    # with no margin the fall's slide up to the fall frame counts
    assert main([str(tmp_path / "run"), "--physgt", str(tmp_path / "physgt"), "--margin", "0", "--json"]) == 0
    slid = json.loads(capsys.readouterr().out)[fam]["run"]["excursion_m"]
    assert slid == pytest.approx(0.6)  # now 0.6, 0.1 and the slide's (> 0.6) have median 0.6

    near = {"in_place": {"episodes": 3, "excursion_m": MIN_REFERENCE_M / 2}}
    mine = {"in_place": {"rollouts": 2, "falls": 0, "excursion_m": 0.3}}
    assert compare(mine, near)["in_place"]["ratio"] is None

    assert (
        main([str(tmp_path / "run"), "--physgt", str(tmp_path / "physgt"), "--out", str(tmp_path / "e.json")])
        == 0
    )
    table = capsys.readouterr().out
    saved = json.loads((tmp_path / "e.json").read_text())
    assert saved["by_family"] == out and saved["margin_s"] == 0.5
    assert saved["provenance"]["data_hash"] == data.data_hash
    assert saved["provenance"]["command"].startswith("python -m studies.excursion ")
    assert f"| {fam} | 1/3 | 0.20 |" in table
    with pytest.raises(SystemExit):
        main([str(tmp_path / "nothing"), "--physgt", str(tmp_path / "physgt")])
    assert "not a rollout directory" in capsys.readouterr().err
