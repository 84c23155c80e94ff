import json

import pytest

from studies.travel import locomotion_families, main, travel


def test_travel_averages_the_locomotion_families_and_lists_those_that_all_fell(tmp_path, capsys):
    assert {"walk_forward", "jog", "side_step"} <= set(locomotion_families())
    assert "wave_one_hand" not in locomotion_families()
    physgt = {
        "root_speed_by_family": {"walk_forward": 0.4, "jog": 0.2, "side_step": 0.2, "wave_one_hand": 0.05}
    }
    run = {"root_speed_by_family": {"walk_forward": 0.12, "jog": 0.3, "wave_one_hand": 0.05}}
    out = travel(run, physgt)
    assert out["ratio_by_family"] == pytest.approx({"walk_forward": 0.3, "jog": 1.5, "wave_one_hand": 1.0})
    assert out["families"] == ["jog", "walk_forward"]  # the in-place family is not averaged
    assert out["mean_ratio"] == pytest.approx((0.3 + 1.5) / 2)
    assert out["no_rollout_stayed_up"] == ["side_step"]
    for name, summary in (("run", run), ("gt", physgt)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "summary.json").write_text(json.dumps(summary))
    assert main([str(tmp_path / "run"), str(tmp_path / "gt")]) == 0
    text = capsys.readouterr().out
    assert "| walk_forward (locomotion) | 0.30 |" in text and "locomotion mean: 0.90" in text
    assert "every rollout fell: side_step" in text
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "summary.json").write_text(json.dumps({"fall_rate": 0.1}))
    with pytest.raises(SystemExit):
        main([str(tmp_path / "old"), str(tmp_path / "gt")])
    assert "no root_speed_by_family (re-evaluate it with `harness eval`)" in capsys.readouterr().err
