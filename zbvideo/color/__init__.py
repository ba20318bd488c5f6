"""Colour management: stream tags ↔ OpenColorIO colour spaces, linear-light resampling.

Modules
-------
tags        FFmpeg colour tags, documented assumptions for unspecified ones, OCIO names
processors  OCIO config loading (``--ocio-config``, ``$OCIO``, built-in studio config),
            processors built once per job
options     :class:`ColorOptions` (``--resample-in``, ``--ocio-config``, ``--ocio-colorspace``)
convert     Y'CbCr planes (any depth, range, matrix, siting) ↔ float R'G'B'
resample    :class:`LinearFrameWarper` for ``--resample-in linear`` (video), anti-ringing
stills      linear-light resampling of still pictures
display     OCIO display/view transforms to 8-bit sRGB (previews, stills from HDR)
images      the colour space of an EXR's chromaticities, ICC helpers for stills
bench       per-frame cost of linear against signal mode (``zbvideo bench``)

The preview of a corrected frame (``zbvideo preview``) is :mod:`zbvideo.preview`, which
uses this package together with the still and video corrections.

Importing this package does not import OpenColorIO; the submodules that need it
import it when used.
"""

from zbvideo.color.tags import ColorTags

__all__ = ["ColorTags"]
