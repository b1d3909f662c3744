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

ARRAYS = ("t", "q", "v", "tau", "y", "x", "graph_index", "graph_adjacency")
V1_ARRAYS = ("t", "q", "v", "z", "s", "tau", "graph_index", "graph_adjacency", "s_energy")
CASES = 400  # random corruptions per property test run
SEED = 10


@pytest.fixture(scope="module")
def run(fleet: list[lagcons.Robot], paper_topology: lagcons.RandomSwitching) -> Trajectory:
    """Simulation 1's fleet and controller, 0.2 s: 41 samples."""
    controller = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    q0 = lagcons.paper_initial_positions()
    return lagcons.simulate(fleet, controller, paper_topology, q0, t_final=0.2, dt=0.005)


@pytest.fixture(scope="module")
def per_robot() -> Trajectory:
    """A mixed fleet (6 and 4 parameters: theta_hat of different sizes per robot), 0.1 s."""
    paths = lagcons.paper_arm_paths()
    fleet = [
        lagcons.Robot.from_urdf(paths[0]),
        lagcons.Robot.from_urdf(paths[1], gravity=(0.0, 0.0, 0.0)),
        lagcons.Robot.from_urdf(paths[2]),
    ]
    topology = lagcons.FixedTopology(lagcons.Digraph.from_edges(3, [(1, 0), (2, 1)]))
    controller = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    q0 = lagcons.paper_initial_positions()[:3]
    traj = lagcons.simulate(fleet, controller, topology, q0, t_final=0.1, dt=0.005)
    assert isinstance(traj.theta_hat, list)  # per robot: 6, 4, 6 parameters
    return traj


@pytest.fixture(scope="module")
def pd_run() -> Trajectory:
    """A non-adaptive controller (PD): no outputs, no state, no Lyapunov constants."""
    fleet = lagcons.load_paper_fleet()[:3]
    topology = lagcons.FixedTopology(lagcons.Digraph.from_edges(3, [(1, 0), (0, 1), (2, 1)]))
    controller = lagcons.PDConsensus(Kp=50.0, Kd=20.0, gravity_model=fleet)
    q0 = lagcons.paper_initial_positions()[:3]
    return lagcons.simulate(fleet, controller, topology, q0, t_final=0.1, dt=0.005)


def v1_arrays(run: Trajectory) -> dict[str, np.ndarray]:
    """The arrays of ``run`` as lagcons 0.1 saved them (format version 1)."""
    arrays = {name: np.asarray(getattr(run, name)) for name in V1_ARRAYS}
    arrays["theta_hat"] = np.asarray(run.theta_hat)
    for i in range(run.n_robots):
        arrays[f"theta_true_{i}"] = run.theta_true[i]
        arrays[f"gamma_inverse_{i}"] = run.gamma_inverse[i]
    meta = {
        "format": "lagcons-trajectory",
        "version": 1,
        "robot_names": run.robot_names,
        "theta_hat_stacked": True,
        "settings": {**run.settings, "controller": {"alpha": 3.0, "K": 30.0, "Gamma": 6.0}},
    }
    arrays["meta_json"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    return arrays


def _same_array(a: object, b: object) -> bool:
    x, y = np.asarray(a), np.asarray(b)
    return x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y)


