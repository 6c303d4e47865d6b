"""Free materials of the scenes and the point classes they are made of."""

from __future__ import annotations

from collections.abc import Sequence

# Which free material a point class is made of; shape classes are absent (they are known).
MATERIAL_OF_CLASS = {"fluid": "fluid", "cube": "rigid", "granular": "granular"}


def class_materials(classes: Sequence[str], materials: Sequence[str]) -> list[int]:
    """Type index per dataset class id: material index for free classes, -1 otherwise."""
    out = []
    for name in classes:
        m = MATERIAL_OF_CLASS.get(name)
        out.append(list(materials).index(m) if m in materials else -1)
    return out
