"""The trajectory file format, read side: a .npz checked member by member (format
version, keys, dtypes, shapes against ``t``, finite values; a truncated or bit-flipped
file is an error naming the file and the problem), version 1 converted. Writing is
:meth:`lagcons.sim.trajectory.Trajectory.to_npz_bytes`; this module holds everything
:meth:`~lagcons.sim.trajectory.Trajectory.load` needs besides.
"""

from __future__ import annotations

import io
import json
import math
import re
import stat
import struct
import tokenize
import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from ..errors import TrajectoryFileError

__all__ = ["TrajectoryFile", "read_v1", "read_v2", "FORMAT", "FORMAT_VERSION", "ARRAYS"]

FORMAT = "lagcons-trajectory"
FORMAT_VERSION = 2
_READABLE_VERSIONS = range(1, FORMAT_VERSION + 1)
#: version 2: any controller (the signal y and the controller state x by named parts)
ARRAYS = ("t", "q", "v", "tau", "y", "x", "graph_index", "graph_adjacency")
_META_KEYS = ("format", "version", "robot_names", "settings")
_META_KEYS_V2 = ("state_layout", "outputs", "adaptive")
#: version 1 (the dynamic-feedback controller only): read and converted
ARRAYS_V1 = ("t", "q", "v", "z", "s", "tau", "graph_index", "graph_adjacency", "s_energy")
# the members of a trajectory .npz (without .npy); any other member is never read
_MEMBER = re.compile(
    "|".join(sorted({*ARRAYS, *ARRAYS_V1}))
    + r"|meta_json|(theta_hat|theta_true|gamma_inverse)_\d+|theta_hat|output_\w+"
)


def _read_floats(
    file: TrajectoryFile, members: dict[str, bytes], keys: Sequence[str]
) -> dict[str, np.ndarray]:
    out = {}
    for key in keys:
        a = file.array(members, key)
        file.dtype(key, a, np.floating)
        file.nowhere(~np.isfinite(a), f"{key} is not finite", a)
        out[key] = a
    return out


def read_v2(
    file: TrajectoryFile, members: dict[str, bytes], meta: dict[str, Any], n: int
) -> dict[str, Any]:
    floats = [k for k in ARRAYS if k != "graph_index"]
    outputs = [f"output_{name}" for name in meta["outputs"]]
    constants = (
        [f"theta_true_{i}" for i in range(n)] + [f"gamma_inverse_{i}" for i in range(n)]
        if meta["adaptive"]
        else []
    )
    # every member the format knows must be accounted for by the metadata
    known = {*ARRAYS, "meta_json", *outputs, *constants}
    stray = sorted(
        k
        for k in members
        if k not in known and re.fullmatch(r"output_\w+|(theta_true|gamma_inverse)_\d+", k)
    )
    file.check(
        not stray, f"arrays {stray} are not described by meta_json (outputs, adaptive)", stray
    )
    a = _read_floats(file, members, [*floats, *outputs, *constants])
    a["graph_index"] = file.array(members, "graph_index")
    file.dtype("graph_index", a["graph_index"], np.integer)
    fields: dict[str, Any] = {k: a[k] for k in ARRAYS}
    fields["state_layout"] = tuple((name, tuple(sizes)) for name, sizes in meta["state_layout"])
    fields["outputs"] = {name: a[f"output_{name}"] for name in meta["outputs"]}
    if meta["adaptive"]:
        fields["theta_true"] = [a[f"theta_true_{i}"] for i in range(n)]
        fields["gamma_inverse"] = [a[f"gamma_inverse_{i}"] for i in range(n)]
    return fields


