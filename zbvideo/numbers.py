"""Bounded reading of user numbers before exact arithmetic.

``Fraction("1e100000000")`` builds a 100-million-digit integer (minutes of work), and
``float("1e400")`` is infinite (an ``OverflowError`` where it meets ``int``). Flags and
config values that become exact numbers (times, frame indices) are read here: the
text is checked for its form, its number of digits and its decimal exponent *before*
any :class:`~fractions.Fraction` or ``int`` is built, so an absurd value is refused
with one line at once.
"""

from __future__ import annotations

import math
import re
from fractions import Fraction

from zbvideo.errors import InvalidArgumentError

__all__ = ["MAX_DECIMALS", "MAX_DIGITS", "MAX_TEXT", "MAX_TIME_S", "bounded_fraction",
           "bounded_seconds", "bounded_value"]

#: Largest time a flag or a keyframe file accepts, seconds (about 31 700 years: past any
#: clip, and far from overflowing a 64-bit pts at any time base the seek uses).
MAX_TIME_S = 10**12

#: Most characters of a number's text.
MAX_TEXT = 100
#: Most significant digits of a decimal (a double holds 17).
MAX_DIGITS = 40
#: Most decimal places below the unit (1e-60 s is far below any time base).
MAX_DECIMALS = 60

_DECIMAL = re.compile(r"([+-]?)(\d*)(?:\.(\d*))?(?:[eE]([+-]?\d+))?")
_RATIO = re.compile(r"([+-]?\d+)\s*/\s*(\d+)")


def bounded_fraction(text: str, what: str, *, lo: Fraction | int | None = None,
                     hi: Fraction | int | None = None, unit: str = "",
                     error: type[InvalidArgumentError] = InvalidArgumentError,
                     max_digits: int = MAX_DIGITS) -> Fraction:
    """Read ``text`` (``2.5``, ``-1e3``, ``1001/30000``) as an exact Fraction in [lo, hi].

    Parameters
    ----------
    text : str
        The number as the user wrote it.
    what : str
        How the message names it (``"--time"``, ``"kf.toml: key[1].time"``).
    lo, hi : Fraction or int, optional
        Bounds (inclusive). ``hi`` also bounds the work: a decimal whose exponent puts
        it beyond ``hi`` is refused before it is built.
    unit : str
        Unit named in the messages (``"seconds"``).
    error : type
        The exception raised (:class:`~zbvideo.errors.ConfigError` for files).
    max_digits : int
        Most significant digits (of a decimal; of each side of a ratio); at most
        :data:`MAX_DIGITS`.

    Raises
    ------
    InvalidArgumentError
        (or ``error``) Not a number, too many digits or decimal places, or out of range;
        one line naming ``what``, the value and the range.
    """
    s = text.strip()
    shown = s if len(s) <= 40 else s[:37] + "..."
    kind = f"a number of {unit}" if unit else "a number"
    if not s or len(s) > MAX_TEXT:
        raise error(f"{what} {shown!r} is not {kind}" + (
            f" (over {MAX_TEXT} characters)" if s else ""))
    m = _DECIMAL.fullmatch(s)
    if m is not None and (m.group(2) or m.group(3)):
        sign, whole, frac, exp = m.group(1), m.group(2), m.group(3) or "", m.group(4)
        digits = (whole + frac).lstrip("0")
        e = int(exp) if exp is not None else 0  # at most MAX_TEXT digits: cheap
        if len(digits) > max_digits:
            raise error(f"{what} {shown} has {len(digits)} significant digits: give at most "
                        f"{max_digits}")
        if digits:
            # value = 0.DIGITS × 10**magnitude (after the leading zeros are dropped)
            lead = len(whole + frac) - len(digits)
            magnitude = len(whole) - lead + e
            if lo is not None and lo >= 0 and sign == "-":
                raise error(f"{what} {shown} is negative: give {kind} "
                            f"{_range(lo, hi)}")
            if hi is not None and magnitude - 1 > math.log10(max(abs(hi), 1)) + 1:
                raise error(f"{what} {shown} is too large: give {kind} "
                            f"{_range(lo, hi)}")
            if magnitude - len(digits) < -MAX_DECIMALS:
                raise error(f"{what} {shown} has more than {MAX_DECIMALS} decimal places: "
                            "round it")
        value = Fraction(s) if digits else Fraction(0)
    else:
        r = _RATIO.fullmatch(s)
        if r is None:
            raise error(f"{what} {shown!r} is not {kind}")
        num, den = r.group(1), r.group(2)
        if len(num.lstrip("+-").lstrip("0")) > max_digits or len(den.lstrip("0")) > max_digits:
            raise error(f"{what} {shown} has over {max_digits} digits: give a shorter ratio")
        if int(den) == 0:
            raise error(f"{what} {shown!r} divides by zero: give {kind}")
        value = Fraction(int(num), int(den))
    return _in_range(value, shown, what, lo, hi, kind, error)


