"""A robot's identifiable parameters in a basis of the user's choice, and what it changes.

lagcons simulates every robot in its structural base parameters
(:mod:`lagcons.models.base_parameters`): ``theta_base = B theta_full``, with a
regressor that is a column selection of Pinocchio's. Any other basis of the same
identifiable set, ``theta_user = T theta_full``, is an invertible map of it:
``theta_user = A theta_base`` with ``T = A B`` (on the parameters not declared
structurally zero), and ``Y_user = Y_base A^-1``.

A basis changes nothing in the plant and nothing in Y theta, but it changes an
adaptive law whose gain is written in it: ``theta_user' = -Gamma Y_user^T s`` is,
in base coordinates, ``theta_base' = -(A^-1 Gamma A^-T) Y_base^T s``. So
Gamma = 6 I in the textbook Slotine-Li basis [a1, a2, a3] and Gamma = 6 I in
lagcons's structural basis are different laws unless A is orthogonal (it is
not: the consensus value and the torques differ). :meth:`ParameterBasis.gain_in_base`
gives the base-coordinate gain that runs a law written in the basis exactly
(also the V_i of the proof is the same number in both coordinates).

* :class:`ParameterBasis`: a named linear map T from the full parameters,
  validated against a robot (:meth:`~ParameterBasis.bind`): it must span the
  identifiable set, or the error names the row that does not and why;
* :func:`slotine_li_basis`: the textbook basis of the paper's horizontal arms,
  a1 = I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2), a2 = I2 + m2 lc2^2, a3 = m2 l1 lc2
  (Slotine and Li, Applied Nonlinear Control, Sec. 9.1, delta_e = 0);
* :func:`gains_in_base`: a fleet's Gamma written in each robot's basis, as the
  per-robot matrices the controllers take.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import blame
from ..errors import InvalidArgumentError

if TYPE_CHECKING:  # pragma: no cover
    from .robot import Robot

__all__ = [
    "ParameterBasis",
    "BoundBasis",
    "slotine_li_basis",
    "gains_in_base",
    "BASES",
    "basis_by_name",
]

#: relative residual above which a basis row is not in the identifiable set
_SPAN_RTOL = 1e-8


@dataclass(frozen=True)
class BoundBasis:
    """A :class:`ParameterBasis` checked against one robot.

    ``base_to_basis`` A (r, r): theta_basis = A theta_base; ``basis_to_base`` its
    inverse; ``full_to_basis`` T (r, p_full). Read-only arrays.
    """

    basis: ParameterBasis
    base_to_basis: np.ndarray
    basis_to_base: np.ndarray
    full_to_basis: np.ndarray

    @property
    def name(self) -> str:
        """The basis's name."""
        return self.basis.name

    @property
    def names(self) -> tuple[str, ...]:
        """The basis parameters' names."""
        return self.basis.names

    def from_base(self, theta_base: Any) -> np.ndarray:
        """theta in the basis from theta in base coordinates: (r,) or (..., r)."""
        return np.asarray(theta_base, dtype=float) @ self.base_to_basis.T

    def to_base(self, theta: Any) -> np.ndarray:
        """theta in base coordinates from theta in the basis: (r,) or (..., r)."""
        return np.asarray(theta, dtype=float) @ self.basis_to_base.T

    def gain_in_base(self, gamma: Any) -> np.ndarray:
        """A^-1 Gamma A^-T (r, r): the base-coordinate gain of the law with Gamma in the basis.

        ``gamma``: a scalar (times I_r) or an (r, r) symmetric positive definite matrix.
        """
        g = np.asarray(gamma, dtype=float)
        r = self.base_to_basis.shape[0]
        if g.ndim == 0:
            g = float(g) * np.eye(r)
        if g.shape != (r, r):
            raise InvalidArgumentError(
                f"Gamma has shape {g.shape} for the {r} parameters of basis {self.name!r}",
                value=g.shape,
                valid=f"a scalar or an ({r}, {r}) matrix",
            )
        inv = self.basis_to_base
        out = inv @ g @ inv.T
        out = 0.5 * (out + out.T)
        out.setflags(write=False)
        return out


