"""``harness tune``: the one val rule for every method's open inference settings, the tuning
file's checks, and a tiny tuning end to end (cached, resumed, its val table written)."""

import json

import pytest

from harness.cli import main
from harness.pipeline.tune import choose, read_tuning
from tests.test_evaluator import make_dataset


def _fig(top3, fall, ci=0.02):
    return {"top3": top3, "top3_ci": ci, "fall_rate": fall, "fall_ci": ci}


def test_the_default_stays_unless_a_point_dominates_it_beyond_the_intervals():
    default = _fig(0.50, 0.20)
    # inside the intervals on both figures: no evidence, the default stays
    assert choose([default, _fig(0.53, 0.17)], 0)[0] == 0
    # better text, falls not worse beyond the margin: it replaces the default
    assert choose([default, _fig(0.56, 0.22)], 0)[0] == 1
    # fewer falls but less text beyond the margin (a setting that does less): refused
    chosen, why = choose([default, _fig(0.40, 0.05)], 0)
    assert chosen == 0 and why[1].startswith("top-3 lower")
    # more text but more falls beyond the margin: refused
    assert choose([default, _fig(0.70, 0.30)], 0)[0] == 0
    # several qualify: the highest top-3, then the lowest fall rate
    assert choose([_fig(0.60, 0.10), default, _fig(0.60, 0.05)], 1)[0] == 2
    assert choose([_fig(0.58, 0.20), default, _fig(0.50, 0.05)], 1)[0] == 0


def test_the_shipped_tuning_file_reads_and_every_default_is_a_grid_point():
    t = read_tuning("val")
    assert set(t.methods) >= {"mind", "uniphys", "closd", "plan_track"}
    for g in t.methods.values():
        assert g.points()[g.default_index()] == {**g.points()[0], **g.default}
    assert len(t.methods["uniphys"].points()) == 6


def test_a_variant_row_runs_its_method_and_must_name_its_checkpoint(tmp_path):
    from pathlib import Path

    from harness.pipeline.tune import plan

    path = tmp_path / "variants.toml"
    path.write_text('[rule]\nkind = "dominates_default"\n[methods.uniphys_raw]\nmethod = "uniphys"\n'
                    'default = {guidance = 2.5}\ngrid = {guidance = [1.0, 2.5]}\n')  # fmt: skip
    t = read_tuning(path)
    g = t.methods["uniphys_raw"]
    assert g.method == "uniphys" and g.variant and len(g.points()) == 2
    with pytest.raises(ValueError, match="a variant row of uniphys needs its checkpoint"):
        plan(
            t, Path("x"), Path("y"), tmp_path / "cache", only=["uniphys_raw"]
        )  # before it looks for the data
    skipped = []  # not named: left out, saying so (its training may not exist yet)
    with pytest.raises(ValueError, match="no Phys-GT dataset"):
        plan(t, Path("x"), Path("y"), tmp_path / "cache", skipped=skipped)
    assert len(skipped) == 1 and "needs its checkpoint" in skipped[0] and skipped[0].endswith("skipped")
    assert not read_tuning("val").methods["mind"].variant
    assert read_tuning("val").methods["uniphys_raw"].variant  # the comparison's variant row has its table


@pytest.mark.parametrize(
    "body, message",
    [
        ("[methods.nomethod]\ndefault = {guidance = 1.0}\ngrid = {guidance = [1.0]}", "unknown method"),
        ("[methods.mind]\ndefault = {sample_steps = 4}\ngrid = {sample_steps = [4, 8]}", "does not declare"),
        ("[methods.mind]\ndefault = {guidance = 3.5}\ngrid = {guidance = [1.0, 2.0]}", "not a point"),
        ("[methods.mind]\ndefault = {guidance = 1.0}\ngrid = {guidance = [1.0, -2.0]}", "guidance"),
        ("[methods.mind]\ngrid = {guidance = [1.0]}", "default must give"),
        (
            '[methods.mind_x]\nmethod = "nomethod"\ndefault = {guidance = 1.0}\ngrid = {guidance = [1.0]}',
            "method = 'nomethod': unknown method",
        ),
    ],
)
def test_a_bad_tuning_file_is_refused_naming_the_table(tmp_path, body, message):
    path = tmp_path / "bad.toml"
    path.write_text('[rule]\nkind = "dominates_default"\n' + body + "\n")
    with pytest.raises(ValueError, match=message) as err:
        read_tuning(path)
    assert str(path) in str(err.value)


