"""The paper's five semantic classes of the cell's point clouds, and how the simulation's
bodies map onto them.

The floor is not a class: camera clouds crop it (points below
:data:`FLOOR_CROP` metres), as the paper's five classes have no place for it. The arms'
stands count as ``robot`` (they are the arms' bases as the camera sees them).
"""

from __future__ import annotations

__all__ = ["CLASSES", "FLOOR_CROP", "NUM_CLASSES", "class_index"]

#: Class names in label order: label ``i`` is ``CLASSES[i]``.
CLASSES = ("table", "human", "box", "robot", "item")
NUM_CLASSES = len(CLASSES)
#: Camera points lower than this (world z, metres) are the floor and are dropped.
FLOOR_CROP = 0.02

TABLE, HUMAN, BOX, ROBOT, ITEM = range(NUM_CLASSES)


def class_index(name: str) -> int:
    """The label of a class name."""
    try:
        return CLASSES.index(name)
    except ValueError:
        raise ValueError(f"class must be one of {CLASSES}, got {name!r}") from None
