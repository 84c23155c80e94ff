"""Config, model, policy, trainer and plugin of the ``linear`` method: PD targets as a linear
map of the newest z-scored state, fitted to the expert's actions by behaviour cloning on the
harness's shared training workspace. It ignores the caption: a floor for a text-driven row,
and an example of everything a method needs (docs/add-a-method.md)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from harness.methods import SamplingOption
from methods.common.config import Need, TrainingConfig
from methods.common.plugin import MethodPlugin
from methods.common.workspace import Stage, Workspace

STATE, ACTION = 358, 69


@dataclass
class LinearConfig(TrainingConfig):
    batch: int = 256
    iters: int = 2000
    lr: float = 1e-2
    ridge: float = 0.0  # L2 weight on the map's weights

    method = "linear"

    def check(self, need: Need) -> None:
        need(self.ridge >= 0, f"ridge {self.ridge} must be >= 0")


class LinearPolicy:
    history, chunk = 1, 1

    def __init__(self, model: torch.nn.Linear, mean, std, scale: float):
        self.model, self.scale = model.eval(), float(scale)
        self.mean, self.std = torch.tensor(mean, dtype=torch.float32), torch.tensor(std, dtype=torch.float32)
        self.options = {"scale": self.scale}

    def begin(self, texts: list[str], initial_states: np.ndarray, seed: int) -> None:
        """The caption is not used."""

    def act(self, state_history: np.ndarray) -> np.ndarray:
        s = (torch.from_numpy(np.asarray(state_history[:, -1], np.float32)) - self.mean) / self.std
        return (self.scale * self.model(s)).numpy()[:, None].astype(np.float64)


class Trainer:
    def __init__(self, data, cfg: LinearConfig, out, progress: bool, provenance: dict | None):
        self.data, self.cfg = data, cfg
        rows = [data.episode_rows(e) for e in data.split_episodes("train").episode_id]
        self.states = np.concatenate([data.states[r] for r in rows]).astype(np.float32)
        self.actions = np.concatenate([data.actions[r] for r in rows]).astype(np.float32)
        self.mean, self.std = self.states.mean(0), np.maximum(self.states.std(0), 1e-6)
        torch.manual_seed(cfg.seed)
        self.model = torch.nn.Linear(STATE, ACTION)
        self.opt = torch.optim.Adam(self.model.parameters(), lr=cfg.lr)
        self.workspace = Workspace.of_run(out, "linear", cfg, data.data_hash, progress, provenance)

    def step(self, it: int, rng: np.random.Generator) -> dict[str, float]:
        i = rng.integers(len(self.states), size=self.cfg.batch)
        s = torch.from_numpy((self.states[i] - self.mean) / self.std)
        loss = ((self.model(s) - torch.from_numpy(self.actions[i])) ** 2).mean()
        loss = loss + self.cfg.ridge * (self.model.weight**2).sum()
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()
        return {"loss": loss.item()}

    def payload(self, final: bool) -> dict:
        out = {"config": self.cfg.to_dict(), "data_hash": self.data.data_hash, "model": self.model.state_dict(),
               "mean": self.mean.tolist(), "std": self.std.tolist()}  # fmt: skip
        if not final:
            out["resume"] = {"opt": self.opt.state_dict()}
        return out

    def restore(self, ckpt: dict) -> None:
        self.model.load_state_dict(ckpt["model"])
        self.opt.load_state_dict(ckpt["resume"]["opt"])


def train(data, cfg: LinearConfig, out, progress=True, provenance=None, stop_after=None):
    trainer = Trainer(data, cfg, out, progress, provenance)
    stage = Stage("fit", "linear", cfg.iters, trainer.step, cfg.checkpoint_every)
    return trainer.workspace.run([stage], trainer, stop_after)


class Linear(MethodPlugin):
    name = "linear"
    label = "Linear (example)"
    config_class = LinearConfig
    trainer = "harness_linear.plugin:train"
    config_dir = Path(__file__).parent  # cpu.toml: `harness train --method linear` (--config cpu)
    sampling_options = (SamplingOption("scale", float, "multiplies the PD targets (default 1)", "S", 0.0),)

    @classmethod
    def build(cls, ckpt: dict, cfg: LinearConfig, scale: float | None = None) -> LinearPolicy:
        model = torch.nn.Linear(STATE, ACTION)
        model.load_state_dict(ckpt["model"])
        return LinearPolicy(model, ckpt["mean"], ckpt["std"], 1.0 if scale is None else scale)
