"""The resource budget of a run: refused (with the numbers and what would fit) before any
work when it would take days, all the memory, or switch faster than it can step.

Every count a user controls that sizes a run is bounded here: RK4 steps
(:data:`MAX_STEPS`), recorded samples and the delay history (:data:`MEMORY_FRACTION`
of the available memory, at most :data:`MAX_RECORD_BYTES`), and switch instants
(:data:`MIN_DWELL_STEPS` of a step apart).
"""

from __future__ import annotations

import math
from typing import Any

from .._validation import plural
from ..errors import InvalidArgumentError, TopologyError

__all__ = [
    "MAX_STEPS",
    "MEMORY_FRACTION",
    "MAX_RECORD_BYTES",
    "MIN_DWELL_STEPS",
    "check_step_count",
    "check_switching",
    "check_memory",
    "record_count",
    "sample_bytes",
    "history_bytes",
]

#: simulate refuses a run of more RK4 steps than this: at ~10 us per robot and step
#: (README, "What was measured") 1e10 steps of one robot take more than a day.
MAX_STEPS = 10**10
#: simulate refuses a run whose record (the Trajectory arrays) and delay history would
#: need more memory than MEMORY_FRACTION of the machine's available memory
#: (``MemAvailable`` in /proc/meminfo, when readable) ...
MEMORY_FRACTION = 0.5
#: ... or more than MAX_RECORD_BYTES (8 GiB) on any machine: a record that size is
#: already too big to save, plot or replay comfortably. Pass ``record_every`` to thin it.
MAX_RECORD_BYTES = 8 * 2**30
#: simulate refuses a topology whose switch instants can be closer than this many steps:
#: each switch cuts a step, so closer switches mean many RK4 sub-steps per step.
MIN_DWELL_STEPS = 1e-3


def record_count(n_steps: int, record_every: int) -> int:
    """Samples recorded: one step in record_every, plus the final state."""
    return n_steps // record_every + (1 if n_steps % record_every else 0) + 1


def sample_bytes(n: int, m: int, k: int, n_state: int, n_outputs: int) -> int:
    """Bytes of one recorded sample: t, q, v, tau, y (n k), the controller state x
    (n_state), the graph index and the controller's outputs (n_outputs floats)."""
    return 8 * (1 + 3 * n * m + n * k + n_state + 1 + n_outputs)


def history_bytes(
    n: int, m: int, max_delay: float | None, dt: float, t_final: float | None = None
) -> int:
    """An estimate of the delay history's buffer: 3 rows of n m floats per sample held, for
    ``max_delay / dt`` samples (no more than the run has: ``t_final / dt``, a delay longer
    than the run reaches only the initial history), up to twice that as the buffer
    doubles while it fills."""
    if not max_delay:
        return 0
    span = max_delay if t_final is None else min(max_delay, t_final)
    return 2 * 3 * 8 * n * m * (math.ceil(span / dt) + 2)


def _format_bytes(count: float) -> str:
    return f"{count / 1e9:.3g} GB" if count >= 1e9 else f"{count / 1e6:.3g} MB"


def _available_memory() -> int | None:
    """``MemAvailable`` of /proc/meminfo [bytes], or None where it cannot be read."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _memory_limit() -> tuple[float, str]:
    """The most bytes a run may record, and why (for the message)."""
    available = _available_memory()
    cap = float(MAX_RECORD_BYTES)
    if available is not None and MEMORY_FRACTION * available < cap:
        share = f"{MEMORY_FRACTION:.0%} of the {_format_bytes(available)} of memory available"
        return MEMORY_FRACTION * available, share
    return cap, "the cap lagcons.sim.budget.MAX_RECORD_BYTES"


def check_step_count(t_final: float, dt: float, n: int) -> int:
    """The number of RK4 steps, refusing more than MAX_STEPS (before any allocation)."""
    ratio = t_final / dt
    if not ratio <= MAX_STEPS:
        days = ratio * n * 1e-5 / 86400
        raise InvalidArgumentError(
            f"t_final / dt = {t_final:g} s / {dt:g} s = {ratio:.3g} RK4 steps, more than "
            f"MAX_STEPS = {MAX_STEPS:.0e} (at ~10 us per robot and step, about {days:.3g} days "
            f"for {plural(n, 'robot')}); use t_final <= {MAX_STEPS * dt:.4g} s or a larger dt",
            value=ratio,
            valid=f"t_final / dt <= {MAX_STEPS:.0e}",
        )
    return max(int(math.ceil(ratio - 1e-9)), 1)


def check_switching(topology: Any, t_final: float, dt: float) -> None:
    """Refuse switch instants closer than MIN_DWELL_STEPS * dt (they would split every step)."""
    min_dwell = getattr(topology, "min_dwell", None)
    if min_dwell is None:
        return
    dwell = float(min_dwell(t_final))
    floor = MIN_DWELL_STEPS * dt
    if dwell < floor:
        count = int(topology.max_switches(t_final))
        raise TopologyError(
            f"{topology.describe()}: switch instants can be {dwell:.3g} s apart, less than "
            f"{MIN_DWELL_STEPS:g} of the step dt = {dt:g} s: up to "
            f"{plural(count, 'switch', 'switches')} before t_final = {t_final:g} s, each "
            f"cutting an RK4 step. Switch at most every {floor:.3g} s (a period or T_D >= "
            f"{floor:.3g} s; the paper's is 0.05 s)",
            value=dwell,
            valid=f"switch instants at least {floor:.3g} s apart",
        )


def check_memory(
    sample: int,
    n: int,
    k: int,
    n_steps: int,
    record_every: int,
    dt: float,
    t_final: float,
    max_delay: float | None,
    n_switches: int,
    extra: int = 0,
) -> None:
    """Refuse a run whose record would exceed the memory limit, suggesting what would fit;
    ``extra`` [bytes] is what the network keeps besides (messages and events)."""
    history = history_bytes(n, k, max_delay, dt, t_final)
    switch_list = 40 * n_switches  # an array and a list of Python floats
    fixed = history + switch_list + extra
    samples = record_count(n_steps, record_every)
    total = samples * sample + fixed
    limit, why = _memory_limit()
    if total <= limit:
        return
    fits = int((limit - fixed) // sample)  # samples that fit
    parts = f"{samples:,} samples of {sample} B"
    if history:
        parts += f" + {_format_bytes(history)} of delay history"
    if switch_list:
        parts += f" + {_format_bytes(switch_list)} for {n_switches:,} switch instants"
    if extra:
        parts += f" + {_format_bytes(extra)} of messages and events"
    if fits >= 2:
        every = max(math.ceil(n_steps / (fits - 1)), record_every + 1)
        t_fit = (fits - 1) * record_every * dt
        hint = (
            f"pass record_every = {every} (or more) to record fewer samples, or use "
            f"t_final <= {t_fit:.4g} s"
        )
    else:
        hint = "even 2 samples do not fit: use shorter delays, a larger dt or fewer robots"
    raise InvalidArgumentError(
        f"this run would record about {_format_bytes(total)} ({parts}) over "
        f"t_final = {t_final:g} s, more than the limit of {_format_bytes(limit)} ({why}); " + hint,
        value=total,
        valid=f"at most {_format_bytes(limit)}",
    )
