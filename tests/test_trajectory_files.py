"""Trajectory files: an exact round trip, and every bad file a TrajectoryFileError (issue 10)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

import lagcons
from lagcons import InvalidArgumentError, ShapeError, Trajectory

ARRAYS = ("t", "q", "v", "z", "s", "tau", "graph_index", "graph_adjacency", "s_energy")
CASES = 400  # random corruptions per property test run
SEED = 10


@pytest.fixture(scope="module")
def run() -> Trajectory:
    """Simulation 1's fleet and controller, 0.2 s: 41 samples."""
    fleet = lagcons.load_paper_fleet()
    topology = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0)
    controller = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    q0 = lagcons.paper_initial_positions()
    return lagcons.simulate(fleet, controller, topology, q0, t_final=0.2, dt=0.005)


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


# -- the tests ---------------------------------------------------------------------------
def test_save_refuses_a_directory(run, tmp_path):
    """save to an existing folder (even one named *.npz) is an InvalidArgumentError naming it."""
    folder = tmp_path / "run.npz"
    folder.mkdir()
    with pytest.raises(InvalidArgumentError, match="is a directory") as info:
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
