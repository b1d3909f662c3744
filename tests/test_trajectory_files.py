"""Trajectory files: an exact round trip, and every bad file a TrajectoryFileError (issue 10)."""

from __future__ import annotations

import io
import json
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

import lagcons
from lagcons import InvalidArgumentError, ShapeError, Trajectory, TrajectoryFileError
from lagcons.cli import main

ARRAYS = ("t", "q", "v", "z", "s", "tau", "graph_index", "graph_adjacency", "s_energy")
CASES = 400  # random corruptions per property test run
SEED = 10


@pytest.fixture(scope="module")
def run(fleet: list[lagcons.Robot], paper_topology: lagcons.RandomSwitching) -> Trajectory:
    """Simulation 1's fleet and controller, 0.2 s: 41 samples."""
    controller = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    q0 = lagcons.paper_initial_positions()
    return lagcons.simulate(fleet, controller, paper_topology, q0, t_final=0.2, dt=0.005)


@pytest.fixture(scope="module")
def per_robot(run: Trajectory) -> Trajectory:
    """The same run with theta_hat stored per robot (theta_hat_i), as for mixed fleets."""
    theta_hat = [run.theta_hat_of(i).copy() for i in range(run.n_robots)]
    fields = {name: getattr(run, name) for name in ARRAYS}
    return Trajectory(
        **fields,
        theta_hat=theta_hat,
        theta_true=run.theta_true,
        gamma_inverse=run.gamma_inverse,
        robot_names=run.robot_names,
        settings=run.settings,
    )


def _same_array(a: object, b: object) -> bool:
    x, y = np.asarray(a), np.asarray(b)
    return x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y)


