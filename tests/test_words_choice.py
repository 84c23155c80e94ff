"""MIND's training-caption options chosen on val (studies.words_choice over
configs/sweeps/mind_words.toml): each flip's target, the rule, and the choice read back from
measurements already made."""

import json

import pytest

from harness.pipeline.sweep_file import Cell, read_sweep
from studies.words_choice import choose, decide, target_of


def figs(top3, falls, target, value, ci=0.05):
    return {
        "top3": top3,
        "top3_ci": 0.02,
        "fall_rate": falls,
        "fall_ci": 0.02,
        target: value,
        f"{target}_ci": ci,
    }


def test_each_flip_of_the_words_sweep_names_the_figure_it_aims_at():
    sweep = read_sweep("mind_words")
    assert [c.name for c in sweep.cells] == ["shipped", "paraphrase", "switch"]
    assert [target_of(c) for c in sweep.cells] == [None, "phrasings", "switches"]
    both = Cell("both", "both", "mind", {"paraphrase": 0.5, "switch_captions": 0.5})
    with pytest.raises(ValueError, match="more than one target"):
        target_of(both)


@pytest.mark.parametrize(
    ("cell", "adopt", "why"),
    [
        (figs(0.60, 0.15, "phrasings", 0.60), True, "qualifies"),  # target +0.2 beyond 0.1
        (figs(0.60, 0.15, "phrasings", 0.45), False, "within the intervals"),  # +0.05 inside 0.1
        (figs(0.50, 0.15, "phrasings", 0.80), False, "top-3 lower"),  # -0.10 beyond 0.04
        (figs(0.60, 0.25, "phrasings", 0.80), False, "falls more"),  # +0.10 beyond 0.04
        (figs(0.57, 0.18, "phrasings", 0.60), True, "qualifies"),  # the cost inside the intervals
    ],
)
def test_a_flip_is_adopted_only_for_its_target_beyond_the_intervals_at_no_cost_beyond_them(cell, adopt, why):
    default = figs(0.60, 0.15, "phrasings", 0.40)
    ok, reason = decide(default, cell, "phrasings")
    assert ok is adopt and why in reason


def test_the_choice_reads_each_cells_val_run_and_measurements_and_writes_its_table(tmp_path):
    cells = tmp_path / "cells" / "cpu" / "mind_words"
    cells.mkdir(parents=True)
    out = tmp_path / "choice"
    values = {  # cell: (top3, falls, phrasing accuracy, switch share)
        "shipped": (0.60, 0.15, 0.37, 0.24),
        "paraphrase": (0.61, 0.14, 0.60, 0.25),
        "switch": (0.59, 0.15, 0.38, 0.30),
    }
    for name, (t, f, acc, sw) in values.items():
        ckpt = str(tmp_path / name / "model.pt")
        summary = {"split": "val", "rollouts": 1000, "fall_rate": f, "checkpoint": ckpt,
                   "evaluator": {"dir": "runs/evaluator"},
                   "metrics": {"reps": 1, "pairs_per_rep": 512, "top3": {"mean": t, "ci": 0.0}}}  # fmt: skip
        (cells / f"{name}_seed0.json").write_text(json.dumps(summary))
        (out / name).mkdir(parents=True)
        (out / name / "phrasings.json").write_text(
            json.dumps({"checkpoint": ckpt, "nearest_family_accuracy": acc, "rollouts": 290})
        )
        (out / name / "switch.json").write_text(
            json.dumps({"checkpoint": ckpt, "switched": {"share": sw, "ci": 0.055, "n": 240}})
        )
    doc = choose("mind_words", "cpu", str(tmp_path / "cells"), out=str(out), progress=False)
    # paraphrase: +0.23 accuracy against a margin of about 0.11; switch: +0.06 against 0.11
    assert doc["adopted"] == {"paraphrase": 0.5}
    by = {r["cell"]: r for r in doc["rows"]}
    assert by["paraphrase"]["adopt"] and not by["switch"]["adopt"] and by["shipped"]["adopt"] is None
    table = (out / "choice.md").read_text()
    assert "qualifies" in table and 'Adopted: {"paraphrase": 0.5}' in table
    assert json.loads((out / "choice.json").read_text())["adopted"] == {"paraphrase": 0.5}
    assert doc["complete"]
    (cells / "switch_seed0.json").unlink()  # a flip not run yet is listed, and judged when it has run
    doc = choose("mind_words", "cpu", str(tmp_path / "cells"), out=str(out), progress=False)
    by = {r["cell"]: r for r in doc["rows"]}
    assert not doc["complete"] and by["switch"]["why"] == "not run yet" and not by["switch"]["adopt"]
    assert doc["adopted"] == {"paraphrase": 0.5}
    assert "not run yet" in (out / "choice.md").read_text() and "of the cells run so far" in (out / "choice.md").read_text()
    (cells / "shipped_seed0.json").rename(cells / "kept.json")  # the default itself must have run
    with pytest.raises(ValueError, match="cell shipped has 0 summaries"):
        choose("mind_words", "cpu", str(tmp_path / "cells"), out=str(out), progress=False)
    (cells / "kept.json").rename(cells / "shipped_seed0.json")
    (cells / "switch_seed0.json").write_text(json.dumps({"split": "test"}))
    with pytest.raises(ValueError, match="choices are made on val"):
        choose("mind_words", "cpu", str(tmp_path / "cells"), out=str(out), progress=False)


def test_a_flip_trained_on_other_data_is_read_from_its_own_cells_dir_first(tmp_path):
    """The joined-episode switch cell: its own sweep --out, the default from the plain one."""
    plain, joins, out = (
        tmp_path / "plain" / "cpu" / "mind_words",
        tmp_path / "joins" / "cpu" / "mind_words",
        tmp_path / "c",
    )
    for d in (plain, joins):
        d.mkdir(parents=True)
    for where, name, sw in ((plain, "shipped", 0.24), (plain, "paraphrase", 0.24), (plain, "switch", 0.25),
                            (joins, "switch", 0.60)):  # fmt: skip
        ckpt = str(where / f"{name}.pt")
        (where / f"{name}_seed0.json").write_text(json.dumps({
            "split": "val", "rollouts": 1000, "fall_rate": 0.15, "checkpoint": ckpt,
            "metrics": {"reps": 1, "pairs_per_rep": 512, "top3": {"mean": 0.6, "ci": 0.0}}}))  # fmt: skip
        cell_out = out / name
        cell_out.mkdir(parents=True, exist_ok=True)
        (cell_out / "phrasings.json").write_text(json.dumps({"checkpoint": ckpt, "nearest_family_accuracy": 0.37,
                                                             "rollouts": 290}))  # fmt: skip
        (cell_out / "switch.json").write_text(json.dumps({"checkpoint": ckpt,
                                                          "switched": {"share": sw, "ci": 0.055, "n": 240}}))  # fmt: skip
    doc = choose(
        "mind_words", "cpu", [str(tmp_path / "joins"), str(tmp_path / "plain")], out=str(out), progress=False
    )
    by = {r["cell"]: r for r in doc["rows"]}
    assert by["switch"]["checkpoint"].startswith(str(joins)) and by["switch"]["adopt"]
    assert doc["adopted"] == {"switch_captions": 0.5}
