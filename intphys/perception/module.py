"""PerceptionModule: trains encoder + conditioned field through the volume renderer.

Loss (per batch of rays):

    rgb  = mean over foreground rays of |C_pred - C_true|^2
    mask = binary cross-entropy between the ray's opacity (acc) and its foreground flag
    loss = rgb_weight * rgb + mask_weight * mask

Why a mask term: the images show the table and the sky behind the objects; both are
class 0 in the masks and are not what the read-out must find. Colour alone leaves the
density along background rays and inside silhouettes free (a diffuse cloud can
reproduce a colour), while the read-out keeps only voxels of high occupancy (0.99 at
paper scale). The masks are already inputs (they label the points), so supervising
opacity with them makes the field opaque on objects and empty elsewhere — a sharp
density field — and lets colour be fitted where it is defined, on foreground pixels.

Occupancy prior (``occupancy_weight`` > 0): rendering only needs the *integral* of
density along a ray to saturate, which a short training reaches with density spread
thinly over the whole hull interval — every voxel then has an occupancy far below the
read-out's 0.99 (1 - exp(-sigma * voxel), voxel = the read-out grid's cell) and the
cloud comes out empty. The prior turns the renderer's own transmittance into a
per-sample target on that one-voxel occupancy: 0 in front of the rendered surface
(light still passes), 1 behind it (the inside of an opaque object). Density becomes a
step at the surface and fills the objects, the way the read-out threshold expects; free
space seen through in any view wins over "hidden" (``occupancy_solid_weight`` < 1).

Validation (held-out views): loss, PSNR over foreground pixels, the PSNR of a constant
prediction (the mean foreground colour of the training images) on the same pixels,
and the IoU of (acc > 0.5) with the mask. Each validation epoch also logs the
rendered vs. true image, opacity and depth of one held-out view.

Glossary: B batch (frames), Vs source views, R rays per frame, H x W image size.
"""

from __future__ import annotations

import lightning as L
import torch
import torch.nn.functional as F
from lightning.pytorch.loggers import TensorBoardLogger
from torch import Tensor, nn
from torchmetrics.image import PeakSignalNoiseRatio

from intphys.perception.hull import MaskHull
from intphys.perception.views import encode_views
from intphys.shared.training import optimizers


def occupancy_prior(sigma: Tensor, trans_after: Tensor, evaluated: Tensor, voxel: float,
                    solid_weight: float) -> Tensor:
    """Pull each sample's one-voxel occupancy 1 - exp(-sigma * voxel) towards 0 where the
    ray still passes (light gets past the sample) and towards 1 behind the rendered
    surface (where it no longer does); mean over the evaluated samples.

    sigma, trans_after, evaluated (B, R, S); the target 1 - trans_after is not
    differentiated. ``solid_weight`` < 1 lets a view that sees past a point (free
    space) outvote views in which it is hidden (solid)."""
    occ = (-torch.expm1(-sigma * voxel)).clamp(1e-4, 1 - 1e-4)
    target = (1.0 - trans_after).detach()
    bce = -(solid_weight * target * occ.log() + (1.0 - target) * (1.0 - occ).log())
    w = evaluated.to(bce.dtype)
    return (bce * w).sum() / w.sum().clamp(min=1.0)