def read_v1(
    file: TrajectoryFile, members: dict[str, bytes], meta: dict[str, Any], n: int
) -> dict[str, Any]:
    """A version-1 file (the dynamic-feedback controller) as version-2 fields."""
    stacked = meta.get("theta_hat_stacked")
    file.check(isinstance(stacked, bool), "theta_hat_stacked is not bool", stacked)
    theta_keys = ["theta_hat"] if stacked else [f"theta_hat_{i}" for i in range(n)]
    true_keys = [f"theta_true_{i}" for i in range(n)]
    gamma_keys = [f"gamma_inverse_{i}" for i in range(n)]
    floats = [k for k in ARRAYS_V1 if k != "graph_index"]
    a = _read_floats(file, members, [*floats, *theta_keys, *true_keys, *gamma_keys])
    a["graph_index"] = file.array(members, "graph_index")
    file.dtype("graph_index", a["graph_index"], np.integer)
    ctrl = meta["settings"].get("controller")
    alpha = ctrl.get("alpha") if isinstance(ctrl, dict) else None
    ok = isinstance(alpha, (int, float)) and not isinstance(alpha, bool) and alpha > 0
    file.check(ok, "a version-1 file needs settings.controller.alpha > 0", alpha)
    assert isinstance(alpha, (int, float))
    q, z = a["q"], a["z"]
    N = q.shape[0] if q.ndim else 0
    try:
        thetas = (
            [a["theta_hat"][:, i, :] for i in range(a["theta_hat"].shape[1])]
            if stacked
            else [a[k] for k in theta_keys]
        )
        p = [int(th.shape[1]) for th in thetas]
        x = np.concatenate([z.reshape(N, -1), *thetas], axis=1)
        y = a["v"] + float(alpha) * q
    except (ValueError, IndexError) as exc:  # shapes that do not fit together
        file.fail(f"inconsistent arrays: {exc}")
    m = int(q.shape[2]) if q.ndim == 3 else 0
    return {
        "t": a["t"],
        "q": q,
        "v": a["v"],
        "tau": a["tau"],
        "y": y,
        "x": x,
        "state_layout": (("z", (m,) * n), ("theta_hat", tuple(p))),
        "graph_index": a["graph_index"],
        "graph_adjacency": a["graph_adjacency"],
        "outputs": {"s": a["s"], "s_energy": a["s_energy"]},
        "theta_true": [a[k] for k in true_keys],
        "gamma_inverse": [a[k] for k in gamma_keys],
    }


def _npy_array(raw: bytes) -> np.ndarray:
    """The array held in the bytes of one .npy file, never unpickling anything.

    Raises ValueError when the bytes are not exactly one .npy array of plain data.
    """
    fp = io.BytesIO(raw)
    version = np.lib.format.read_magic(fp)
    if version not in ((1, 0), (2, 0)):
        raise ValueError(f".npy format version {version} (this lagcons reads 1.0 and 2.0)")
    read_header = (
        np.lib.format.read_array_header_1_0
        if version == (1, 0)
        else np.lib.format.read_array_header_2_0
    )
    try:
        shape, fortran_order, dtype = read_header(fp)
    # numpy parses the header with ast.literal_eval (and, on a SyntaxError, tokenize):
    # what these raise on a corrupted header
    except (TypeError, SyntaxError, tokenize.TokenError, RecursionError, MemoryError) as exc:
        raise ValueError(f"corrupted .npy header ({type(exc).__name__}: {exc})") from exc
    if dtype.hasobject:
        raise ValueError("it holds Python objects (pickles), which are never read")
    if any(d < 0 for d in shape):
        raise ValueError(f"negative size in shape {shape}")
    body = memoryview(raw)[fp.tell() :]
    if len(body) != math.prod(shape) * dtype.itemsize:
        raise ValueError(f"{len(body)} bytes of data for an array {shape} of {dtype}")
    return np.ndarray(shape, dtype=dtype, buffer=body, order="F" if fortran_order else "C")


