"""graph.g2o's node stamps: which scan each pose-graph vertex was made from.

The g2o format has no field for a vertex's time, so `run` writes it as a comment line
after each ``VERTEX_SE2``: ``# STAMP id t`` (t in seconds, the scan's stamp). g2o's own
loader and ``lidarslam optimize`` skip comment lines, so the file stays a plain g2o
graph; :func:`read_node_stamps` reads the stamps back (``{id: t}``), to pair a vertex
with its scan or its pose in trajectory.tum.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from lidarslam.errors import InputError
from lidarslam.io._files import PathLike, iter_lines

HEADER = (
    "# lidarslam pose graph: each VERTEX_SE2 is a node's optimized pose (the robot base, in trajectory.tum's "
    "frame); the line after it, `# STAMP id t`, is the stamp (s) of the scan the node was made from"
)


def with_node_stamps(g2o: str, stamps: Sequence[float]) -> str:
    """``g2o`` (the core's text, vertex ``i`` for node ``i``) with each vertex's stamp
    line after it, and the header first."""
    out = [HEADER]
    for line in g2o.splitlines():
        out.append(line)
        fields = line.split()
        if len(fields) >= 2 and fields[0] == "VERTEX_SE2":
            i = int(fields[1])
            if not 0 <= i < len(stamps):
                raise ValueError(f"vertex {i} has no stamp ({len(stamps)} stamps)")
            out.append(f"# STAMP {i} {float(stamps[i]):.9f}")
    return "\n".join(out) + "\n"


def read_node_stamps(path: PathLike) -> dict[int, float]:
    """The ``# STAMP id t`` lines of a graph.g2o: ``{vertex id: stamp}`` (empty for a
    g2o file without them)."""
    stamps: dict[int, float] = {}
    for lineno, line in iter_lines(path):
        fields = line.split()
        if fields[:2] != ["#", "STAMP"]:
            continue
        try:
            i, t = int(fields[2]), float(fields[3])
        except (IndexError, ValueError):
            raise InputError(f"expected `# STAMP id t`, got {line.strip()!r}", path, lineno) from None
        if len(fields) != 4 or not math.isfinite(t):
            raise InputError(f"expected `# STAMP id t` with a finite t, got {line.strip()!r}", path, lineno)
        stamps[i] = t
    return stamps
