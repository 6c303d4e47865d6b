"""The short table ``python run.py`` prints after a multi-stage run: each stage's time,
rollout and late-third Chamfer against copy-last and the floor, motion ratios, the scene
quantities' last-frame error, the speed-up over the engine and the stiff cases."""

from __future__ import annotations

from omegaconf import DictConfig

from intphys.evaluate.motion import floor_name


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
