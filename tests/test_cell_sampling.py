"""A sweep cell's ``sampling`` (the val-chosen inference settings its runs use): passed to
``harness run``, keyed into the runs and not the training, checked against the method's own
options; the comparison table shows every row's open settings as its run used them."""

from __future__ import annotations

import json

import pytest

from harness.pipeline.sweep import plan
from harness.pipeline.sweep_file import read_sweep
from harness.pipeline.tables import render


def _sweep(
    tmp_path,
    closd_extra: str = "sampling = { guidance = 1.0 }\n",
    physgt_extra: str = "",
    name: str = "tuned",
):
    """The comparison sweep with no cell's own ``sampling`` (the project's file has the val
    choices), then ``closd_extra`` and ``physgt_extra`` in those two cells."""
    lines = open("configs/sweeps/comparison.toml").read().splitlines(keepends=True)
    text = "".join(line for line in lines if not line.startswith("sampling = "))
    text = text.replace('method = "closd"\n', 'method = "closd"\n' + closd_extra, 1)
    text = text.replace('method = "physgt"\n', 'method = "physgt"\n' + physgt_extra, 1)
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return read_sweep(path)


def test_a_cells_sampling_reaches_its_runs_and_keys_them_but_not_its_training(tmp_path):
    args = ("smoke", tmp_path / "physgt", tmp_path / "evaluator", tmp_path / "cache")
    plain = {
        (j.cell.name, j.kind): j
        for j in plan(_sweep(tmp_path, "", name="plain"), *args, only=["closd", "plan_track"])
    }
    tuned = {(j.cell.name, j.kind): j for j in plan(_sweep(tmp_path), *args, only=["closd", "plan_track"])}
    run = tuned[("closd", "run")].argv
    assert run[run.index("--guidance") + 1] == "1.0"
    assert (
        "--guidance" not in plain[("closd", "run")].argv
        and "--guidance" not in tuned[("plan_track", "run")].argv
    )
    assert tuned[("closd", "run")].key != plain[("closd", "run")].key  # another run
    assert tuned[("plan_track", "run")].key == plain[("plan_track", "run")].key  # the other cell's: unchanged
    assert tuned[("closd", "train")].key == plain[("closd", "train")].key  # the same planner


def test_a_sampling_option_the_method_lacks_is_refused_naming_cell_and_option(tmp_path):
    args = ("smoke", tmp_path / "physgt", tmp_path / "evaluator", tmp_path / "cache")
    with pytest.raises(ValueError, match=r"cell closd: sampling option 'schedule' is not one of closd's"):
        plan(_sweep(tmp_path, 'sampling = { schedule = "full" }\n'), *args, only=["closd"])
    with pytest.raises(ValueError, match="the Phys-GT row samples nothing"):
        plan(_sweep(tmp_path, "", "sampling = { guidance = 1.0 }\n"), *args, only=["physgt"])
    with pytest.raises(ValueError, match="sampling must be a table"):
        _sweep(tmp_path, "sampling = [1]\n")


def test_the_comparison_shows_each_rows_open_settings_as_its_run_used_them(tmp_path):
    cells = tmp_path / "cpu" / "comparison"
    cells.mkdir(parents=True)
    runs = {"physgt": ("physgt", {}), "pdp": ("pdp", {"guidance": 1.0}),
            "uniphys": ("uniphys", {"guidance": 2.5, "schedule": "pyramid"}),
            "closd": ("closd", {"loop": "closed", "guidance": 1.0}), "mind": ("mind", {"guidance": 1.0})}  # fmt: skip
    for name, (method, sampling) in runs.items():
        summary = {"method": method, "sampling": sampling, "metrics": {"top3": {"mean": 0.5, "ci": 0.01}},
                   "evaluator": {"data_hash": "d"}, "sweep": {"evaluator_hash": "e"}}  # fmt: skip
        (cells / f"{name}_seed0.json").write_text(json.dumps(summary))
    md = render(read_sweep("comparison"), "comparison", "cpu", tmp_path)["md"].split("The paper's numbers")[0]
    rows = {
        line.split(" | ")[0].strip("| "): line.split(" | ")
        for line in md.splitlines()
        if line.startswith("| ")
    }
    col = rows["row"].index("Open settings (val)")
    assert rows["UniPhys"][col] == "guidance 2.5, schedule pyramid"
    assert rows["CLoSD (ID tracker)"][col] == "guidance 1"  # its loop is no open setting
    assert rows["PDP"][col] == "none" and rows["MIND"][col] == "guidance 1" and rows["Phys-GT"][col] == "—"
    assert "chosen on val by one rule for every method" in md
