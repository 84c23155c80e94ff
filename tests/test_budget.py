"""harness.budget: what a row's training cost, read from the checkpoint it rolled out."""

import json

import pytest

from harness.budget import budget, of_checkpoint, read_rates, timed_hours
from harness.resolve import SHIPPED
from methods.common.checkpoint import load


def test_the_budget_of_a_checkpoint_is_its_stages_batch_tensors_and_hours():
    ckpt = load(SHIPPED / "mind" / "cpu" / "model.pt")
    b = of_checkpoint(ckpt)
    cfg = ckpt["config"]
    assert b["stages"] == {"vae": cfg["vae_iters"], "joint": cfg["iters"]}
    assert b["iterations"] == f"{cfg['vae_iters']:,} + {cfg['iters']:,}" and b["batch"] == cfg["batch"]
    # the weights it samples with: the denoiser's EMA and the intent VAE (statistics are lists)
    assert b["parameters"] == sum(t.numel() for part in ("ema", "vae") for t in ckpt[part].values())
    assert b["train_hours"] == round(ckpt["train_seconds"] / 3600, 2)


def test_a_run_s_budget_as_recorded_else_from_its_checkpoint_else_the_shipped_one_of_its_data():
    shipped = SHIPPED / "pdp" / "cpu" / "model.pt"
    data_hash = load(shipped)["data_hash"]
    assert budget({"budget": {"train_hours": 1.5}}) == {"train_hours": 1.5}
    assert budget({"method": "stand", "checkpoint": None}) is None
    own = budget({"method": "pdp", "checkpoint": str(shipped)})
    assert own["source"] == str(shipped) and own["batch"] == load(shipped)["config"]["batch"]
    gone = {"method": "pdp", "checkpoint": "runs/gone/model.pt", "provenance": {"data_hash": data_hash}}
    fallback = budget(gone)
    assert fallback["source"].startswith(str(shipped)) and fallback["train_hours"] == own["train_hours"]
    other = json.loads(json.dumps(gone))
    other["provenance"]["data_hash"] = "another collection"
    assert budget(other) is None  # a shipped checkpoint of other data is not this run's


def _rates_file(tmp_path, runs: dict):
    path = tmp_path / "rates.json"
    path.write_text(json.dumps({"runs": runs}))
    return path


def test_timed_costs_pool_a_row_s_repeats_stage_by_stage_and_price_its_stages_in_order(tmp_path):
    path = _rates_file(tmp_path, {
        "mind": {"stages": {"vae": {"iterations": 150, "seconds": 60}, "joint": {"iterations": 100, "seconds": 50}}},
        "mind2": {"row": "mind", "stages": {"vae": {"iterations": 50, "seconds": 30},
                                            "joint": {"iterations": 300, "seconds": 130}}},
        "pdp": {"stages": {"PDP": {"iterations": 10, "seconds": 4}}},
    })  # fmt: skip
    rates = read_rates(path)
    assert rates == {"mind": [90 / 200, 180 / 400], "pdp": [0.4]}
    assert timed_hours({"vae": 1000, "joint": 8000}, rates["mind"]) == (1000 * 0.45 + 8000 * 0.45) / 3600
    assert timed_hours({"vae": 1000, "joint": 8000}, rates["pdp"]) is None  # stages and rates do not pair


def test_a_rates_file_that_does_not_hold_timings_names_the_run(tmp_path):
    with pytest.raises(ValueError, match="run pdp: each stage needs seconds and iterations"):
        read_rates(_rates_file(tmp_path, {"pdp": {"stages": {"PDP": {"iterations": 10}}}}))
    with pytest.raises(ValueError, match="run mind2: 1 stages, another timing of mind has 2"):
        read_rates(_rates_file(tmp_path, {
            "mind": {"stages": {"a": {"iterations": 1, "seconds": 1}, "b": {"iterations": 1, "seconds": 1}}},
            "mind2": {"row": "mind", "stages": {"a": {"iterations": 1, "seconds": 1}}},
        }))  # fmt: skip
    with pytest.raises(ValueError, match="not a rates file"):
        read_rates(tmp_path / "none.json")


def _cell(tmp_path, name: str, method: str, stages: dict, hours: float) -> None:
    cells = tmp_path / "cpu" / "comparison"
    cells.mkdir(parents=True, exist_ok=True)
    summary = {"method": method, "metrics": {}, "physics": {}, "evaluator": {"data_hash": "d"},
               "sweep": {"evaluator_hash": "e"},
               "budget": {"iterations": " + ".join(map(str, stages.values())), "batch": 64, "parameters": 10,
                          "train_hours": hours, "stages": stages}}  # fmt: skip
    (cells / f"{name}_seed0.json").write_text(json.dumps(summary))


def test_the_budget_ratio_is_taken_between_timed_hours_when_the_profile_names_a_rates_file(tmp_path):
    from harness.pipeline.sweep_file import read_sweep
    from harness.pipeline.tables import render

    rates = _rates_file(tmp_path, {
        "mind": {"stages": {"vae": {"iterations": 10, "seconds": 5}, "joint": {"iterations": 10, "seconds": 5}}},
        "closd": {"stages": {"planner": {"iterations": 10, "seconds": 2}}},
    })  # fmt: skip
    _cell(tmp_path, "mind", "mind", {"vae": 1000, "joint": 9000}, hours=4.0)  # timed 10,000 x 0.5 s
    _cell(tmp_path, "closd", "closd", {"planner": 20000}, hours=1.0)  # timed 20,000 x 0.2 s
    _cell(tmp_path, "plan_track", "plan_track", {"planner": 20000}, hours=1.0)  # CLoSD's planner's rates
    _cell(tmp_path, "pdp", "pdp", {"pdp": 5000}, hours=2.0)  # no rates of its own: no ratio
    lines = open("configs/sweeps/comparison.toml").read().splitlines(keepends=True)
    text = "".join(x for x in lines if not x.startswith("rates = "))  # the project's own rates left out
    measured, timed = tmp_path / "measured.toml", tmp_path / "timed.toml"
    measured.write_text(text)
    timed.write_text(text.replace("[profiles.cpu]\n", f'[profiles.cpu]\nrates = "{rates}"\n', 1))

    def ratios(path) -> dict[str, str]:
        md = render(read_sweep(path), "comparison", "cpu", tmp_path)["md"]
        ours = md.split("\n\n")[1]  # the table, not the paper's reference block
        rows = [line.split(" | ") for line in ours.splitlines() if line.startswith("| ")]
        return {r[0][2:]: r[-1].rstrip(" |") for r in rows[1:]}, md

    got, md = ratios(timed)
    assert got["MIND"] == "1.00" and got["CLoSD (ID tracker)"] == "0.80"
    assert got["plan-then-track (Kimodo++ analogue)"] == "0.80" and got["PDP"] == "—"
    assert "by timed hours" in md and str(rates) in md
    got, md = ratios(measured)  # no rates: the measured hours
    assert got["CLoSD (ID tracker)"] == "0.25" and got["PDP"] == "0.50" and "by the measured hours" in md
