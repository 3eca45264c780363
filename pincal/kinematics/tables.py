"""Plain-text tables for the terminal: the POE table of a model, in SI and in the paper's layout."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pincal.kinematics import lie
from pincal.kinematics.poe import PRISMATIC, PoeModel

M_TO_MM = 1e3


def format_table(headers: Sequence[str], rows: Sequence[Sequence[object]], title: str | None = None) -> str:
    """Right-aligned text table; floats are printed as given (format them before)."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = [title] if title else []
    lines.append("  ".join(h.rjust(w) for h, w in zip(cells[0], widths, strict=True)))
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in cells[1:]]
    return "\n".join(lines)


def _f(x: float, digits: int = 4) -> str:
    """``x`` with ``digits`` decimals; a value that rounds to zero prints without a sign (never ``-0.000``)."""
    text = f"{x:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


def poe_table(poe: PoeModel) -> str:
    """The POE table of a model: twists in SI (Pinocchio order) and in the paper's layout (Table 1)."""
    rows_si = []
    rows_paper = []
    for k, name in enumerate(poe.joint_names):
        v, w = poe.twists[k, :3], poe.twists[k, 3:]
        lo, hi = poe.lower[k], poe.upper[k]
        if poe.joint_kinds[k] == PRISMATIC:
            limits = f"{_f(lo * M_TO_MM, 1)} .. {_f(hi * M_TO_MM, 1)} mm"
        else:
            limits = f"{_f(np.degrees(lo), 1)} .. {_f(np.degrees(hi), 1)} deg"
        rows_si.append([name, poe.joint_kinds[k], *(_f(x, 6) for x in v), *(_f(x, 6) for x in w), limits])
        q = poe.joint_frames[k][:3, 3] * M_TO_MM  # the joint's origin, a point on its axis
        rows_paper.append([k + 1, *(_f(x, 4) for x in w), *(_f(x, 2) for x in q), *(_f(x * M_TO_MM, 2) for x in v)])
    tool = poe.tool_matrix
    rpy = np.degrees(_rpy(tool[:3, :3]))
    xi_sh = lie.log6(tool)
    lines = [
        format_table(
            ["joint", "kind", "vx [m]", "vy [m]", "vz [m]", "wx", "wy", "wz", "limits"],
            rows_si,
            title=f"POE twists xi_i = (v, w) in {poe.base_frame!r} at the zero configuration (Pinocchio order, SI)",
        ),
        "",
        format_table(
            ["i", "wx", "wy", "wz", "qx [mm]", "qy [mm]", "qz [mm]", "vx [mm]", "vy [mm]", "vz [mm]"],
            rows_paper,
            title="Paper layout (Qiao et al. 2024, Table 1): axis w_i, joint origin q_i on the axis [mm], "
            "v_i = -w_i x q_i [mm]",
        ),
        "",
        f"tool g_SH ({poe.base_frame!r} -> {poe.tool_frame!r}): "
        f"p = ({', '.join(_f(x * M_TO_MM, 3) for x in tool[:3, 3])}) mm, "
        f"rpy = ({', '.join(_f(x, 4) for x in rpy)}) deg; "
        f"xi_SH = log6(g_SH) = ({', '.join(_f(x, 6) for x in xi_sh)}) [m, rad]",
    ]
    return "\n".join(lines)


def _rpy(R: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw (URDF convention, R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation [rad]."""
    import pinocchio as pin

    return np.asarray(pin.rpy.matrixToRpy(R))
