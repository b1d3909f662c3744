"""Study files: a scenario, overrides, and the runs of a grid, Monte Carlo repeats and samples.

The format (TOML; see :mod:`lagcons.study`)::

    scenario = "paper_switching_delays"   # a shipped scenario name, or a path (from this file)
    name = "delay_alpha"                  # default: the file's stem
    fit_decay = false                     # also record eq. (9)'s l1, l2 fitted to Phi per run
                                          #   (former name: predict_decay)
    trajectories = 0                      # N > 0: keep each run's trajectory, one sample in N,
                                          #   as runs/<run id>.npz (off by default)
    t_final = 40.0                        # any scenario key may be overridden, top level ...
    "controller.K" = 20.0                 # ... or dotted ("robots[0].perturb.spread" too)

    [grid]                                # full factorial over dotted scenario keys
    "delays" = [0.0, 0.5, 1.0]
    "controller.alpha" = [1.0, 3.0]

    [repeat]                              # each grid point for each value (Monte Carlo)
    "topology.seed" = { range = 20 }      # 0..19; or a list of values

    [sample]                              # random designs: count draws of every key
    count = 50
    seed = 0
    "controller.Gamma" = { log_uniform = [0.5, 20.0] }
    "controller.alpha" = { uniform = [1.0, 10.0] }

Every run is the scenario's TOML document with its overrides applied; each is
validated with the scenario parser (:func:`~lagcons.scenario.parse_scenario_document`)
before anything runs, so a typo in a key is refused with the nearest valid
key, as in a scenario file. A run's id is a hash of its scenario document: the
same run has the same id in every study and on every machine.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import itertools
import json
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from .._validation import is_integer
from ..errors import ScenarioError

__all__ = ["Run", "Study", "read_study", "apply_overrides"]

#: The most runs a study may have (its grid points x samples x repeats): each run is
#: validated before any starts (a millisecond each) and is seconds of cluster time.
#: Split a larger design into several study files.
MAX_RUNS = 10_000
#: A run's id: the first 16 hex digits of the SHA-256 of its scenario document.
RUN_ID = re.compile(r"[0-9a-f]{16}")

#: the keys of a study file that are not scenario overrides
STUDY_KEYS = (
    "scenario",
    "name",
    "fit_decay",
    "predict_decay",  # fit_decay's former name, still read
    "trajectories",
    "grid",
    "repeat",
    "sample",
)
_SAMPLE_KEYS = ("count", "seed")
_DISTRIBUTIONS = ("uniform", "log_uniform")
_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


@dataclass(frozen=True)
class Run:
    """One run of a study: ``overrides`` (dotted key -> value, the study's top-level ones
    included), ``varied`` (the grid, sample and repeat keys only), its id and position."""

    run_id: str
    index: int
    overrides: Mapping[str, Any]
    varied: Mapping[str, Any]
    document: Mapping[str, Any] = field(repr=False)


@dataclass(frozen=True, eq=False)
class Study:
    """A validated study file.

    ``grid``/``repeat`` map dotted keys to their values in order; ``sample``
    the sampled keys to (distribution, low, high); ``runs`` every run (grid
    points x samples x repeats, the repeat keys innermost); ``digest`` a hash
    of what decides the results (the scenario document, overrides and design),
    which a study folder records.
    """

    path: Path
    name: str
    scenario_path: Path
    overrides: Mapping[str, Any]
    grid: Mapping[str, tuple[Any, ...]]
    repeat: Mapping[str, tuple[Any, ...]]
    sample: Mapping[str, tuple[str, float, float]]
    sample_count: int
    sample_seed: int
    #: record eq. (9)'s l1, l2 fitted to Phi(t, t0) per run (``fit_decay``)
    fit_decay: bool
    #: 0: no trajectories kept; N >= 1: each run's trajectory, one sample in N, in runs/.
    trajectories: int
    runs: tuple[Run, ...]
    digest: str
    text: str

    @property
    def axes(self) -> tuple[str, ...]:
        """The varied keys: grid keys, sampled keys, then repeat keys."""
        return (*self.grid, *self.sample, *self.repeat)

    def scenario_of(self, run: Run) -> Any:
        """The run's validated :class:`~lagcons.Scenario`."""
        from ..scenario.parse import parse_scenario_document

        return parse_scenario_document(dict(run.document), self.scenario_path)


