"""What a run's settings say about its network: the one home of the words and numbers
that summaries, figures and the playback page print about delays, links and sampling.

A run records (``Trajectory.settings``): ``delays`` (None, the constant (n, n) matrix,
or ``{"i,j": model settings}`` when a delay varies), ``delay_model`` (one line),
``communication`` (None, or the model with per-edge ``edges``/``sent``/``lost``) and
``control_period`` (None: continuous control). Records of earlier versions have only
``delays`` (None or a matrix); they read as constant delays.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["NetworkRecord", "network_record", "delay_upper"]


@dataclass(frozen=True)
class NetworkRecord:
    """A run's network, read from its settings (see the module docstring)."""

    #: (n, n) constant delays T_ij [s], or None (no delay, or a varying one)
    constant_delays: np.ndarray | None
    #: {(i, j): model settings} of varying delays, or None
    varying_delays: Mapping[tuple[int, int], Mapping[str, Any]] | None
    delay_model: str | None
    communication: Mapping[str, Any] | None
    control_period: float | None

    @property
    def delayed(self) -> bool:
        """Whether any edge has a positive delay."""
        if self.varying_delays:
            return True
        return self.constant_delays is not None and bool(np.any(self.constant_delays > 0))

    @property
    def within_paper(self) -> bool:
        """Whether the run is the paper's setting: constant delays (or none), signals
        received continuously, continuous control (Theorems 1-3 speak of it)."""
        return (
            not self.varying_delays and self.communication is None and (self.control_period is None)
        )

    def departures(self) -> list[str]:
        """What takes the run outside the paper's setting (empty: inside)."""
        out = []
        if self.varying_delays:
            out.append("time-varying delays")
        if self.communication is not None:
            out.append("sampled links" + (" with loss" if self.lost_total() else ""))
        if self.control_period is not None:
            out.append(f"sampled-data control (h = {self.control_period:g} s)")
        return out

    def delay_text(self, style: str = "text") -> str | None:
        """The delays in a few words (None: no delay); ``style`` "text", "latex" (a figure
        title) or "html" (the playback page's overlay)."""
        if not self.delayed:
            return None
        if self.varying_delays:
            return self.delay_model or f"varying delays on {len(self.varying_delays)} edges"
        T = {"text": "T_ij", "latex": "$T_{ij}$", "html": "<i>T<sub>ij</sub></i>"}[style]
        assert self.constant_delays is not None
        d = self.constant_delays
        positive = d[d > 0]
        if np.allclose(positive, positive[0]):
            return f"{T} = {positive[0]:g} s"
        return f"{T} from {positive.min():g} to {positive.max():g} s"

    def sent_total(self) -> int:
        return int(sum(self.communication["sent"])) if self.communication else 0

    def lost_total(self) -> int:
        return int(sum(self.communication["lost"])) if self.communication else 0

    def per_edge(self) -> list[dict[str, Any]]:
        """[{"edge": [i, j], "sent": s, "lost": l}, ...] of a sampled run (empty otherwise)."""
        if not self.communication:
            return []
        c = self.communication
        return [
            {"edge": list(e), "sent": int(s), "lost": int(lo)}
            for e, s, lo in zip(c["edges"], c["sent"], c["lost"])
        ]

    def summary(self) -> dict[str, Any]:
        """The summary's ``network`` entry (JSON-compatible)."""
        sent, lost = self.sent_total(), self.lost_total()
        return {
            "delays": self.delay_text() or "none",
            "communication": (
                "continuous" if self.communication is None else self.communication["description"]
            ),
            "messages_sent": sent if self.communication else None,
            "messages_lost": lost if self.communication else None,
            "loss_fraction": (lost / sent) if sent else None,
            "per_edge": self.per_edge(),
            "control_period": self.control_period,
            "within_paper": self.within_paper,
        }

    def label(self) -> str:
        """A figure title's few words: the delays and whatever else departs from the paper."""
        if self.varying_delays:
            upper = max(delay_upper(m) for m in self.varying_delays.values())
            words = [f"time-varying delays up to {upper:g} s"]
        else:
            words = [self.delay_text("latex") or "no delay"]
        if self.communication is not None:
            words.append(_short_communication(self.communication))
        if self.control_period is not None:
            words.append(f"tau held {self.control_period * 1e3:g} ms")
        return "; ".join(words)


def delay_upper(model: Mapping[str, Any]) -> float:
    """The largest value a recorded delay model takes [s]."""
    if model.get("kind") == "constant":
        return float(model["T"])
    if "mean" in model:
        return float(model["mean"]) + float(model.get("amplitude", 0.0))
    return float(model.get("upper", 0.0))


def _short_communication(c: Mapping[str, Any]) -> str:
    tx = c.get("transmission")
    period = tx.get("period") if isinstance(tx, Mapping) else None
    text = "sampled" if period is None else f"sent every {period * 1e3:g} ms"
    sent, lost = int(sum(c["sent"])), int(sum(c["lost"]))
    if lost:
        text += f", {lost / sent:.0%} lost"
    return text


def network_record(settings: Mapping[str, Any]) -> NetworkRecord:
    """The :class:`NetworkRecord` of ``Trajectory.settings``."""
    delays = settings.get("delays")
    constant = varying = None
    if isinstance(delays, Mapping):
        varying = {(int(k.split(",")[0]), int(k.split(",")[1])): dict(v) for k, v in delays.items()}
        if all(m.get("kind") == "constant" for m in varying.values()):  # recorded per edge
            n = int(max(max(e) for e in varying)) + 1 if varying else 0
            constant = np.zeros((n, n))
            for (i, j), m in varying.items():
                constant[i, j] = float(m["T"])
            varying = None
    elif delays is not None:
        constant = np.asarray(delays, dtype=float)
    return NetworkRecord(
        constant_delays=constant,
        varying_delays=varying,
        delay_model=settings.get("delay_model"),
        communication=settings.get("communication"),
        control_period=settings.get("control_period"),
    )
