"""What the robot tasks tell the dashboard through a study's metadata, as data that the worker
writes and the dashboard reads (neither imports the other)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

Matrix3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]

# The grasp task's hand orientation in the object frame is Rz(azimuth) Ry(-elevation) R0
# Rz(roll). R0: the hand comes from the object's +x side (palm z = -x), fingers spread along
# the object's z (palm x = z) and close along its y (palm y = y). Rows of the matrix.
GRASP_R0: Matrix3 = ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0))
GRASP_ORIENTATION = "Rz(azimuth) Ry(-elevation) R0 Rz(roll)"


def grasp_orientation() -> dict[str, Any]:
    """Gives the grasp study's `metadata["orientation"]`: the formula and R0's rows."""
    return {"formula": GRASP_ORIENTATION, "R0": [list(row) for row in GRASP_R0]}


def hand_r0(metadata: Mapping[str, Any]) -> Matrix3:
    """Gives the R0 a grasp study stored, or GRASP_R0 when it stored none (a study made before
    the orientation was stored as data kept it as a sentence)."""
    orientation = metadata.get("orientation")
    rows = orientation.get("R0") if isinstance(orientation, Mapping) else None
    if (
        isinstance(rows, list)
        and len(rows) == 3
        and all(isinstance(r, list) and len(r) == 3 for r in rows)
        and all(isinstance(v, int | float) and not isinstance(v, bool) for r in rows for v in r)
    ):
        return tuple(tuple(float(v) for v in r) for r in rows)  # type: ignore[return-value]
    return GRASP_R0