def run_id_of(document: Mapping[str, Any]) -> str:
    """The id of the run whose checked scenario document is ``document`` (:data:`RUN_ID`)."""
    return hashlib.sha256(_canonical(document).encode()).hexdigest()[:16]


def _canonical(value: Any) -> str:
    """JSON with sorted keys: the same value always gives the same text (and hash)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)


def _split_key(key: str) -> list[str | int]:
    """``"robots[0].perturb.spread"`` -> ``["robots", 0, "perturb", "spread"]`` (ValueError)."""
    parts: list[str | int] = []
    for segment in key.split("."):
        m = _SEGMENT.match(segment)
        if m is None:
            raise ValueError(segment)
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return parts


def apply_overrides(document: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of a scenario's TOML ``document`` with dotted-key ``overrides`` set.

    Missing tables are created (the scenario parser then judges the key), and a
    key through a value that is not a table replaces that value by a table
    (``"delays.kind" = "sinusoidal"`` on a scenario of ``delays = 1.0``: the constant
    becomes a delay model); a list index past the end raises ValueError naming the key.
    """
    doc = copy.deepcopy(dict(document))
    for key, value in overrides.items():
        parts = _split_key(key)
        node: Any = doc
        for k, part in enumerate(parts[:-1]):
            nxt = parts[k + 1]
            if isinstance(part, int):
                if not isinstance(node, list) or part >= len(node):
                    raise ValueError(f"{key}: no element [{part}]")
                node = node[part]
                continue
            if not isinstance(node, dict):
                raise ValueError(f"{key}: {part!r} is not inside a table")
            if part not in node or (
                not isinstance(nxt, int) and not isinstance(node[part], (dict, list))
            ):
                node[part] = [] if isinstance(nxt, int) else {}
            node = node[part]
        last = parts[-1]
        if isinstance(last, int):
            if not isinstance(node, list) or last >= len(node):
                raise ValueError(f"{key}: no element [{last}]")
            node[last] = copy.deepcopy(value)
        elif not isinstance(node, dict):
            raise ValueError(f"{key}: not inside a table")
        else:
            node[last] = copy.deepcopy(value)
    return doc


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables -> dotted keys (``{"controller": {"alpha": 3}}`` -> ``controller.alpha``)."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, f"{key}."))
        else:
            out[key] = v
    return out


class _StudyReader:
    """Errors naming the study file and the key (a :class:`ScenarioError`)."""

    def __init__(self, path: Path) -> None:
        self.file = str(path)

    def error(
        self, message: str, key: str | None, value: Any = None, valid: Any = None
    ) -> NoReturn:
        raise ScenarioError(message, file=self.file, key=key, value=value, valid=valid)

    def values(self, raw: Any, key: str) -> tuple[Any, ...]:
        """A non-empty list, or ``{ range = N }`` (0..N-1) / ``{ range = [a, b] }`` (a..b-1)."""
        if isinstance(raw, dict):
            if set(raw) != {"range"}:
                bad = sorted(set(raw) - {"range"})
                near = difflib.get_close_matches(bad[0], ["range"], n=1) if bad else []
                hint = "; did you mean 'range'?" if near else ""
                self.error(
                    f"unknown key {bad[0] if bad else ''!r}{hint} (valid: range)",
                    key,
                    raw,
                    "a list of values, or { range = N }",
                )
            r = raw["range"]
            if isinstance(r, int) and not isinstance(r, bool) and r >= 1:
                return tuple(range(self.count(r, key)))
            if (
                isinstance(r, list)
                and len(r) == 2
                and all(isinstance(x, int) and not isinstance(x, bool) for x in r)
                and r[0] < r[1]
            ):
                self.count(r[1] - r[0], key)
                return tuple(range(r[0], r[1]))
            self.error(
                f"range = {r!r} is not an integer >= 1 nor [start, stop] with start < stop",
                key,
                r,
                "range = N (0..N-1) or range = [start, stop]",
            )
        if not isinstance(raw, list) or not raw:
            self.error(
                f"{raw!r} is not a non-empty list of values",
                key,
                raw,
                "a list of values, or { range = N }",
            )
        self.count(len(raw), key)
        return tuple(raw)

    def count(self, number: int, key: str, what: str = "values") -> int:
        """``number`` (of values, samples, runs) when it is at most MAX_RUNS; else an error."""
        if number > MAX_RUNS:
            self.error(
                f"{number:,} {what}, more than a study may run (MAX_RUNS = {MAX_RUNS:,}); "
                "split the design into several study files",
                key,
                number,
                f"at most {MAX_RUNS:,} runs",
            )
        return number