def bounded_value(value: object, what: str, *, lo: Fraction | int | None = None,
                  hi: Fraction | int | None = None, unit: str = "",
                  error: type[InvalidArgumentError] = InvalidArgumentError) -> Fraction:
    """An int or float of a config file (TOML, JSON) as an exact Fraction in [lo, hi].

    Floats are read from their shortest decimal form (``1.96`` is exactly ``49/25``);
    an int beyond ``hi`` is refused before any arithmetic on it.

    Raises
    ------
    InvalidArgumentError
        (or ``error``) Not a finite number, or out of range.
    """
    kind = f"a number of {unit}" if unit else "a number"
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise error(f"{what} must be {kind}, not {type(value).__name__} ({value!r})"
                    if isinstance(value, str | bool) else
                    f"{what} must be {kind}, not {type(value).__name__}")
    if isinstance(value, float) and not math.isfinite(value):
        raise error(f"{what} = {value!r} is not a finite number: give {kind} "
                    f"{_range(lo, hi)}")
    if isinstance(value, int):
        if hi is not None and value.bit_length() > max(abs(int(hi)), 1).bit_length() + 1:
            raise error(f"{what} = {_short(value)} is too large: give {kind} "
                        f"{_range(lo, hi)}")
        return _in_range(Fraction(value), _short(value), f"{what} =", lo, hi, kind, error)
    return bounded_fraction(repr(value), f"{what} =", lo=lo, hi=hi, unit=unit, error=error)


def bounded_seconds(text: str, what: str,
                    error: type[InvalidArgumentError] = InvalidArgumentError) -> Fraction:
    """Seconds from the start, exactly (``2.5``, ``1001/30000``): 0 to :data:`MAX_TIME_S`."""
    return bounded_fraction(text, what, lo=0, hi=MAX_TIME_S, unit="seconds", error=error)


def _in_range(value: Fraction, shown: str, what: str, lo: Fraction | int | None,
              hi: Fraction | int | None, kind: str,
              error: type[InvalidArgumentError]) -> Fraction:
    if lo is not None and value < lo:
        word = "negative" if lo == 0 else f"below {float(lo):g}"
        raise error(f"{what} {shown} is {word}: give {kind} {_range(lo, hi)}")
    if hi is not None and value > hi:
        raise error(f"{what} {shown} is too large: give {kind} "
                    f"{_range(lo, hi)}")
    return value


def _range(lo: Fraction | int | None, hi: Fraction | int | None) -> str:
    """``from 0 to 1e+12``, ``at most 10``, ``at least 0`` (empty without bounds)."""
    if lo is not None and hi is not None:
        return f"from {float(lo):g} to {float(hi):g}"
    if hi is not None:
        return f"of at most {float(hi):g}"
    return "" if lo is None else f"of at least {float(lo):g}"


def _short(value: int) -> str:
    text = str(value) if value.bit_length() < 4000 else f"an integer of {value.bit_length()} bits"
    return text if len(text) <= 40 else text[:37] + "..."
