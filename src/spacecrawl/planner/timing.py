"""Phase timelines: the initial-guess gait and the windows its switch times may move in.

The gait (which arm swings when) comes from the initial guess: a crawl in which the arms swing one
after another in `gait.order`, back to back, so that three arms are in contact and one swings
(paper Case 1). The optimizer then moves every switch time within +-window of its guess, which
sets the phase durations T_i,j (and thrust segment durations T_b,j) with sum T by construction.
Keeping each switch inside a window is what lets every sample know at build time which few
polynomial pieces can be active (see splines.py), and keeps each duration's influence local.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spacecrawl.errors import ConfigError

DEFAULT_ORDER = ("LH", "LF", "RH", "RF")


@dataclass(frozen=True)
class Timeline:
    """Alternating phases of one arm (or segments of the thrust spline)."""
    contact: tuple[bool, ...]  # per phase: contact (True) or swing
    guess: np.ndarray  # (P+1,) initial-guess switch times, guess[0] = 0, guess[-1] = T
    window: np.ndarray  # (P+1,) half width of each switch time's window (0 at both ends)

    @property
    def n_phases(self) -> int:
        return len(self.contact)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.guess - self.window, self.guess + self.window


def _windows(guess: np.ndarray, window: float, min_phase: float) -> np.ndarray:
    """Half widths that keep every phase at least min_phase long and windows disjoint."""
    d = np.diff(guess)
    w = np.full(len(guess), window)
    w[0] = w[-1] = 0.0
    for j in range(1, len(guess) - 1):
        w[j] = max(0.0, min(window, 0.5 * (d[j - 1] - min_phase), 0.5 * (d[j] - min_phase)))
    return w


def swing_order(arm_names: tuple[str, ...], order: tuple[str, ...]) -> tuple[str, ...]:
    if not order:
        order = tuple(a for a in DEFAULT_ORDER if a in arm_names)
        order += tuple(a for a in arm_names if a not in order)
    if sorted(order) != sorted(arm_names):
        raise ConfigError(f"gait.order must name each arm once ({', '.join(arm_names)}), got {', '.join(order)}")
    return order


def gait_timelines(arm_names: tuple[str, ...], T: float, contacts: int, docked: bool, order: tuple[str, ...],
                   lead_in: float, lead_out: float, approach: float, window: float,
                   min_phase: float) -> dict[str, Timeline]:
    """Initial-guess crawl gait: arms swing one at a time in `order`, back to back."""
    order = swing_order(arm_names, order)
    z = len(arm_names)
    steps = contacts - 1  # swings between contacts (docked) / after the approach swing (free)
    t0 = lead_in if docked else approach + lead_in
    span = T - lead_out - t0
    n_slots = z * steps
    slot = span / n_slots if n_slots else 0.0
    if (not docked and approach < min_phase) or (n_slots and slot < min_phase) or span < 0:
        need = (t0 + lead_out + n_slots * min_phase)
        raise ConfigError(f"duration T = {T:g} s is too short for {contacts} contact phases per arm "
                          f"(the gait needs at least {need:g} s with min_phase = {min_phase:g} s)")
    out = {}
    for a in arm_names:
        k = order.index(a)
        sw = [(t0 + (c * z + k) * slot, t0 + (c * z + k + 1) * slot) for c in range(steps)]
        times, flags = [0.0], []
        if not docked:
            times.append(approach)
            flags.append(False)
        for s0, s1 in sw:
            times += [s0, s1]
            flags += [True, False]
        times.append(T)
        flags.append(True)
        g = np.array(times)
        out[a] = Timeline(tuple(flags), g, _windows(g, window, min_phase))
    return out


def thrust_timeline(T: float, segments: int, window: float, min_phase: float) -> Timeline:
    g = np.linspace(0.0, T, segments + 1)
    return Timeline(tuple([False] * segments), g, _windows(g, window, min_phase))
