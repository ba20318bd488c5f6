"""Every remap grid that reaches a warper: static, blended over λ nodes, or tabulated.

* :mod:`~zbvideo.maps.lattice` — the sample lattice of a plane every builder shares
  (positions, valid source bounds, mirroring, finishing maps into a grid);
* :mod:`~zbvideo.maps.static` — the grid of one transformation (:func:`build_grid`);
* :mod:`~zbvideo.maps.blend` — the blended node set of a global λ over time (node choice,
  tables, the Hermite kernel), on the λ profiles of :mod:`~zbvideo.maps.profiles`;
* :mod:`~zbvideo.maps.table` — grids of per-direction λ fields from one table;
* :mod:`~zbvideo.maps.schedule` — :class:`GridSchedule`, which picks the mode a
  :class:`~zbvideo.keyframes.LambdaTrack` needs, caches, counts and prefetches;
* :mod:`~zbvideo.maps.base` — the :class:`GridSource` interface warpers are fed through.

Pure numpy/OpenCV: nothing here imports PyAV.
"""

from zbvideo.maps.base import GridSource
from zbvideo.maps.schedule import TOLERANCE_PX, GridSchedule
from zbvideo.maps.static import build_grid, max_grid_error
from zbvideo.maps.table import DirectionTable

__all__ = ["TOLERANCE_PX", "DirectionTable", "GridSchedule", "GridSource", "build_grid",
           "max_grid_error"]