def identical(a: Trajectory, b: Trajectory) -> bool:
    """Every array equal in dtype, shape and value; layout, names and settings equal."""
    if (a.theta_true is None) != (b.theta_true is None) or set(a.outputs) != set(b.outputs):
        return False
    pairs = [(getattr(a, name), getattr(b, name)) for name in ARRAYS]
    pairs += [(a.outputs[k], b.outputs[k]) for k in a.outputs]
    if a.theta_true is not None and b.theta_true is not None:
        pairs += zip(a.theta_true, b.theta_true, strict=True)
        pairs += zip(a.gamma_inverse or [], b.gamma_inverse or [], strict=True)
    return (
        all(_same_array(x, y) for x, y in pairs)
        and a.state_layout == b.state_layout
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
        one = list(a.shape)
        one[axis] = 1
        pad = np.take(a, [-1], axis=axis) if a.shape[axis] else np.zeros(one, a.dtype)
        a = np.concatenate([a, pad], axis=axis)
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
    edits = [
        ("format", [None, "lagcons-trajectorx", "npz", 1, {"name": "lagcons-trajectory"}]),
        ("version", [None, 0, -1, "1", 1.0, True, [1], 3]),
        ("robot_names", [None, "arm0", [0, 1, 2, 3, 4, 5], names[:-1], [*names, "x"], {}]),
        ("settings", [None, [], "dt=0.005", 3]),
    ]
    if meta["version"] == 1:
        edits.append(("theta_hat_stacked", [None, "yes", 1, not meta["theta_hat_stacked"]]))
    else:
        layout = meta["state_layout"]
        edits += [
            ("state_layout", [None, [], "z", [["z", [2] * 5]], [[1, [2] * 6]], layout[:1]]),
            ("outputs", [None, "s", [1], ["bad name"], [*meta["outputs"], "u"]]),
            ("adaptive", [None, "yes", 1, not meta["adaptive"]]),
        ]
    key, values = edits[int(rng.integers(0, len(edits)))]
    values = [v for v in values if v != meta.get(key)]  # an edit changes something
    if rng.random() < 0.2:
        del meta[key]
    else:
        meta[key] = values[int(rng.integers(0, len(values)))]
    return with_meta(arrays, meta)


def future_version(good: bytes, arrays: dict, rng: np.random.Generator) -> bytes:
    return with_meta(arrays, {**meta_of(arrays), "version": 2 + int(rng.integers(1, 1000))})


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
def test_save_load_round_trip_is_exact(run, per_robot, pd_run, tmp_path):
    """save then load gives back every array (dtype, shape, bits), name and setting, for the
    paper's controller (one and several parameter counts) and a non-adaptive one."""
    for k, traj in enumerate((run, per_robot, pd_run)):
        back = Trajectory.load(traj.save(tmp_path / f"run{k}.npz"))
        assert identical(back, traj)
        assert isinstance(back.theta_hat if k < 2 else None, np.ndarray) == (k == 0)
    assert pd_run.state_parts == () and pd_run.outputs == {} and pd_run.theta_true is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run0.npz", "run1.npz", "run2.npz"]


def test_version_1_files_still_load(run, tmp_path):
    """A file as lagcons 0.1 wrote it (format version 1) loads into the same record:
    z and theta_hat as state parts, s and s_energy as outputs, y = v + alpha q."""
    path = tmp_path / "v1.npz"
    path.write_bytes(npz_bytes(v1_arrays(run)))
    old = Trajectory.load(path)
    for name in ("t", "q", "v", "tau", "z", "s", "s_energy", "graph_index", "graph_adjacency"):
        np.testing.assert_array_equal(getattr(old, name), getattr(run, name))
    np.testing.assert_array_equal(old.theta_hat, run.theta_hat)
    np.testing.assert_allclose(old.y, run.y, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(old.lyapunov(), run.lyapunov())
    assert old.state_layout == run.state_layout


def test_extra_arrays_are_not_read(run, tmp_path):
    """An array added to a saved .npz (a user's note) is ignored: the load is still exact."""
    arrays = read_members(run.save(tmp_path / "run.npz"))
    path = tmp_path / "annotated.npz"
    path.write_bytes(npz_bytes({**arrays, "note": np.array(["tuned gains"], dtype=object)}))
    assert identical(Trajectory.load(path), run)


def test_every_corruption_is_a_trajectory_file_error(run, per_robot, pd_run, tmp_path):
    """Random corruptions raise TrajectoryFileError naming the file; nothing else, no bad load.

    The only load allowed is after a byte flip that missed everything read
    (a timestamp, an unused header field): the trajectory must then be the
    original exactly.
    """
    bases, originals = [], []
    for k, traj in enumerate((run, per_robot, pd_run)):
        path = traj.save(tmp_path / f"good{k}.npz")
        bases.append((path.read_bytes(), read_members(path)))
        originals.append(Trajectory.load(path))
    v1 = tmp_path / "good_v1.npz"  # the version-1 reader is held to the same standard
    v1.write_bytes(npz_bytes(v1_arrays(run)))
    bases.append((v1.read_bytes(), read_members(v1)))
    originals.append(Trajectory.load(v1))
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
        (None, "format version 3 is newer: this lagcons reads versions [1, 2]"),
    ]
    for bad, expected in cases:
        data = with_meta(arrays, {**meta_of(arrays), "version": 3}) if bad is None else None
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
    ("name", "cut", "named"),
    [
        ("q", lambda a: a[:10], "q"),
        ("tau", lambda a: a[:, :, :1], "tau"),
        ("y", lambda a: a[:-1], "y"),
        ("x", lambda a: a[:, :3], "x"),
        ("graph_index", lambda a: a[:-1], "graph_index"),
        ("graph_adjacency", lambda a: a[:, :5], "graph_adjacency"),
        ("outputs", lambda o: {**o, "s_energy": o["s_energy"][:5]}, "output 's_energy'"),
        ("state_layout", lambda a: (("z", (2,) * 5), a[1]), "state_layout part 'z'"),
        ("theta_true", lambda a: a[:5], "theta_true"),
        ("gamma_inverse", lambda a: [g[:1] for g in a], "gamma_inverse"),
        ("robot_names", lambda a: a[:4], "q"),  # n comes from robot_names: q disagrees
    ],
)
def test_inconsistent_trajectory_is_a_shape_error(run, name, cut, named):
    """A Trajectory built in Python with one inconsistent array raises ShapeError naming it."""
    fields = {
        f: getattr(run, f)
        for f in (*ARRAYS, "state_layout", "outputs", "theta_true", "gamma_inverse")
    }
    fields |= {"robot_names": run.robot_names, "settings": run.settings}
    fields[name] = cut(fields[name])
    with pytest.raises(ShapeError, match=rf"^{re.escape(named)}"):
        Trajectory(**fields)


def test_parts_and_outputs_by_name(run, pd_run):
    """The state parts and outputs are reachable by name; a missing one is an error naming
    what the run has."""
    assert run.state_parts == ("z", "theta_hat") and set(run.outputs) == {"s", "s_energy"}
    np.testing.assert_array_equal(run.state("z"), run.z)
    np.testing.assert_array_equal(run.state_of("theta_hat", 2), run.theta_hat_of(2))
    np.testing.assert_array_equal(run.y, run.v + 3.0 * run.q)  # xi = v + alpha q, sent
    with pytest.raises(InvalidArgumentError, match="no state part 'z'.*none"):
        _ = pd_run.z
    with pytest.raises(InvalidArgumentError, match="recorded no 's'"):
        _ = pd_run.s
    with pytest.raises(InvalidArgumentError, match=r"lyapunov\(\) needs an adaptive"):
        pd_run.lyapunov()
    np.testing.assert_array_equal(pd_run.y, pd_run.q)  # PD sends q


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
