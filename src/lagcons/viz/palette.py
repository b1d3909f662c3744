"""One colour per robot, the same in every figure and on the 3D page (no matplotlib here).

* up to 8 robots: the Okabe-Ito palette (Okabe and Ito, "Color Universal Design",
  2008), ordered so that the first colours stay apart for red-green colour-blind
  viewers (blue, orange, bluish green, reddish purple, sky blue, vermillion,
  black, yellow last: it is pale on white);
* more robots: a ramp along matplotlib's "viridis" (perceptually uniform, readable
  in grey and by colour-blind viewers), from its darkest end to 85 % of the way
  (the last yellows are too pale on white): colours never repeat, and a
  robot's colour says where it is in the numbering (figures draw the ramp as a
  colour bar instead of a legend of 30 entries).
"""

from __future__ import annotations

import numpy as np

__all__ = ["OKABE_ITO", "robot_colours", "robot_colours_hex", "uses_ramp"]

#: The Okabe-Ito colours, 0xRRGGBB, in the order robots get them.
OKABE_ITO: tuple[int, ...] = (
    0x0072B2,  # blue
    0xE69F00,  # orange
    0x009E73,  # bluish green
    0xCC79A7,  # reddish purple
    0x56B4E9,  # sky blue
    0xD55E00,  # vermillion
    0x000000,  # black
    0xF0E442,  # yellow
)

#: viridis at 0, 0.1, ..., 1 (matplotlib's values), interpolated linearly in between
_VIRIDIS = np.array(
    [
        [0x44, 0x01, 0x54],
        [0x48, 0x24, 0x75],
        [0x41, 0x44, 0x87],
        [0x35, 0x5F, 0x8D],
        [0x2A, 0x78, 0x8E],
        [0x21, 0x91, 0x8C],
        [0x22, 0xA8, 0x84],
        [0x44, 0xBF, 0x70],
        [0x7A, 0xD1, 0x51],
        [0xBD, 0xDF, 0x26],
        [0xFD, 0xE7, 0x25],
    ],
    dtype=float,
)
_RAMP_END = 0.85


def uses_ramp(n: int) -> bool:
    """Whether a fleet of ``n`` robots gets the viridis ramp (n > 8) instead of Okabe-Ito."""
    return n > len(OKABE_ITO)


def _ramp_position(i: int, n: int) -> float:
    """Where robot i of n sits on the viridis ramp, in [0, 0.85]."""
    return _RAMP_END * (i / (n - 1) if n > 1 else 0.0)


def _viridis(x: float) -> int:
    pos = float(np.clip(x, 0.0, 1.0)) * (len(_VIRIDIS) - 1)
    k = min(int(pos), len(_VIRIDIS) - 2)
    rgb = _VIRIDIS[k] + (pos - k) * (_VIRIDIS[k + 1] - _VIRIDIS[k])
    r, g, b = (int(round(c)) for c in rgb)
    return r << 16 | g << 8 | b


def robot_colours(n: int) -> list[int]:
    """One colour per robot (0xRRGGBB), robot i first to last; distinct for any n."""
    if not uses_ramp(n):
        return list(OKABE_ITO[:n])
    return [_viridis(_ramp_position(i, n)) for i in range(n)]


def robot_colours_hex(n: int) -> list[str]:
    """:func:`robot_colours` as ``"#rrggbb"`` strings (matplotlib and CSS take them)."""
    return [f"#{c:06x}" for c in robot_colours(n)]
