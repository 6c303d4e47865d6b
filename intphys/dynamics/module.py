"""``DynamicsModule``: the thin LightningModule around the physics wrapper.

Glossary: B samples, H rollout steps, N packed free points (batch layout in
``intphys.dynamics.data``).

Each step rolls the simulator out over the batch's H frames from all-zero free-point
history (or observed history for the ground-truth-particle baseline) and applies
``rollout_loss``. With observed history, training perturbs the start state with
random-walk noise (``input_noise_m``, as learned simulators do): the velocities of the
history get the running sum of n_s independent increments, the start positions their
total, so the model learns to correct the kind of error its own rollouts make instead
of meeting it first at test time (docs/dynamics.md). It logs the loss terms, the
average neighbour count and the points clamped into the bounds, and a figure of
predicted vs. target points once per validation epoch. A NaN/Inf loss raises ``NonFiniteError`` naming the episodes and
frames of the batch; ``batch_origin`` carries the same text for the gradient guard.
The simulator's config is written into every checkpoint (``load_dynamics`` rebuilds it).
"""

from __future__ import annotations

from collections.abc import Mapping

import lightning as L
import torch

from intphys.dynamics.inference import SIMULATOR_KEY
from intphys.dynamics.losses import LossWeights, rollout_loss
from intphys.dynamics.physics import ParticleSimulator, StepInfo
from intphys.shared.training import NonFiniteError, optimizers


