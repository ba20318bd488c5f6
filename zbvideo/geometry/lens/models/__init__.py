"""The lens models, one module per family; importing this package registers them all.

Every module of this package is imported here, so a new model is one module
with one :func:`~zbvideo.geometry.lens.base.register`-decorated class: the
CLI's ``--lens-model`` choices, preset validation and the calibration readers
then know it.
"""

from __future__ import annotations

import importlib
import pkgutil

for _info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
    importlib.import_module(f"{__name__}.{_info.name}")
