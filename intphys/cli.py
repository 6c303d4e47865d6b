"""Hydra entry point. Runs one stage or the whole pipeline (``stage=all``).

Stages: generate -> perception -> points -> dynamics -> evaluate. Each builds what it
needs from the config, reuses cached outputs, and returns a summary dict.
"""

from __future__ import annotations

import logging
import sys
import time
import warnings

import hydra
from omegaconf import DictConfig

from intphys.evaluate.motion import floor_name
from intphys.evaluate.quantities import QUANTITIES
from intphys.generate.scenes import make_scene
from intphys.shared.compose import CONF_DIR
from intphys.shared.config import ConfigError, validate
from intphys.shared.dataset import MissingStageOutput
from intphys.shared.runtime import keep_freed_memory
from intphys.shared.stages import PIPELINE, stage_runner

log = logging.getLogger("intphys")


def run_stage(cfg: DictConfig, stage: str) -> dict:
    """Run one named stage (``intphys.shared.stages``) and return its summary."""
    return stage_runner(stage)(cfg)


def validate_all(cfg: DictConfig) -> None:
    """Every key, before any stage runs: the config (``shared.config.validate``), the
    scene class and its settings (``Scene.validate``), and the names that only a stage's
    registry knows (the scene quantities of the evaluation)."""
    validate(cfg)
    make_scene(cfg.scenario).validate()

    names = list(cfg.scenario.get("quantities") or [])
    unknown = [n for n in names if n not in QUANTITIES]
    if unknown:
        raise ConfigError(f"invalid config: scenario.quantities={names!r}; allowed: a list drawn from "
                          f"{list(QUANTITIES)}")


def run(cfg: DictConfig) -> dict:
    validate_all(cfg)
    stages = PIPELINE if cfg.stage == "all" else (cfg.stage,)
    results = {}
    for stage in stages:
        t0 = time.perf_counter()
        log.info("stage %s", stage)
        results[stage] = run_stage(cfg, stage)
        results[stage]["stage_time_s"] = time.perf_counter() - t0
    if len(stages) > 1:
        print(pipeline_summary(cfg, results))
    return results


def _fmt(v, spec: str = ".4f") -> str:
    return "-" if v is None else format(v, spec)


def pipeline_summary(cfg: DictConfig, r: dict) -> str:
    """The short table ``python run.py`` ends with."""
    ev = r.get("evaluate", {})
    t = ev.get("timings", {})
    lines = [f"\n== intphys: {cfg.scenario.name}, scale={cfg.scale.name} ==",
             "stage        time (s)"]
    for stage, res in r.items():
        lines.append(f"{stage:<12} {res['stage_time_s']:8.1f}")
    lines.append(f"total        {sum(x['stage_time_s'] for x in r.values()):8.1f}")
    bf16 = ev.get("bf16_chamfer") or {}
    lines.append("\nrollout Chamfer (m)   learned    copy-last" + ("  learned bf16" if bf16 else ""))
    for split, v in ev.get("chamfer", {}).items():
        lines.append(f"  {split:<18} {_fmt(v):>9}  {_fmt(ev['copy_last_chamfer'].get(split)):>9}"
                     + (f"  {_fmt(bf16.get(split)):>12}" if bf16 else "")
                     + f"   {ev['versus_copy_last'].get(split, '-')}")
    lines += motion_summary(ev)
    for split, v in ev.get("perception_chamfer", {}).items():
        lines.append(f"perception Chamfer {split}: " + ", ".join(f"{k} {_fmt(x)}" for k, x in v.items()))
    lines.append(f"dynamics {_fmt(t.get('dynamics_per_step_s'), '.4f')} s/step vs engine "
                 f"{_fmt(t.get('engine_per_frame_s'), '.4f')} s/frame: speed-up "
                 f"{_fmt(t.get('speedup_vs_engine'), '.1f')}x"
                 + (f"; bf16 products {_fmt(t.get('dynamics_per_step_bf16_s'), '.4f')} s/step"
                    if t.get("dynamics_per_step_bf16_s") else ""))
    for row in ev.get("stability", []):
        lines.append(f"stiff case {row['case']:<13} finite={row['finite']} bounded={row['bounded']}")
    if "report" in ev:
        lines.append(f"report: {ev['report']}")
    return "\n".join(lines)


def motion_summary(ev: dict) -> list[str]:
    """The evaluation's late-third Chamfer, motion ratio and scene-quantity error, per split."""
    if "late_chamfer" not in ev:
        return []
    lines = [f"late-third Chamfer    learned    copy-last  {floor_name(ev.get('floor_source')):>16}"]
    for split, v in ev.get("late_chamfer", {}).items():
        lines.append(f"  {split:<18} {_fmt(v):>9}  {_fmt(ev['copy_last_late_chamfer'].get(split)):>9}"
                     f"  {_fmt(ev['floor_late_chamfer'].get(split)):>16}")
    lines.append("learned               motion ratio (1 = as simulated)  last-frame error")
    for split, ratios in ev.get("motion_ratio", {}).items():
        motion = ", ".join(f"{m} {_fmt(x, '.2f')}" for m, x in ratios.items()) or "-"
        errors = ", ".join(f"{q} {_fmt(x)}" for q, x in ev["quantity_last_error"].get(split, {}).items()) or "-"
        lines.append(f"  {split:<18}  {motion:<32} {errors}")
    return lines


class _DropAdverts(logging.Filter):
    """Drops Lightning's advertising tips (they say nothing about this run)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not (record.name.startswith("lightning") and "Tip:" in record.getMessage())


def _add_filter_once(target) -> None:
    if not any(isinstance(f, _DropAdverts) for f in target.filters):   # multirun: once per process
        target.addFilter(_DropAdverts())


def tidy_library_logging() -> None:
    """One copy of each Lightning message: its own console handlers go, Hydra's root
    handlers (console + the run's log file) keep receiving them."""
    import lightning.pytorch  # noqa: F401 - its import adds the console handler removed here

    for name in ("lightning.pytorch", "lightning.fabric", "lightning"):
        logger = logging.getLogger(name)
        for handler in list(logger.handlers):
            logger.removeHandler(handler)
        logger.propagate = True
        _add_filter_once(logger)
    # Lightning logs through child loggers too; a filter on the root's handlers catches them.
    for handler in logging.getLogger().handlers:
        _add_filter_once(handler)
    # Library-internal deprecation notices a user can do nothing about.
    warnings.filterwarnings("ignore", message=r".*isinstance\(treespec, LeafSpec\).*")


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="config")
def hydra_main(cfg: DictConfig) -> None:
    tidy_library_logging()
    keep_freed_memory()   # many short-lived (E, H) buffers per dynamics step: see intphys/shared/runtime.py
    try:
        run(cfg)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    except MissingStageOutput as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(3)


def main() -> None:
    hydra_main()