def random_walk_noise(pos: torch.Tensor, hist: torch.Tensor, std: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Perturb a start state as if its last n_s + 1 positions carried a random walk.

    pos (N, 3) metres, hist (N, n_s, 3) metres/frame, oldest first. Each history velocity
    gets the running sum of independent N(0, std^2 / n_s) increments (the newest one has
    standard deviation ``std``); the start position gets the sum of the velocity noise, so
    positions and velocities stay consistent. Returns the noisy (pos, hist).
    """
    n_s = hist.shape[1]
    vel_noise = torch.randn_like(hist).mul_(std / n_s ** 0.5).cumsum(dim=1)
    return pos + vel_noise.sum(dim=1), hist + vel_noise


class DynamicsModule(L.LightningModule):
    """Args: simulator; d_min (metres) for the spacing loss; loss: ``LossWeights`` fields;
    optimizer / scheduler: ``functools.partial`` factories (Hydra ``_partial_: true``;
    the parameters and the optimizer are filled in here, as in perception);
    observed_history: start free points from the batch's observed velocities (needs
    correspondence); input_noise_m: standard deviation (metres per model step) of the
    random-walk noise on the newest history velocity during training (0: off; used only
    with observed history); figure_steps: panels of the validation figure; thin_targets:
    how each target material is thinned to the predicted count before the Chamfer and
    EMD terms (None | random | fps; ``losses.py``)."""

    def __init__(self, simulator: ParticleSimulator, d_min: float, loss: Mapping, optimizer,
                 scheduler=None, observed_history: bool = False, input_noise_m: float = 0.0,
                 figure_steps: int = 4, thin_targets: str | None = None):
        super().__init__()
        self.simulator = simulator
        self.save_hyperparameters(ignore=["simulator", "optimizer", "scheduler"])
        self.optimizer_factory, self.scheduler_factory = optimizer, scheduler
        self.weights = LossWeights(**dict(loss))
        self.d_min = float(d_min)
        self.batch_origin = "origin unknown"
        self._figure = None

    # ---- rollout of a batch ------------------------------------------------------------

    def forward(self, batch: dict) -> tuple[list[torch.Tensor], StepInfo]:
        """Roll the batch out over its targets' horizon: H tensors (N, 3) and the StepInfo.

        With a warm-up (``batch["warmup"]`` W > 0, burn-in windows) the first W steps run
        without gradient and without a loss; the H predictions follow them.
        """
        sim = self.simulator
        pos, hist = batch["pos"], batch["hist"] if self.hparams.observed_history else None
        if hist is not None and self.training and self.hparams.input_noise_m > 0:
            pos, hist = random_walk_noise(pos, hist, float(self.hparams.input_noise_m))
        state = sim.init_state(pos, batch["kind"], batch["batch"], hist)
        info = StepInfo()
        seq, W = batch["shape_seq"], batch.get("warmup", 0)
        if W:
            # Burn-in: reach t0 on the model's own predictions, as an evaluation rollout does;
            # no gradient through the warm-up (truncated back-propagation).
            with torch.no_grad():
                state = sim.advance(state, seq[:sim.n_history + W], batch["shape_batch"], batch["n_samples"], W)[0]
        preds = sim.rollout(state, seq[W:], batch["shape_batch"], batch["n_samples"], len(batch["targets"]), info)
        return preds, info

    def _step(self, batch: dict, stage: str, batch_idx: int = 0) -> tuple[torch.Tensor, list[torch.Tensor]]:
        self.batch_origin = "; ".join(batch["origins"])
        preds, info = self(batch)
        # Training draws thinned targets from torch's seeded generator; validation and test
        # draw the same subsets every epoch, so val/loss compares epochs on equal terms.
        gen = None if stage == "train" else torch.Generator().manual_seed(batch_idx)
        terms = rollout_loss(preds, batch["kind"], batch["batch"], batch["targets"], batch["n_samples"],
                             self.simulator.materials, self.weights, self.d_min, batch["correspondence"],
                             position_scale=float(self.simulator.acc_scale),
                             thin=self.hparams.get("thin_targets"), generator=gen)
        loss = terms["loss"]
        if not torch.isfinite(loss):
            raise NonFiniteError(f"non-finite {stage} loss {loss.item()} "
                                 f"({ {k: float(v) for k, v in terms.items()} }) at epoch {self.current_epoch}: "
                                 f"{self.batch_origin}")
        B = batch["n_samples"]
        self.log(f"{stage}/loss", loss, batch_size=B, prog_bar=True)
        for name, value in terms.items():
            if name != "loss":
                self.log(f"{stage}/{name}", value, batch_size=B)
        self.log(f"{stage}/avg_neighbours", info.avg_neighbours, batch_size=B)
        self.log(f"{stage}/clamped", float(info.n_clamped), batch_size=B)
        return loss, preds

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor | None:
        loss = self._step(batch, "train")[0]
        # No term could be formed (every target frame empty): skip the batch, nothing to learn.
        return loss if loss.requires_grad else None

    def validation_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        loss, preds = self._step(batch, "val", batch_idx)
        if batch_idx == 0:
            self._keep_figure(batch, preds)
        return loss

    def test_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        return self._step(batch, "test", batch_idx)[0]

    # ---- figure --------------------------------------------------------------------------

    def _keep_figure(self, batch: dict, preds: list[torch.Tensor]) -> None:
        """Predicted vs. target points of the first sample at up to ``figure_steps`` steps."""
        H = len(preds)
        steps = sorted({round(i * (H - 1) / max(self.hparams.figure_steps - 1, 1))
                        for i in range(min(self.hparams.figure_steps, H))})
        first = batch["batch"] == 0
        self._figure = ([preds[k][first].detach().cpu().numpy() for k in steps],
                        [batch["targets"][k]["pos"][batch["targets"][k]["batch"] == 0].cpu().numpy() for k in steps],
                        batch["origins"][0])

    def on_validation_epoch_end(self) -> None:
        experiment = getattr(self.logger, "experiment", None) if self.logger else None
        if self._figure is None or not hasattr(experiment, "add_figure"):
            return
        from intphys.dynamics.figures import rollout_figure

        preds, targets, origin = self._figure
        experiment.add_figure("val/rollout", rollout_figure(preds, targets, origin), global_step=self.current_epoch)
        self._figure = None

    # ---- optimisation ------------------------------------------------------------------

    def configure_optimizers(self):
        return optimizers(self.parameters(), self.optimizer_factory, self.scheduler_factory)

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint[SIMULATOR_KEY] = self.simulator.config