def identical(a: Trajectory, b: Trajectory) -> bool:
    """Every array equal in dtype, shape and value; names and settings equal."""
    if isinstance(a.theta_hat, np.ndarray) != isinstance(b.theta_hat, np.ndarray):
        return False
    pairs = [(getattr(a, name), getattr(b, name)) for name in ARRAYS]
    if isinstance(a.theta_hat, np.ndarray):
        pairs.append((a.theta_hat, b.theta_hat))
    else:
        pairs += zip(a.theta_hat, b.theta_hat, strict=True)
    pairs += zip(a.theta_true, b.theta_true, strict=True)
    pairs += zip(a.gamma_inverse, b.gamma_inverse, strict=True)
    return (
        all(_same_array(x, y) for x, y in pairs)
        and a.robot_names == b.robot_names
        and a.settings == b.settings
    )


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An .npz holding ``arrays``, as np.savez_compressed writes it (pickles allowed)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def read_members(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as data:
        return {key: data[key] for key in data.files}


def meta_of(arrays: dict[str, np.ndarray]) -> dict:
    return json.loads(arrays["meta_json"].tobytes())


def with_meta(arrays: dict[str, np.ndarray], meta: object) -> bytes:
    text = meta if isinstance(meta, bytes) else json.dumps(meta).encode()
    return npz_bytes({**arrays, "meta_json": np.frombuffer(text, dtype=np.uint8)})


# -- the corruptions: each returns the bad file's bytes -----------------------------------
# a Corruption gets (good file bytes, its arrays, rng)
Corruption = Callable[[bytes, dict[str, np.ndarray], np.random.Generator], bytes]


def truncate(good: bytes, arrays: dict, rng: np.random.Generator) -> bytes:
    return good[: int(rng.integers(0, len(good)))]


def flip_byte(good: bytes, arrays: dict, rng: np.random.Generator) -> bytes:
    bad = bytearray(good)
    bad[int(rng.integers(0, len(bad)))] ^= int(rng.integers(1, 256))
    return bytes(bad)


def random_bytes(good: bytes, arrays: dict, rng: np.random.Generator) -> bytes:
    prefix = good[:4] if rng.random() < 0.5 else b""  # sometimes even the zip magic
    return prefix + rng.bytes(int(rng.integers(0, 2000)))


def remove_key(good: bytes, arrays: dict, rng: np.random.Generator) -> bytes:
    key = str(rng.choice(sorted(arrays)))
    return npz_bytes({k: a for k, a in arrays.items() if k != key})


def resize(good: bytes, arrays: dict, rng: np.random.Generator) -> bytes:
    key = str(rng.choice(sorted(arrays)))
    a = arrays[key]
    # one more or one fewer graph is a consistent file: change a graph's size instead
    axis = int(rng.integers(1, 3)) if key == "graph_adjacency" else int(rng.integers(0, a.ndim))
    if rng.random() < 0.5 and a.shape[axis] > 0:
        a = np.delete(a, -1, axis=axis)
    else:
        a = np.concatenate([a, np.take(a, [-1], axis=axis)], axis=axis)
    return npz_bytes({**arrays, key: a})


def wrong_dtype(good: bytes, arrays: dict, rng: np.random.Generator) -> bytes:
    key = str(rng.choice(sorted(arrays)))
    if key == "meta_json":
        new: np.ndarray = arrays[key].astype(rng.choice([np.int64, np.float32, np.bool_]))
    else:
        wrong = ["complex", "bool", "str", "object", "int" if key != "graph_index" else "float"]
        kind = str(rng.choice(wrong))
        a = arrays[key]
        new = {
            "complex": lambda: a.astype(np.complex128),
            "bool": lambda: a.astype(bool),
            "str": lambda: a.astype("<U6"),
            "object": lambda: a.astype(object),
            "int": lambda: a.astype(np.int64),
            "float": lambda: a.astype(np.float64),
        }[kind]()
    return npz_bytes({**arrays, key: new})


def non_finite(good: bytes, arrays: dict, rng: np.random.Generator) -> bytes:
    floats = [k for k, a in arrays.items() if a.dtype.kind == "f" and a.size]
    key = str(rng.choice(sorted(floats)))
    a = arrays[key].copy()
    a.flat[int(rng.integers(0, a.size))] = rng.choice([np.nan, np.inf, -np.inf])
    return npz_bytes({**arrays, key: a})


def meta_garbage(good: bytes, arrays: dict, rng: np.random.Generator) -> bytes:
    meta = meta_of(arrays)
    text = json.dumps(meta).encode()
    choices = [
        rng.bytes(int(rng.integers(0, 64))),  # random bytes
        b"\xff\xfe" + text,  # not UTF-8
        text[: int(rng.integers(0, len(text)))],  # cut JSON
        b"[" * 100_000,  # nested beyond the JSON parser's recursion limit
        b'{"version": 1' + b"0" * 5000 + b"}",  # an int too long to convert
        json.dumps([meta]).encode(),  # not an object
        b"3",
        b'"lagcons-trajectory"',
        b"null",
    ]
    return with_meta(arrays, choices[int(rng.integers(0, len(choices)))])


def meta_edit(good: bytes, arrays: dict, rng: np.random.Generator) -> bytes:
    meta = meta_of(arrays)
    names = meta["robot_names"]
    key, values = [
        ("format", [None, "lagcons-trajectorx", "npz", 1, {"name": "lagcons-trajectory"}]),
        ("version", [None, 0, -1, "1", 1.0, True, [1]]),
        ("robot_names", [None, "arm0", [0, 1, 2, 3, 4, 5], names[:-1], [*names, "x"], {}]),
        ("theta_hat_stacked", [None, "yes", 1, not meta["theta_hat_stacked"]]),
        ("settings", [None, [], "dt=0.005", 3]),
    ][int(rng.integers(0, 5))]
    if rng.random() < 0.2:
        del meta[key]
    else:
        meta[key] = values[int(rng.integers(0, len(values)))]
    return with_meta(arrays, meta)


def future_version(good: bytes, arrays: dict, rng: np.random.Generator) -> bytes:
    return with_meta(arrays, {**meta_of(arrays), "version": 1 + int(rng.integers(1, 1000))})


def graph_index_out_of_range(good: bytes, arrays: dict, rng: np.random.Generator) -> bytes:
    K = arrays["graph_adjacency"].shape[0]
    gi = arrays["graph_index"].copy()
    gi[int(rng.integers(0, gi.size))] = rng.choice([K, K + 7, -1, -K, np.iinfo(gi.dtype).max])
    return npz_bytes({**arrays, "graph_index": gi})


def t_not_increasing(good: bytes, arrays: dict, rng: np.random.Generator) -> bytes:
    t = arrays["t"].copy()
    k = int(rng.integers(1, t.size))
    t[k] = t[k - 1] if rng.random() < 0.5 else t[k - 1] - 1e-3
    return npz_bytes({**arrays, "t": t})


# (corruption, how many cases of CASES); byte flips dominate: they reach the zip's structure
CORRUPTIONS: list[tuple[Corruption, int]] = [
    (truncate, 50),
    (flip_byte, 120),
    (random_bytes, 15),
    (remove_key, 25),
    (resize, 40),
    (wrong_dtype, 30),
    (non_finite, 25),
    (meta_garbage, 25),
    (meta_edit, 35),
    (future_version, 10),
    (graph_index_out_of_range, 15),
    (t_not_increasing, 10),
]
assert sum(count for _, count in CORRUPTIONS) == CASES


def corrupted_files(
    bases: list[tuple[bytes, dict[str, np.ndarray]]], rng: np.random.Generator
) -> Iterator[tuple[str, int, bytes]]:
    """(corruption name, index of the base file, bad bytes), CASES of them."""
    for corrupt, count in CORRUPTIONS:
        for k in range(count):
            b = k % len(bases)
            yield corrupt.__name__, b, corrupt(*bases[b], rng)


# -- the tests ----------------------------------------------------------------------------
def test_save_load_round_trip_is_exact(run, per_robot, tmp_path):
    """save then load gives back every array (dtype, shape, bits), name and setting."""
    for k, traj in enumerate((run, per_robot)):
        back = Trajectory.load(traj.save(tmp_path / f"run{k}.npz"))
        assert identical(back, traj)
        assert isinstance(back.theta_hat, np.ndarray) == (k == 0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run0.npz", "run1.npz"]


def test_extra_arrays_are_not_read(run, tmp_path):
    """An array added to a saved .npz (a user's note) is ignored: the load is still exact."""
    arrays = read_members(run.save(tmp_path / "run.npz"))
    path = tmp_path / "annotated.npz"
    path.write_bytes(npz_bytes({**arrays, "note": np.array(["tuned gains"], dtype=object)}))
    assert identical(Trajectory.load(path), run)


def test_every_corruption_is_a_trajectory_file_error(run, per_robot, tmp_path):
    """Random corruptions raise TrajectoryFileError naming the file; nothing else, no bad load.

    The only load allowed is after a byte flip that missed everything read
    (a timestamp, an unused header field): the trajectory must then be the
    original exactly.
    """
    bases, originals = [], []
    for k, traj in enumerate((run, per_robot)):
        path = traj.save(tmp_path / f"good{k}.npz")
        bases.append((path.read_bytes(), read_members(path)))
        originals.append(Trajectory.load(path))
    path = tmp_path / "case.npz"
    failures: list[str] = []
    harmless_flips = 0
    start = time.perf_counter()
    for name, b, data in corrupted_files(bases, np.random.default_rng(SEED)):
        path.write_bytes(data)
        try:
            loaded = Trajectory.load(path)
        except TrajectoryFileError as exc:
            if str(path) not in str(exc) or "\n" in str(exc):
                failures.append(f"{name}: message does not name the file in one line: {exc}")
        except Exception as exc:  # noqa: BLE001 - the property: nothing else escapes
            failures.append(f"{name}: {type(exc).__module__}.{type(exc).__qualname__}: {exc}")
        else:
            if name != "flip_byte":
                failures.append(f"{name}: loaded silently")
            elif not identical(loaded, originals[b]):
                failures.append(f"{name}: loaded a different trajectory")
            harmless_flips += 1
    elapsed = time.perf_counter() - start
    assert not failures, f"{len(failures)} of {CASES} cases:\n" + "\n".join(failures[:20])
    assert harmless_flips < 60, harmless_flips  # most flips must have been caught
    assert elapsed < 30, elapsed  # ~2 s on 2 shared cores; a bound, not a benchmark


def _file(folder: Path, data: bytes) -> Path:
    (folder / "run.npz").write_bytes(data)
    return folder / "run.npz"


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (lambda d: d / "missing.npz", "no trajectory file"),
        (lambda d: d, "is a directory"),
        (lambda d: _file(d, b""), "not a valid .npz"),
        (lambda d: _file(d, b"hello"), "not a valid .npz"),
    ],
    ids=["missing", "directory", "empty", "text"],
)
def test_unusable_paths_are_named(tmp_path, make, expected):
    """A missing path, a folder, an empty or a non-zip file: TrajectoryFileError naming it."""
    path = make(tmp_path)
    with pytest.raises(TrajectoryFileError, match=expected) as info:
        Trajectory.load(path)
    assert str(path) in str(info.value)


