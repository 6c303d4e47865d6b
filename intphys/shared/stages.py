"""The registry of pipeline stages: their order, and where each one's ``run(cfg)`` lives.

The CLI dispatches through it (``intphys.cli.stage_runner`` imports the stage's module:
the CLI is last in the import order, so nothing here imports a stage), the config
validation checks ``stage=`` against it, and docs/architecture.md lists it. Stage ``s``
lives in the package ``intphys.<s>``; its ``stage.py`` exposes ``run(cfg) -> dict`` (a
summary). A stage may import earlier stages and ``intphys.shared``, never a later one
(tests/test_architecture.py checks it).
"""

from __future__ import annotations

# Pipeline order: each stage reads what the stages before it wrote.
PIPELINE = ("generate", "perception", "points", "dynamics", "evaluate")
# What ``stage=`` accepts: one stage, or the whole pipeline.
STAGE_CHOICES = (*PIPELINE, "all")


def stage_module(name: str) -> str:
    """Dotted module of stage ``name`` (``intphys.<name>.stage``)."""
    if name not in PIPELINE:
        raise ValueError(f"stage={name!r}; allowed: {' | '.join(PIPELINE)}")
    return f"intphys.{name}.stage"