class PerceptionModule(L.LightningModule):
    """Args:
        encoder, field, renderer: the three parts (``PyramidEncoder``, ``ConditionedField``,
            ``VolumeRenderer``), built by the caller and passed in.
        optimizer, scheduler: ``functools.partial`` factories (Hydra ``_partial_: true``);
            the scheduler is stepped on ``monitor`` (ReduceLROnPlateau).
        rgb_weight, mask_weight: loss weights (see the module docstring).
        reference_rgb: constant colour for the baseline PSNR (3,).
        monitor: metric the scheduler watches.
        hull: render inside the visual hull of the source views' masks only (renderer.py).
        hull_dilate_px: mask dilation for that hull.
        occupancy_weight: weight of the occupancy prior (0: off).
        occupancy_voxel: length (m) the prior measures occupancy over: the read-out voxel.
        occupancy_solid_weight: weight of its "solid behind the surface" half.
    """

    def __init__(self, encoder: nn.Module, field: nn.Module, renderer: nn.Module, optimizer, scheduler=None,
                 rgb_weight: float = 1.0, mask_weight: float = 0.1, reference_rgb=(0.5, 0.5, 0.5),
                 monitor: str = "val/loss", hull: bool = True, hull_dilate_px: int = 1,
                 occupancy_weight: float = 0.0, occupancy_voxel: float = 0.02, occupancy_solid_weight: float = 0.3):
        super().__init__()
        self.save_hyperparameters(ignore=["encoder", "field", "renderer", "optimizer", "scheduler"])
        self.encoder, self.field, self.renderer = encoder, field, renderer
        self.optimizer_factory, self.scheduler_factory = optimizer, scheduler
        self.rgb_weight, self.mask_weight, self.monitor = float(rgb_weight), float(mask_weight), monitor
        self.use_hull, self.hull_dilate_px = bool(hull), int(hull_dilate_px)
        self.occupancy_weight, self.occupancy_voxel = float(occupancy_weight), float(occupancy_voxel)
        self.occupancy_solid_weight = float(occupancy_solid_weight)
        self.register_buffer("reference_rgb", torch.as_tensor(reference_rgb, dtype=torch.float32))
        self.val_psnr = PeakSignalNoiseRatio(data_range=1.0)
        self.val_psnr_const = PeakSignalNoiseRatio(data_range=1.0)
        self._iou = [0.0, 0.0]
        self.batch_origin = "origin unknown"

    # ---- forward ------------------------------------------------------------------------
    def hull(self, batch: dict) -> MaskHull | None:
        """The visual hull of the batch's source masks (None when disabled)."""
        if not self.use_hull:
            return None
        return MaskHull.from_masks(batch["src_masks"], batch["src_K"], batch["src_E"], self.hull_dilate_px)

    def render_batch(self, batch: dict, perturb: bool | None = None) -> dict[str, Tensor]:
        """Encode the batch's source views and render its rays: rgb (B, R, 3), acc (B, R), depth (B, R)."""
        views = encode_views(self.encoder, batch["src_images"], batch["src_K"], batch["src_E"])
        return self.renderer(self.field, views, batch["rays_o"], batch["rays_d"], perturb=perturb,
                             hull=self.hull(batch))

    def losses(self, out: dict[str, Tensor], batch: dict) -> dict[str, Tensor]:
        fg = batch["fg"]
        sq = ((out["rgb"] - batch["rgb"]) ** 2).mean(-1)                       # (B, R)
        rgb = (sq * fg).sum() / fg.sum().clamp(min=1.0)
        acc = out["acc"].clamp(1e-5, 1 - 1e-5)
        mask = F.binary_cross_entropy(acc, fg)
        loss = self.rgb_weight * rgb + self.mask_weight * mask
        terms = {"rgb": rgb, "mask": mask}
        if self.occupancy_weight > 0:
            terms["occupancy"] = occupancy_prior(out["sigma"], out["trans_after"], out["evaluated"],
                                                 self.occupancy_voxel, self.occupancy_solid_weight)
            loss = loss + self.occupancy_weight * terms["occupancy"]
        return {"loss": loss, **terms}

    # ---- steps --------------------------------------------------------------------------
    def _origin(self, batch: dict, train: bool) -> str:
        dm = getattr(self.trainer, "datamodule", None) if self._trainer is not None else None
        return dm.origin(batch["ref"], train) if dm is not None and hasattr(dm, "origin") else str(batch["ref"].tolist())

    def training_step(self, batch: dict, batch_idx: int) -> Tensor:
        self.batch_origin = self._origin(batch, train=True)
        out = self.render_batch(batch)
        ls = self.losses(out, batch)
        B = batch["rgb"].shape[0]
        self.log_dict({f"train/{k}": v for k, v in ls.items()}, prog_bar=False, on_step=True, on_epoch=True,
                      batch_size=B)
        return ls["loss"]

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        out = self.render_batch(batch, perturb=False)
        ls = self.losses(out, batch)
        B = batch["rgb"].shape[0]
        self.log_dict({f"val/{k}": v for k, v in ls.items()}, on_epoch=True, batch_size=B)
        fg = batch["fg"] > 0.5
        if fg.any():
            target = batch["rgb"][fg]
            self.val_psnr.update(out["rgb"][fg].clamp(0, 1), target)
            self.val_psnr_const.update(self.reference_rgb.expand_as(target), target)
        pred_fg = out["acc"] > 0.5
        self._iou[0] += float((pred_fg & fg).sum())
        self._iou[1] += float((pred_fg | fg).sum())

    def on_validation_epoch_end(self) -> None:
        if self.val_psnr.total > 0:
            self.log("val/psnr", self.val_psnr.compute())
            self.log("val/psnr_const", self.val_psnr_const.compute())
        self.val_psnr.reset()
        self.val_psnr_const.reset()
        self.log("val/mask_iou", self._iou[0] / max(self._iou[1], 1.0))
        self._iou = [0.0, 0.0]
        self._log_preview()

    @torch.no_grad()
    def _log_preview(self) -> None:
        """Rendered vs. true image, opacity and depth of one held-out view, to TensorBoard."""
        logger = self.logger
        dm = getattr(self.trainer, "datamodule", None)
        if not isinstance(logger, TensorBoardLogger) or dm is None or not hasattr(dm, "preview"):
            return
        batch = dm.preview()
        H, W = batch.pop("hw")
        batch = {k: v.to(self.device) for k, v in batch.items()}
        views = encode_views(self.encoder, batch["src_images"], batch["src_K"], batch["src_E"])
        out = self.renderer.render_chunked(self.field, views, batch["rays_o"], batch["rays_d"], hull=self.hull(batch))
        img = lambda x: x.reshape(H, W, -1).permute(2, 0, 1).clamp(0, 1).cpu()  # noqa: E731
        tb, step = logger.experiment, self.global_step
        tb.add_image("val/rendered_vs_true", torch.cat([img(out["rgb"][0]), img(batch["rgb"][0])], -1), step)
        tb.add_image("val/opacity_vs_mask", torch.cat([img(out["acc"][0]), img(batch["fg"][0])], -1), step)
        d = out["depth"][0]
        tb.add_image("val/depth", img(d / d.max().clamp(min=1e-6)), step)

    # ---- optimisation -------------------------------------------------------------------
    def configure_optimizers(self):
        return optimizers(self.parameters(), self.optimizer_factory, self.scheduler_factory, self.monitor)
