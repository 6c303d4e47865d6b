"""The package layout shows the pipeline: one package per stage, imports only run down it.

shared < generate < perception < points < dynamics < evaluate < (cli, experiments): a
module may import its own layer or an earlier one, never a later one, at the top of the
file or hidden inside a function alike (docs/architecture.md).
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

from intphys.shared.stages import PIPELINE, STAGE_CHOICES, stage_module

ROOT = Path(__file__).resolve().parent.parent / "intphys"
LAYERS = ("shared", *PIPELINE)


def layer_of(module: str) -> int:
    """Position of ``intphys.<package>...`` in the pipeline; the top level (cli) comes last."""
    parts = module.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS else len(LAYERS)


# A module imported by a computed name: its layer cannot be read, so only the top level may.
DYNAMIC = "<dynamic import>"


def _dynamic_import(node: ast.Call) -> str | None:
    """The module an ``importlib.import_module(...)`` / ``__import__(...)`` call names:
    the literal when it is one, ``DYNAMIC`` when computed, None for other calls."""
    f = node.func
    name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else None
    if name not in ("import_module", "__import__") or not node.args:
        return None
    arg = node.args[0]
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return arg.value if arg.value.startswith("intphys") else None
    return DYNAMIC


def imports_of(path: Path) -> list[tuple[str, int]]:
    """Every ``intphys`` module that ``path`` imports, anywhere in the file, with its line
    (``import``, ``from ... import`` and ``importlib.import_module`` calls)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("intphys"):
            found.append((node.module, node.lineno))   # the package decides the layer
        elif isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names if a.name.startswith("intphys")]
        elif isinstance(node, ast.Call) and (target := _dynamic_import(node)):
            found.append((target, node.lineno))
    return found


def modules():
    for path in sorted(ROOT.rglob("*.py")):
        yield ".".join(path.relative_to(ROOT.parent).with_suffix("").parts).removesuffix(".__init__"), path


def test_no_module_imports_a_later_stage():
    backward = [f"{mod} (line {line}) imports {target}"
                for mod, path in modules() for target, line in imports_of(path)
                if layer_of(target) > layer_of(mod)]
    assert not backward, "imports that run back up the pipeline:\n" + "\n".join(backward)


def test_the_checker_sees_hidden_backward_imports(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text("def f():\n    from intphys.evaluate.stage import run\n    return run\n")
    (target, line), = imports_of(bad)
    assert layer_of(target) > layer_of("intphys.points.extract") and line == 2


def test_the_checker_sees_importlib_imports(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text("import importlib\n\ndef f(name):\n    importlib.import_module('intphys.evaluate.stage')\n"
                   "    return importlib.import_module(f'intphys.{name}.stage')\n")
    assert sorted(imports_of(bad)) == [(DYNAMIC, 5), ("intphys.evaluate.stage", 4)]
    # a computed name counts as the top level: only the CLI may dispatch that way
    assert layer_of(DYNAMIC) == len(LAYERS) > layer_of("intphys.shared.stages")


@pytest.mark.parametrize("stage", PIPELINE)
def test_each_stage_is_a_package_with_run(stage):
    assert (ROOT / stage / "stage.py").exists()
    module = importlib.import_module(stage_module(stage))
    assert callable(module.run)


def test_registry_lists_every_stage_package_once():
    packages = sorted(p.name for p in ROOT.iterdir() if (p / "__init__.py").exists())
    assert packages == sorted(LAYERS)
    assert STAGE_CHOICES == (*PIPELINE, "all")
    with pytest.raises(ValueError, match="allowed: generate"):
        stage_module("train")
