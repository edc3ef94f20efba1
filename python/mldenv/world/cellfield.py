"""The cell's known geometry as a segmenter measures camera points against it
(:class:`mldenv.geometry.CellField`): both arms, moved by their joint angles, and the
fixed bodies in groups by the class the camera labels them with: the table, the boxes,
the arms' stands, read from the simulation as the kinematic model reads them.
"""

from __future__ import annotations

from mldenv import geometry
from mldenv.sim.cell import AGENTS, Cell
from mldenv.sim.simulation import Simulation
from mldenv.world.kinematic import arm_model, body_solids

__all__ = ["CHANNELS", "FIXED_GROUPS", "ROBOT_CHANNELS", "cell_field"]

#: The groups of fixed bodies, in the field's order after the arms.
FIXED_GROUPS = ("table", "box", "stand")
#: Every distance the field gives per point, in order.
CHANNELS = (*AGENTS, *FIXED_GROUPS)
#: The channels of the bodies the camera labels robot: the arms and their stands (what
#: the segmenter's self filter measures).
ROBOT_CHANNELS = (*range(len(AGENTS)), CHANNELS.index("stand"))


def cell_field(sim: Simulation, cell: Cell) -> geometry.CellField:
    """The field of ``cell`` as loaded in ``sim``: its arms in :data:`AGENTS` order, then
    :data:`FIXED_GROUPS` (see :data:`CHANNELS`)."""
    groups = ([cell.table], list(cell.boxes.values()), list(cell.stands))
    fixtures = [
        (g, pose, solid)
        for g, bodies in enumerate(groups)
        for body in bodies
        for pose, solid in body_solids(sim, body)
    ]
    return geometry.CellField([arm_model(sim, cell.robots[a]) for a in AGENTS], fixtures)
