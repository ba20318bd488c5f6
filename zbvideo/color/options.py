"""The colour options of a job (``--resample-in``, ``--ocio-config``, ``--ocio-colorspace``)."""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from zbvideo.errors import ConfigError, InvalidArgumentError, ZbVideoError

__all__ = ["RESAMPLE_MODES", "ColorOptions", "check_job_colors"]

#: Values of ``--resample-in``: ``signal`` remaps the decoded code values (fastest);
#: ``linear`` remaps linear light through OCIO and converts back.
RESAMPLE_MODES = ("signal", "linear")


@dataclass(frozen=True)
class ColorOptions:
    """How a job treats colour.

    Parameters
    ----------
    resample_in : {"signal", "linear"}
        Where pixels are interpolated (see :data:`RESAMPLE_MODES`).
    ocio_config : str, optional
        OCIO config file or ``ocio://`` name; default ``$OCIO``, else the
        built-in studio config.
    ocio_colorspace : str, optional
        The input's OCIO colour space, instead of the one its tags name.
    """

    resample_in: str = "signal"
    ocio_config: str | None = None
    ocio_colorspace: str | None = None

    def __post_init__(self) -> None:
        if self.resample_in not in RESAMPLE_MODES:
            raise InvalidArgumentError(f"--resample-in {self.resample_in!r} is not one of "
                                       f"{', '.join(RESAMPLE_MODES)}")
        for key, flag, what in (("ocio_config", "--ocio-config",
                                 "an OCIO config file or an ocio:// name"),
                                ("ocio_colorspace", "--ocio-colorspace",
                                 "a colour-space name of the OCIO config")):
            value = getattr(self, key)
            if value is not None and not value.strip():
                raise InvalidArgumentError(f"{flag} is empty: give {what}, or leave it out",
                                           key=key)

    @property
    def uses_config(self) -> bool:
        """Whether the job names or inherits an OCIO config to check up front: linear
        light, ``ocio_config`` or ``ocio_colorspace`` given, or ``$OCIO`` set (checked in
        signal mode too, as ``--ocio-config`` is, though signal mode converts nothing)."""
        return bool(self.linear or self.ocio_config or self.ocio_colorspace
                    or os.environ.get("OCIO"))

    @property
    def linear(self) -> bool:
        """Resampling happens in linear light."""
        return self.resample_in == "linear"

    def context(self) -> Any:
        """The job's :class:`~zbvideo.color.processors.ColorContext`, checked.

        Loads the config and checks ``ocio_colorspace`` against it, so a bad
        path or name fails before any work, in either mode.

        Raises
        ------
        ConfigError
            Unknown or unusable config, or a colour space it lacks (exit status 2).
        """
        from zbvideo.color.processors import color_context

        ctx = color_context(self.ocio_config)
        if self.ocio_colorspace:
            ctx.colorspace(self.ocio_colorspace)
        return ctx

    def describe(self) -> dict[str, Any]:
        """JSON-friendly summary."""
        return {"resample_in": self.resample_in, "ocio_config": self.ocio_config,
                "ocio_colorspace": self.ocio_colorspace}


def check_job_colors(options: Mapping[str, Any], where: str) -> None:
    """Check a batch job's colour keys against the OCIO config it will use, at plan time.

    Loads ``ocio_config`` (else ``$OCIO``) when the job uses a config (see
    :attr:`ColorOptions.uses_config`) and looks ``ocio_colorspace`` up in it, so a
    job file with a bad config or colour-space name fails before any input is processed.

    Parameters
    ----------
    options : mapping
        The job's checked option values (``resample_in``, ``ocio_config`` with an
        absolute path, ``ocio_colorspace``); other keys are ignored.
    where : str
        The job's place in the job file (``"jobs.toml: [[job]] #2"``).

    Raises
    ------
    ConfigError
        Naming ``where``, the key and, for a colour space, close names (exit status 2).
    """
    color = ColorOptions(**{k: options[k] for k in ("resample_in", "ocio_config",
                                                      "ocio_colorspace")
                            if options.get(k) is not None})
    if not color.uses_config:
        return
    from zbvideo.color.processors import color_context

    try:
        ctx = color_context(color.ocio_config, origin="ocio_config")
    except ZbVideoError as exc:  # names the file and where it came from
        raise ConfigError(f"{where}: {exc}", key=exc.key) from None
    if color.ocio_colorspace:
        try:
            ctx.colorspace(color.ocio_colorspace)
        except ZbVideoError as exc:
            raise ConfigError(f"{where}: 'ocio_colorspace': {exc}",
                              key="ocio_colorspace") from None