def test_a_tiny_tuning_runs_its_points_on_val_resumes_and_writes_the_val_table(tmp_path, capsys):
    from evaluators.contrastive import EvaluatorConfig
    from evaluators.training import train_evaluator
    from tests.test_evaluator import TINY as EV_TINY

    data = make_dataset(tmp_path / "physgt")
    train_evaluator(data, tmp_path / "evaluator", EvaluatorConfig(**EV_TINY), reps=2, progress=False)
    tiny = {"width": 16, "depth": 1, "heads": 2, "text_layers": 1, "vae_width": 16, "vae_iters": 4,
            "vae_batch": 8, "iters": 4, "batch": 8, "warmup": 1, "checkpoint_every": 2, "train_steps": 10,
            "sample_steps": 2}  # fmt: skip
    sets = [a for k, v in tiny.items() for a in ("--set", f"{k}={v}")]
    assert main(["train", "--method", "mind", "--config", "cpu", "--data", str(tmp_path / "physgt"),
                 "--out", str(tmp_path / "mind"), "--quiet", *sets]) == 0  # fmt: skip
    ckpt = tmp_path / "mind" / "model.pt"
    file = tmp_path / "tiny.toml"
    file.write_text(f'name = "tiny"\nrun = ["--reps", "2", "--max-items", "40", "--batch", "64"]\n'
                    f'[rule]\nkind = "dominates_default"\n[methods.mind]\nckpt = "{ckpt}"\n'
                    'default = {guidance = 2.0}\ngrid = {guidance = [1.0, 2.0]}\n')  # fmt: skip
    args = [str(file), "--data", str(tmp_path / "physgt"), "--evaluator", str(tmp_path / "evaluator"),
            "--cache", str(tmp_path / "cache"), "--results", str(tmp_path / "results"), "--quiet"]  # fmt: skip
    capsys.readouterr()
    assert main(["tune", *args, "--dry-run"]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert [p["done"] for p in plan["mind"]["points"]] == [False, False]
    assert "--guidance 1.0" in plan["mind"]["points"][0]["command"]
    assert main(["tune", *args, "--jobs", "2"]) == 0
    doc = json.loads((tmp_path / "results" / "mind.json").read_text())
    assert doc["default"] == {"guidance": 2.0} and doc["chosen"] in ({"guidance": 1.0}, {"guidance": 2.0})
    assert [p["options"]["guidance"] for p in doc["points"]] == [1.0, 2.0]
    for p in doc["points"]:
        run = json.loads(open(p["summary"]).read())
        assert run["split"] == "val" and run["sampling"]["guidance"] == p["options"]["guidance"]
        assert 0 <= p["fall_rate"] <= 1 and p["pairs"] == 64 and p["top3_ci"] > 0
    table = (tmp_path / "results" / "mind.md").read_text()
    assert "| guidance | top-3 | falls |" in table and "(default)" in table and "Chosen:" in table
    capsys.readouterr()
    assert main(["tune", *args, "--dry-run"]) == 0  # both points are cached now
    assert [p["done"] for p in json.loads(capsys.readouterr().out)["mind"]["points"]] == [True, True]
    # another checkpoint named on the command line: its own points, not the cached ones
    other = tmp_path / "mind_other.pt"
    other.write_bytes(ckpt.read_bytes() + b"\0")
    assert main(["tune", *args, "--dry-run", "--ckpt", f"mind={other}"]) == 0
    points = json.loads(capsys.readouterr().out)["mind"]["points"]
    assert [p["done"] for p in points] == [False, False] and f"--ckpt {other}" in points[0]["command"]
    with pytest.raises(SystemExit):  # not a method of the file
        main(["tune", *args, "--dry-run", "--ckpt", "uniphys=x.pt"])
    assert "no [methods.uniphys]" in capsys.readouterr().err


def test_a_val_sweeps_choice_table_judges_every_cell_against_the_first_by_the_same_rule(tmp_path):
    from harness.pipeline.tables import make_tables

    cells = tmp_path / "cells" / "cpu" / "mind_choices"
    cells.mkdir(parents=True)

    def summary(top3, falls, split="val"):
        return {"split": split, "rollouts": 1000, "fall_rate": falls,
                "metrics": {"reps": 2, "pairs_per_rep": 500, "top3": {"mean": top3, "ci": 0.0}}}  # fmt: skip

    for name, (t, f) in {
        "shipped": (0.60, 0.15),
        "no_state_adaln": (0.61, 0.14),
        "hip_clean": (0.70, 0.14),
    }.items():
        (cells / f"{name}_seed0.json").write_text(json.dumps(summary(t, f)))
    written = make_tables(["mind_choices"], "cpu", str(tmp_path / "cells"), str(tmp_path / "out"))
    doc = json.loads((tmp_path / "out" / "mind_choices_choice.json").read_text())
    assert doc["default"] == "shipped" and doc["chosen"] == "hip_clean" and doc["complete"] is False
    table = next(p for p in written if p.suffix == ".md").read_text()
    assert "within the intervals of the default" in table and "not run yet" in table
    (cells / "w192_seed0.json").write_text(json.dumps(summary(0.9, 0.0, split="test")))
    with pytest.raises(ValueError, match="choices are made on val"):
        make_tables(["mind_choices"], "cpu", str(tmp_path / "cells"), str(tmp_path / "out"))
