"""The one interface through which remap grids reach a warper: :class:`GridSource`."""

from __future__ import annotations

from collections.abc import Callable
from fractions import Fraction
from typing import Any, Protocol, runtime_checkable

from zbvideo.geometry.grid import PlaneLayout, RemapGrid

__all__ = ["GridSource"]


@runtime_checkable
class GridSource(Protocol):
    """Gives the grids of every plane for each frame time.

    A source owns every grid a warper uses: the static grid of a constant λ, the blended
    node set of a global λ over time, the direction table of a λ per direction over
    time. Warpers never build grids; the pipeline asks its source at each frame.

    Attributes
    ----------
    layouts : tuple of PlaneLayout
        The planes served, in the order of every returned grid tuple.
    prepare : callable or None
        Optional conversion of a grid tuple into a warper's own form (fixed-point maps,
        fill masks), run on the source's worker thread ahead of the frame; None to skip.
    """

    layouts: tuple[PlaneLayout, ...]
    prepare: Callable[[tuple[RemapGrid, ...]], Any] | None

    def grids_at(self, t: Fraction | float) -> tuple[tuple[RemapGrid, ...] | None, bool]:
        """The grids at time ``t`` (seconds from the first frame), and whether they differ
        from the previous call's (the grids are None where a source has released them for
        a caller that uses only their prepared form)."""
        ...

    def frame_at(self, t: Fraction | float) -> tuple[tuple[RemapGrid, ...] | None, Any, bool]:
        """As :meth:`grids_at`, plus ``prepare(grids)`` (None without ``prepare``)."""
        ...

    def describe(self) -> dict[str, Any]:
        """JSON-friendly summary: ``mode`` and the ``grids_built``, ``grids_blended`` and
        ``grids_tabulated`` counts."""
        ...

    def close(self) -> None:
        """Stop the worker thread, if any."""
        ...
