"""harness.budget: what a row's training cost, read from the checkpoint it rolled out."""

import json

from harness.budget import budget, of_checkpoint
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