def _blamed(keys: Mapping[str, Any], exc: ScenarioError) -> str:
    """The study key among ``keys`` (dotted) an error of the scenario parser is about: the
    key it names; else the first key inside the table it names; else the deepest key
    whose table holds what it names; else the first."""
    cause = str(getattr(exc, "key", "") or "")
    if cause in keys:
        return cause
    inside = [k for k in keys if k.startswith(cause + ".")] if cause else []
    if inside:
        return inside[0]
    around = [k for k in keys if cause.startswith(k + ".") or cause.startswith(k + "[")]
    return max(around, key=len) if around else next(iter(keys))


def _relay(
    exc: ScenarioError, study_file: str, study_key: str, applied: str | None
) -> ScenarioError:
    """The scenario parser's error, reworded to name the study file and key."""
    text = str(exc)
    if exc.file and text.startswith(f"{exc.file}: "):
        text = text[len(exc.file) + 2 :]
    if applied is not None and exc.key == applied and text.startswith(f"key '{applied}': "):
        text = text[len(f"key '{applied}': ") :]
    return ScenarioError(text, file=study_file, key=study_key, value=exc.value, valid=exc.valid)


def read_study(path: str | os.PathLike[str]) -> Study:
    """Read a study file and validate every run against the scenario schema.

    Raises :class:`~lagcons.errors.ScenarioError` naming the study file and the
    key: a missing or malformed file, an unknown study key (the nearest valid
    key suggested), a scenario key the scenario does not accept (its nearest
    valid key), a value of the wrong type, an empty design.
    """
    from ..scenario.parse import (
        _TOP_KEYS,
        NAME_RULE,
        name_message,
        parse_scenario_document,
        read_scenario_document,
        read_toml,
        shipped_scenario,
    )

    p = Path(path)
    r = _StudyReader(p)
    text, doc = read_toml(p, r, "study file")

    for key in doc:
        if key not in STUDY_KEYS and key.split(".")[0].split("[")[0] not in _TOP_KEYS:
            valid = [*STUDY_KEYS, *_TOP_KEYS]
            near = difflib.get_close_matches(key, valid, n=1, cutoff=0.5)
            hint = f"; did you mean '{near[0]}'?" if near else ""
            r.error(
                f"unknown key '{key}'{hint} (study keys: {', '.join(STUDY_KEYS)}, or a "
                "scenario key)",
                key,
                key,
                valid,
            )
    if "scenario" not in doc:
        r.error("required key is missing", "scenario", None, "a shipped scenario name or a path")
    scen = doc["scenario"]
    if not isinstance(scen, str):
        r.error(f"{scen!r} is not a string", "scenario", scen, "a shipped scenario name or a path")
    candidate = (p.parent / scen).resolve()
    if scen.endswith(".toml") or "/" in scen or candidate.is_file():
        if not candidate.is_file():
            r.error(
                f"no scenario file at {str(candidate)!r}",
                "scenario",
                scen,
                "a shipped scenario name or a path relative to the study file",
            )
        scenario_path = candidate
    else:
        try:
            scenario_path = shipped_scenario(scen)
        except ScenarioError as exc:
            raise ScenarioError(
                exc.message, file=str(p), key="scenario", value=scen, valid=exc.valid
            ) from exc
    try:
        base, _ = read_scenario_document(scenario_path)
    except ScenarioError as exc:
        raise _relay(exc, str(p), "scenario", None) from exc

    name = doc.get("name", p.stem)
    if not isinstance(name, str):
        r.error(f"{name!r} is not a string", "name", name, "a string")
    bad_name = name_message(name, given="name" in doc)
    if bad_name is not None:
        r.error(bad_name, "name", name, NAME_RULE)
    keep_every = doc.get("trajectories", 0)
    if not is_integer(keep_every, 0):
        r.error(
            f"{keep_every!r} is not an integer >= 0",
            "trajectories",
            keep_every,
            "0 (off) or N >= 1: keep one sample in N of each run",
        )
    if "fit_decay" in doc and "predict_decay" in doc:
        r.error(
            "fit_decay and its former name predict_decay are both given",
            "predict_decay",
            doc["predict_decay"],
            "fit_decay only",
        )
    fit_key = "predict_decay" if "predict_decay" in doc else "fit_decay"
    predict = doc.get(fit_key, False)
    if not isinstance(predict, bool):
        r.error(f"{predict!r} is not true or false", fit_key, predict, "true or false")

    overrides = _flatten({k: v for k, v in doc.items() if k not in STUDY_KEYS})
    tables: dict[str, dict[str, tuple[Any, ...]]] = {}
    for section in ("grid", "repeat"):
        raw = doc.get(section, {})
        if not isinstance(raw, dict):
            r.error(f"{raw!r} is not a table", section, raw, f"a [{section}] table")
        # a table of lists or tables is a nested key ([grid.controller] alpha = [...]): flatten
        # it; any other table is judged as { range = ... }
        flat: dict[str, Any] = {}
        for k, v in raw.items():
            nested = isinstance(v, dict) and all(isinstance(x, (list, dict)) for x in v.values())
            if nested and "range" not in v:
                flat.update({f"{k}.{kk}": vv for kk, vv in _flatten(v).items()})
            else:
                flat[k] = v
        if section in doc and not flat:
            r.error(
                f"the [{section}] table has no keys: a study of it has no runs; give "
                f'"key" = [values] in it, or remove it',
                section,
                raw,
                f'"key" = [values] in [{section}], or no [{section}] table',
            )
        tables[section] = {k: r.values(v, f"{section}.{k}") for k, v in flat.items()}
    sample: dict[str, tuple[str, float, float]] = {}
    count, seed = 0, 0
    if "sample" in doc:
        raw = doc["sample"]
        if not isinstance(raw, dict):
            r.error(f"{raw!r} is not a table", "sample", raw, "a [sample] table")
        raw_count, raw_seed = raw.get("count"), raw.get("seed", 0)
        if not is_integer(raw_count, 1):
            r.error(
                f"count = {raw_count!r} is not an integer >= 1", "sample.count", raw_count, ">= 1"
            )
        if not is_integer(raw_seed, 0):
            r.error(f"seed = {raw_seed!r} is not an integer >= 0", "sample.seed", raw_seed, ">= 0")
        count, seed = int(raw_count), int(raw_seed)  # type: ignore[arg-type]  # checked above
        r.count(count, "sample.count", "samples")
        for k, spec in raw.items():
            if k in _SAMPLE_KEYS:
                continue
            key = f"sample.{k}"
            if not isinstance(spec, dict) or len(spec) != 1:
                r.error(
                    f"{spec!r} is not one distribution",
                    key,
                    spec,
                    "{ uniform = [low, high] } or { log_uniform = [low, high] }",
                )
            ((dist, bounds),) = spec.items()
            if dist not in _DISTRIBUTIONS:
                near = difflib.get_close_matches(dist, _DISTRIBUTIONS, n=1, cutoff=0.5)
                hint = f"; did you mean '{near[0]}'?" if near else ""
                r.error(f"unknown distribution '{dist}'{hint}", key, dist, list(_DISTRIBUTIONS))
            ok = (
                isinstance(bounds, list)
                and len(bounds) == 2
                and all(isinstance(b, (int, float)) and not isinstance(b, bool) for b in bounds)
                and all(math.isfinite(b) for b in bounds)
                and bounds[0] < bounds[1]
                and (dist == "uniform" or bounds[0] > 0)
            )
            if not ok:
                low = "0 < low" if dist == "log_uniform" else "low"
                r.error(
                    f"{dist} = {bounds!r} is not [low, high] with {low} < high",
                    key,
                    bounds,
                    f"[low, high], {low} < high",
                )
            sample[k] = (dist, float(bounds[0]), float(bounds[1]))
        if not sample:
            r.error("no key to sample", "sample", raw, '"key" = { uniform = [low, high] }')
    grid, repeat = tables["grid"], tables["repeat"]
    sizes = [
        *(len(v) for v in grid.values()),
        *([count] if sample else []),
        *(len(v) for v in repeat.values()),
    ]
    if math.prod(sizes) > MAX_RUNS:
        r.count(
            math.prod(sizes),
            "grid" if grid else "repeat" if repeat else "sample",
            f"runs ({' x '.join(f'{k:,}' for k in sizes)})",
        )
    seen: dict[str, str] = {}
    for section, keys in (
        ("top level", overrides),
        ("grid", grid),
        ("sample", sample),
        ("repeat", repeat),
    ):
        for k in keys:
            if k in seen:
                r.error(f"set both in {seen[k]} and in {section}", k, k, "one place per key")
            seen[k] = section

    # a run's overrides against the scenario: the error names the study key
    def check(doc_overrides: dict[str, Any], study_key: str, applied: str | None) -> dict[str, Any]:
        try:
            document = apply_overrides(base, doc_overrides)
        except ValueError as exc:
            r.error(
                f"cannot set it in the scenario: {exc}",
                study_key,
                None,
                "a key of the scenario file (see lagcons.scenario)",
            )
        try:
            parse_scenario_document(document, scenario_path)
        except ScenarioError as exc:
            raise _relay(exc, str(p), study_key, applied) from exc
        return document

    # every value is checked within a whole run, the baseline (the top-level overrides and
    # the first value of every grid and repeat key): keys of one table work together
    # ("delays.kind" at the top, "delays.amplitude" in the grid make one delay model)
    names = {k: k for k in overrides}
    baseline = dict(overrides)
    for section, table in (("grid", grid), ("repeat", repeat)):
        for k, values in table.items():
            names[k] = f"{section}.{k}"
            baseline[k] = values[0]
    for k, v in baseline.items():  # a key that cannot be set at all, named
        try:
            apply_overrides(base, {k: v})
        except ValueError as exc:
            r.error(
                f"cannot set it in the scenario: {exc}",
                names[k],
                None,
                "a key of the scenario file (see lagcons.scenario)",
            )
    try:
        check(baseline, "", None)
    except ScenarioError as exc:
        cause = exc.__cause__ if isinstance(exc.__cause__, ScenarioError) else exc
        blamed = _blamed(names, cause)
        raise _relay(cause, str(p), names[blamed], blamed) from cause
    for section, table in (("grid", grid), ("repeat", repeat)):
        for k, values in table.items():
            for v in values[1:]:
                check({**baseline, k: v}, f"{section}.{k}", k)

    rng = np.random.default_rng(seed)
    draws: list[dict[str, Any]] = [{}]
    if sample:
        draws = []
        for _ in range(count):
            d: dict[str, Any] = {}
            for k, (dist, lo, hi) in sample.items():
                u = float(rng.uniform(0.0, 1.0))
                d[k] = (
                    lo + u * (hi - lo)
                    if dist == "uniform"
                    else math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
                )
            draws.append(d)
        for k in sample:
            check({**overrides, k: draws[0][k]}, f"sample.{k}", k)

    runs: list[Run] = []
    ids: set[str] = set()
    grid_points = list(itertools.product(*grid.values())) if grid else [()]
    repeat_points = list(itertools.product(*repeat.values())) if repeat else [()]
    for point in grid_points:
        for draw in draws:
            for rep in repeat_points:
                varied = {**dict(zip(grid, point)), **draw, **dict(zip(repeat, rep))}
                every = {**overrides, **varied}
                label = ", ".join(f"{k} = {v!r}" for k, v in varied.items()) or "the scenario"
                document = check(every, f"run ({label})", None)
                run_id = run_id_of(document)
                if run_id in ids:
                    r.error(
                        f"two runs are the same scenario ({label})",
                        "grid",
                        label,
                        "distinct values on every axis",
                    )
                ids.add(run_id)
                runs.append(Run(run_id, len(runs), every, varied, document))
    digest_doc = {
        "scenario": base,
        "overrides": overrides,
        "grid": grid,
        "repeat": repeat,
        "sample": {"count": count, "seed": seed, "keys": sample},
        "predict_decay": predict,  # fit_decay's former name: kept, so digests do not change
        "trajectories": keep_every,
    }
    digest = hashlib.sha256(_canonical(digest_doc).encode()).hexdigest()
    return Study(
        path=p.resolve(),
        name=name,
        scenario_path=scenario_path,
        overrides=overrides,
        grid=grid,
        repeat=repeat,
        sample=sample,
        sample_count=count,
        sample_seed=seed,
        fit_decay=predict,
        trajectories=keep_every,
        runs=tuple(runs),
        digest=digest,
        text=text,
    )