class TrajectoryFile:
    """Reads one trajectory file; each check is one line, a failed one a TrajectoryFileError."""

    VALID = "a .npz file written by Trajectory.save"

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, problem: str, value: Any = None, valid: Any = VALID) -> NoReturn:
        """Raise TrajectoryFileError naming the file and ``problem``."""
        problem = problem.replace("\n", " ")  # numpy's messages can span lines
        raise TrajectoryFileError(
            f"cannot read trajectory {str(self.path)!r}: {problem}", value=value, valid=valid
        )

    def check(self, ok: bool, problem: str, value: Any = None, valid: Any = VALID) -> None:
        """Fail with ``problem`` unless ``ok``."""
        if not ok:
            self.fail(problem, value, valid)

    def nowhere(self, bad: np.ndarray, problem: str, values: np.ndarray | None = None) -> None:
        """Fail with ``problem`` at the first True entry of ``bad``, if there is one."""
        if bad.any():
            k = tuple(int(i) for i in np.unravel_index(int(np.argmax(bad)), bad.shape))
            at = k[0] if len(k) == 1 else k
            shown = "" if values is None else f" (value {values[k]})"
            self.fail(f"{problem} at index {at}{shown}", at)

    def dtype(self, key: str, array: np.ndarray, kind: type[Any]) -> None:
        """Fail unless ``array``'s dtype is of ``kind`` (np.floating or np.integer)."""
        want = "a real floating" if kind is np.floating else "an integer"
        ok = np.issubdtype(array.dtype, kind)
        self.check(ok, f"{key} has dtype {array.dtype}, expected {want} dtype", str(array.dtype))

    def members(self) -> dict[str, bytes]:
        """The bytes of each trajectory array in the .npz by name, read whole (CRC-checked)."""
        try:
            mode = self.path.stat().st_mode
        except FileNotFoundError:
            raise TrajectoryFileError(
                f"no trajectory file at {str(self.path)!r}",
                value=str(self.path),
                valid="an existing .npz",
            ) from None
        except (OSError, ValueError) as exc:  # ValueError: an embedded NUL
            self.fail(f"cannot access it: {exc}", str(self.path))
        self.check(not stat.S_ISDIR(mode), "it is a directory", str(self.path))
        self.check(stat.S_ISREG(mode), "it is not a regular file", str(self.path))
        names: list[str] = []
        out: dict[str, bytes] = {}
        try:
            with self.path.open("rb") as f, zipfile.ZipFile(f) as zf:
                for info in zf.infolist():
                    name = info.filename.removesuffix(".npy")
                    if _MEMBER.fullmatch(name):
                        names.append(name)
                        out[name] = zf.read(info)
        except PermissionError as exc:
            self.fail(f"permission denied ({exc.strerror})", str(self.path))
        except OSError as exc:
            self.fail(f"cannot read it: {exc}", str(self.path))
        # what zipfile raises on a truncated or corrupted file: a bad header or CRC
        # (BadZipFile), a corrupted deflate stream (zlib.error, EOFError), a flipped
        # compression method (NotImplementedError) or encryption flag (RuntimeError),
        # offsets out of range (ValueError, OverflowError), an undecodable name
        # (UnicodeDecodeError, a ValueError)
        except (
            zipfile.BadZipFile,
            zlib.error,
            EOFError,
            RuntimeError,
            ValueError,
            OverflowError,
            struct.error,
        ) as exc:
            self.fail(
                f"not a valid .npz: truncated or corrupted ({str(exc) or type(exc).__name__})"
            )
        self.check(len(set(names)) == len(names), "an array appears twice in the .npz", names)
        return out

    def array(self, members: dict[str, bytes], key: str) -> np.ndarray:
        """Member ``key`` parsed as an array."""
        self.check(key in members, f"array {key!r} is missing", key, sorted(members))
        try:
            return _npy_array(members[key])
        except ValueError as exc:
            self.fail(f"array {key!r} is not a valid .npy: {exc}", key)

    def meta(self, members: dict[str, bytes]) -> dict[str, Any]:
        """The file's metadata (meta_json), checked."""
        raw = self.array(members, "meta_json")
        self.check(raw.dtype == np.uint8 and raw.ndim == 1, "meta_json is not bytes", "meta_json")
        try:
            meta = json.loads(raw.tobytes().decode("utf-8"))
        # UnicodeDecodeError, JSONDecodeError and an int of > 4300 digits are ValueErrors
        except (ValueError, RecursionError) as exc:
            self.fail(f"meta_json is not UTF-8 JSON ({exc})", "meta_json")
        self.check(isinstance(meta, dict), "meta_json is not a JSON object", type(meta).__name__)
        fmt = meta.get("format")
        self.check(fmt == FORMAT, f"not a lagcons trajectory (format {fmt!r})", fmt, FORMAT)
        for key in _META_KEYS:
            self.check(key in meta, f"meta_json has no {key!r}", key, list(_META_KEYS))
        v, readable = meta["version"], f"this lagcons reads versions {list(_READABLE_VERSIONS)}"
        self.check(type(v) is int, f"format version {v!r} is not an integer; {readable}", v)
        self.check(v <= FORMAT_VERSION, f"format version {v} is newer: {readable}", v, readable)
        self.check(v in _READABLE_VERSIONS, f"format version {v} does not exist; {readable}", v)
        names = meta["robot_names"]
        ok = isinstance(names, list) and all(isinstance(x, str) for x in names)
        self.check(ok, "robot_names is not a list of strings", names, "a list of strings")
        self.check(isinstance(meta["settings"], dict), "settings is not a JSON object")
        if v >= 2:
            for key in _META_KEYS_V2:
                self.check(key in meta, f"meta_json has no {key!r}", key, list(_META_KEYS_V2))
            layout = meta["state_layout"]
            ok = isinstance(layout, list) and all(
                isinstance(part, list)
                and len(part) == 2
                and isinstance(part[0], str)
                and isinstance(part[1], list)
                and len(part[1]) == len(names)
                and all(type(r) is int and r >= 0 for r in part[1])
                for part in layout
            )
            self.check(ok, "state_layout is not [[name, [size per robot]], ...]", layout)
            outs = meta["outputs"]
            ok = isinstance(outs, list) and all(
                isinstance(o, str) and re.fullmatch(r"\w+", o) for o in outs
            )
            self.check(ok, "outputs is not a list of names", outs)
            self.check(isinstance(meta["adaptive"], bool), "adaptive is not true or false")
        return meta