@dataclass(frozen=True)
class ParameterBasis:
    """A basis of a robot's identifiable parameters: named rows of the full parameters.

    ``name`` names the basis (``"slotine_li"``); ``rows`` maps each basis
    parameter's name to its combination of full parameters, ``{full parameter
    name: coefficient}`` (names as :attr:`lagcons.Robot.full_parameter_names`),
    e.g. ``{"a3": {"link2.mcx": 1.0}}``. Coefficients are plain numbers, so a basis
    whose coefficients depend on lengths (l1^2) is built per robot
    (:func:`slotine_li_basis`).
    """

    name: str
    rows: Mapping[str, Mapping[str, float]]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InvalidArgumentError(
                f"basis name {self.name!r} is not a non-empty string",
                value=self.name,
                valid="a name such as 'slotine_li'",
            )
        if not isinstance(self.rows, Mapping) or not self.rows:
            raise InvalidArgumentError(
                f"basis {self.name!r}: rows = {self.rows!r} is not a non-empty mapping",
                value=self.rows,
                valid="{parameter name: {full parameter name: coefficient}}",
            )
        for key, row in self.rows.items():
            ok = isinstance(row, Mapping) and all(
                isinstance(k, str)
                and isinstance(c, (int, float))
                and not isinstance(c, bool)
                and np.isfinite(c)
                for k, c in row.items()
            )
            if not (isinstance(key, str) and ok):
                raise InvalidArgumentError(
                    f"basis {self.name!r}: row {key!r} = {row!r} is not a mapping of full "
                    "parameter names to finite numbers",
                    value=row,
                    valid="{full parameter name: coefficient}",
                )

    @property
    def names(self) -> tuple[str, ...]:
        """The basis parameters' names, in order."""
        return tuple(self.rows)

    def matrix(self, full_names: Sequence[str]) -> np.ndarray:
        """T, shape (r, p_full): row k holds the coefficients of basis parameter k.

        Raises :class:`~lagcons.errors.InvalidArgumentError` naming a row that uses a
        name not among ``full_names``.
        """
        index = {n: k for k, n in enumerate(full_names)}
        out = np.zeros((len(self.rows), len(full_names)))
        for r, (key, row) in enumerate(self.rows.items()):
            for name, coefficient in row.items():
                if name not in index:
                    raise InvalidArgumentError(
                        f"basis {self.name!r}: row {key!r} uses {name!r}, not a full parameter "
                        "of the robot",
                        value=name,
                        valid=f"names from {list(full_names)}",
                    )
                out[r, index[name]] += float(coefficient)
        return out

    def bind(self, robot: Robot) -> BoundBasis:
        """Check that the basis spans ``robot``'s identifiable set; return the maps.

        The identifiable set is spanned by the rows of the robot's ``full_to_base``
        B (the structural zeros' columns aside). The basis must have as many rows as
        B and each row must be a combination of B's rows; together they must be
        independent. Otherwise :class:`~lagcons.errors.InvalidArgumentError` names
        the robot, the basis, the row at fault and what would be valid.
        """
        with blame("basis"):
            return self._bind(robot)

    def _bind(self, robot: Robot) -> BoundBasis:
        full_names = tuple(robot.full_parameter_names)
        B = np.asarray(robot.full_to_base, dtype=float)
        T = self.matrix(full_names)
        zeros = set(getattr(robot, "structural_zeros", ()))
        used = np.array([n not in zeros for n in full_names])
        base_names = list(robot.parameter_names)
        where = f"{robot.name}: basis {self.name!r}"
        if robot.parameterization != "base":
            raise InvalidArgumentError(
                f"{where}: the robot uses its full parameters, whose columns are not all "
                "identifiable",
                value=robot.parameterization,
                valid="parameterization='base'",
            )
        if T.shape[0] != B.shape[0]:
            raise InvalidArgumentError(
                f"{where} has {T.shape[0]} parameters ({', '.join(self.names)}) but the "
                f"identifiable set has {B.shape[0]} ({', '.join(base_names)})",
                value=list(self.names),
                valid=f"{B.shape[0]} combinations spanning {base_names}",
            )
        Bu, Tu = B[:, used], T[:, used]
        # T = A B on the admissible parameters: A by least squares, then every row's residual
        A = np.linalg.lstsq(Bu.T, Tu.T, rcond=None)[0].T
        residual = Tu - A @ Bu
        for k, key in enumerate(self.names):
            scale = max(float(np.linalg.norm(Tu[k])), 1e-300)
            if float(np.linalg.norm(residual[k])) > _SPAN_RTOL * max(scale, 1.0):
                worst = int(np.argmax(np.abs(residual[k])))
                raise InvalidArgumentError(
                    f"{where}: {key} is not a combination of the identifiable parameters "
                    f"({', '.join(base_names)}): its part along "
                    f"{str(np.asarray(full_names)[used][worst])!r} cannot be identified from the "
                    "dynamics",
                    value=dict(self.rows[key]),
                    valid=f"combinations of the rows of full_to_base ({', '.join(base_names)})",
                )
        sv = np.linalg.svd(A, compute_uv=False)
        if sv[-1] <= 1e-10 * max(sv[0], 1e-300):
            _, _, vt = np.linalg.svd(A)
            missing = base_names[int(np.argmax(np.abs(vt[-1])))]
            raise InvalidArgumentError(
                f"{where}: its {len(self.names)} parameters are not independent (they span "
                f"{int(np.sum(sv > 1e-10 * sv[0]))} of the {B.shape[0]} identifiable "
                f"directions; {missing!r} is not covered)",
                value=list(self.names),
                valid=f"{B.shape[0]} independent combinations spanning {base_names}",
            )
        A[np.abs(A) < 1e-13 * max(1.0, float(np.abs(A).max()))] = 0.0
        inv = np.linalg.inv(A)
        full_to_basis = A @ B
        for array in (A, inv, full_to_basis):
            array.setflags(write=False)
        return BoundBasis(self, A, inv, full_to_basis)