def test_unreadable_file_is_named(run, tmp_path, monkeypatch):
    """A file that cannot be opened (permission) is a TrajectoryFileError naming it."""
    path = run.save(tmp_path / "run.npz")

    def denied(self, *args, **kwargs):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "open", denied)  # root reads a chmod 000 file anyway
    with pytest.raises(TrajectoryFileError, match="permission denied") as info:
        Trajectory.load(path)
    assert str(path) in str(info.value)


def test_inconsistent_file_names_the_problem(run, tmp_path):
    """q with 10 rows while t has N, a missing key, a newer version: the message says which."""
    arrays = read_members(run.save(tmp_path / "run.npz"))
    path = tmp_path / "bad.npz"
    N = run.t.shape[0]
    cases = [
        ({**arrays, "q": arrays["q"][:10]}, f"q has shape (10, 6, 2), expected (N, n, m) = ({N},"),
        ({k: a for k, a in arrays.items() if k != "tau"}, "array 'tau' is missing"),
        (None, "format version 2 is newer: this lagcons reads versions [1]"),
    ]
    for bad, expected in cases:
        data = with_meta(arrays, {**meta_of(arrays), "version": 2}) if bad is None else None
        path.write_bytes(data if data is not None else npz_bytes(bad))
        with pytest.raises(TrajectoryFileError, match=re.escape(expected)):
            Trajectory.load(path)