def slotine_li_basis(robot: Robot) -> ParameterBasis:
    """The textbook basis [a1, a2, a3] of a paper arm in the paper's (horizontal) form.

    With link 1 (mass m1, centre of mass lc1, inertia I1 about it), link 2 (m2,
    lc2, I2) and l1 the distance between the joints (read from the model)::

        a1 = I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2) = link1.Izz + link2.Izz + l1^2 link2.m
        a2 = I2 + m2 lc2^2                          = link2.Izz
        a3 = m2 l1 lc2                              = l1 link2.mcx

    (Pinocchio's Izz is about the joint axis). Refused for a robot that is not a
    planar two-link arm with joint axes along z and its centres of mass on the
    links' axes (the horizontal paper arms): the vertical ones have 6 parameters.
    """
    names = set(robot.full_parameter_names)
    needed = {"link1.Izz", "link2.Izz", "link2.m", "link2.mcx"}
    planar = robot.dof == 2 and needed <= names
    if planar:
        planar = all(robot.model.joints[j].shortname() == "JointModelRZ" for j in (1, 2))
    if not planar or "link2.mcy" not in robot.structural_zeros:
        raise InvalidArgumentError(
            f"{robot.name}: the Slotine-Li basis is that of a planar two-link arm turning about "
            "z with its centres of mass on the links' axes (the paper's horizontal arms: "
            "load_paper_fleet(plane='horizontal')); this robot has "
            f"{robot.n_parameters} base parameters ({', '.join(robot.parameter_names)})",
            value=robot.name,
            valid="a paper arm with plane='horizontal'",
        )
    l1 = float(np.linalg.norm(robot.model.jointPlacements[2].translation))
    return ParameterBasis(
        "slotine_li",
        {
            "a1 = I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2)": {
                "link1.Izz": 1.0,
                "link2.Izz": 1.0,
                "link2.m": l1**2,
            },
            "a2 = I2 + m2 lc2^2": {"link2.Izz": 1.0},
            "a3 = m2 l1 lc2": {"link2.mcx": l1},
        },
    )


#: named bases a scenario can ask for (``[[robots]] basis = ...``): name -> maker(robot),
#: None for the structural base parameters themselves
BASES: dict[str, Any] = {"structural": None, "slotine_li": slotine_li_basis}


def basis_by_name(name: str, robot: Robot) -> ParameterBasis | None:
    """The basis ``name`` (a key of :data:`BASES`) for ``robot``; None for ``"structural"``."""
    if name not in BASES:
        raise InvalidArgumentError(
            f"basis = {name!r} is not a known basis", value=name, valid=list(BASES)
        )
    maker = BASES[name]
    return None if maker is None else maker(robot)


def gains_in_base(robots: Sequence[Robot], gamma: Any) -> Any:
    """Gamma written in each robot's basis, as what the adaptive controllers take.

    ``gamma``: a scalar, an (r, r) matrix, or one of those per robot, in the
    robots' bases (:attr:`lagcons.Robot.basis`). Returns ``gamma`` unchanged when no
    robot has a basis, else one (p_i, p_i) matrix per robot: A_i^-1 Gamma_i A_i^-T
    (and Gamma_i itself for a robot in its structural basis).
    """
    if all(getattr(r, "basis", None) is None for r in robots):
        return gamma
    with blame("Gamma"):
        return _gains_in_base(robots, gamma)


def _gains_in_base(robots: Sequence[Robot], gamma: Any) -> list[np.ndarray]:
    per = list(gamma) if isinstance(gamma, (list, tuple)) else [gamma] * len(robots)
    if len(per) != len(robots):
        raise InvalidArgumentError(
            f"Gamma lists {len(per)} gains for {len(robots)} robots",
            value=len(per),
            valid=f"{len(robots)} gains (one per robot)",
        )
    out = []
    for robot, g in zip(robots, per):
        if robot.basis is None:
            g = np.asarray(g, dtype=float)
            out.append(float(g) * np.eye(robot.n_parameters) if g.ndim == 0 else g)
        else:
            out.append(robot.basis.gain_in_base(g))
    return out