def test_save_refuses_a_directory(run, tmp_path):
    """save to an existing folder (even one named *.npz) is an InvalidArgumentError naming it."""
    folder = tmp_path / "run.npz"
    folder.mkdir()
    with pytest.raises(InvalidArgumentError, match="is a folder") as info:
        run.save(folder)
    assert str(folder) in str(info.value) and list(folder.iterdir()) == []


@pytest.mark.parametrize(
    ("name", "cut"),
    [
        ("q", lambda a: a[:10]),
        ("tau", lambda a: a[:, :, :1]),
        ("graph_index", lambda a: a[:-1]),
        ("graph_adjacency", lambda a: a[:, :5]),
        ("s_energy", lambda a: a[..., None]),
        ("theta_hat", lambda a: a[:, :3]),
        ("theta_true", lambda a: a[:5]),
        ("gamma_inverse", lambda a: [g[:1] for g in a]),
        ("robot_names", lambda a: a[:4]),
    ],
)
def test_inconsistent_trajectory_is_a_shape_error(run, name, cut):
    """A Trajectory built in Python with one inconsistent array raises ShapeError naming it."""
    fields = {f: getattr(run, f) for f in (*ARRAYS, "theta_hat", "theta_true", "gamma_inverse")}
    fields |= {"robot_names": run.robot_names, "settings": run.settings}
    fields[name] = cut(fields[name])
    named = "q" if name == "robot_names" else name  # n comes from robot_names: q disagrees
    with pytest.raises(ShapeError, match=rf"^{named}\b"):
        Trajectory(**fields)


# -- lagcons play on a damaged run folder -------------------------------------------------
def _run_folder(run: Trajectory, folder: Path) -> Path:
    """trajectory.npz and summary.json as 'lagcons run' writes them (no scenario.toml)."""
    run.save(folder / "trajectory.npz")
    (folder / "summary.json").write_text(json.dumps({"scenario_dir": str(folder)}))
    return folder


def _play_fails_in_one_line(folder: Path, capsys, expected: str) -> None:
    assert main(["play", str(folder), "--no-browser", "--seconds", "0"]) == 1
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err, captured.err
    assert captured.err.startswith("lagcons play: error: ") and expected in captured.err
    assert "http://" not in captured.out  # the viewer never started


@pytest.mark.parametrize(
    "damage",
    [
        lambda p: p.write_bytes(p.read_bytes()[:1000]),
        lambda p: p.write_bytes(p.read_bytes()[:500] + b"\0" * 64 + p.read_bytes()[564:]),
    ],
    ids=["truncated", "zeroed"],
)
def test_play_on_a_corrupted_trajectory_is_one_line(run, tmp_path, capsys, damage):
    """`lagcons play` on a damaged trajectory.npz exits 1 with one line, no traceback."""
    folder = _run_folder(run, tmp_path)
    damage(folder / "trajectory.npz")
    _play_fails_in_one_line(folder, capsys, str(folder / "trajectory.npz"))


@pytest.mark.parametrize(
    "summary",
    [b'{"scenario_dir": ', b"\xff\xfe{}", b"[1, 2]", b'{"scenario_dir": 3}', b"[" * 100_000],
    ids=["cut", "not-utf8", "list", "dir-not-a-string", "deep"],
)
def test_play_on_a_corrupted_summary_is_one_line(run, tmp_path, capsys, summary):
    """`lagcons play` with a bad summary.json exits 1 with one line naming it."""
    folder = _run_folder(run, tmp_path)
    (folder / "summary.json").write_bytes(summary)
    _play_fails_in_one_line(folder, capsys, str(folder / "summary.json"))


@pytest.mark.parametrize("scenario", [None, b"t_final = \xff"], ids=["missing", "not-utf8"])
def test_play_without_a_readable_scenario_is_one_line(run, tmp_path, capsys, scenario):
    """`lagcons play` with scenario.toml missing or not UTF-8 exits 1 with one line naming it."""
    folder = _run_folder(run, tmp_path)
    if scenario is not None:
        (folder / "scenario.toml").write_bytes(scenario)
    _play_fails_in_one_line(folder, capsys, str(folder / "scenario.toml"))
