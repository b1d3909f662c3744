"""Base (minimal, identifiable) inertial parameters, chosen structurally.

Given a regressor Y_full (m, p_full) in a full parameterisation, many of its
columns are zero or linear combinations of others. Stacking Y_full over random
states into W (N m, p_full), the base columns are chosen by one fixed rule:

    walk the full parameters in their order (link by link from the base, then
    the joint terms); keep a column when it is not a combination of the columns
    kept before it (its residual after projection on them is above ``rtol``
    times its norm); skip zero columns and the parameters declared
    structurally zero.

The rule depends on which columns are zero or dependent, not on their sizes,
so robots with the same kinematic structure (joint types, axes, which offsets
are zero) get the same base columns and the same names whatever their link
lengths and inertial values (a pivoted QR would pivot on the columns' norms,
which depend on the lengths: "the same" arms would keep different columns).
Walking from the base regroups each dependent parameter into earlier ones,
e.g. a planar 2R arm's ``link2.m`` into ``link1.Izz`` (with coefficient
l1^2), the classical regrouping. Keeping those r columns gives

    Y_base = Y_full[:, columns]                 (m, r), a column selection,
    theta_base = B @ theta_full                 B (r, p_full),
    Y_full = Y_base @ B                          (so Y_base theta_base = Y_full theta_full).

B has an identity block on the kept columns; a dependent column j adds
B[:, j] times its parameter to the base parameters it depends on. A column
declared structurally zero gets B[:, j] = 0: its parameter is 0 by
construction (e.g. a centre of mass on the link's axis), so it is dropped.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from .._validation import blame, positive_number, real_array
from ..errors import InvalidArgumentError

__all__ = ["BaseParameters", "find_base_parameters"]


@dataclass(frozen=True)
class BaseParameters:
    """The map from a full to a base parameterisation.

    Attributes
    ----------
    columns:
        Indices (r,) of the full regressor's columns kept, increasing.
    full_to_base:
        B, shape (r, p_full): ``theta_base = B @ theta_full`` and
        ``Y_full = Y_base @ B`` (columns declared structurally zero aside). Read-only.
    names:
        The r base parameters' names: the kept full parameter, then in brackets
        the full parameters regrouped into it, e.g. ``"link1.Izz (+ link2.m)"``.
        The coefficients (which depend on lengths, e.g. l1^2) are in
        ``full_to_base``, so same-structure robots share the names.
    """

    columns: np.ndarray
    full_to_base: np.ndarray
    names: tuple[str, ...]


def _combination_name(row: np.ndarray, names: tuple[str, ...], lead: int) -> str:
    others = [names[j] for j in np.flatnonzero(row) if j != lead]
    return names[lead] if not others else f"{names[lead]} (+ {', '.join(others)})"


def _independent_columns(samples: np.ndarray, skip: np.ndarray, rtol: float) -> np.ndarray:
    """Indices of the columns kept by the in-order rule (see the module docstring)."""
    norms = np.linalg.norm(samples, axis=0)
    scale = float(norms.max()) if norms.size else 0.0
    basis: list[np.ndarray] = []
    kept: list[int] = []
    for j in range(samples.shape[1]):
        if skip[j] or norms[j] <= 1e-10 * scale or norms[j] == 0.0:
            continue
        residual = samples[:, j] / norms[j]
        for _ in range(2):  # Gram-Schmidt twice: orthogonal to rounding
            for b in basis:
                residual = residual - (b @ residual) * b
        size = float(np.linalg.norm(residual))
        if size > rtol:
            basis.append(residual / size)
            kept.append(j)
    return np.array(kept, dtype=np.intp)


def _check_names(structural_zeros: Collection[str], names: tuple[str, ...]) -> None:
    """Refuse a structural zero that is not one of ``names`` (or a bare string)."""
    if isinstance(structural_zeros, str):
        unknown: list[object] = [structural_zeros]
    else:
        unknown = [z for z in structural_zeros if z not in names]
    if unknown:
        with blame("structural_zeros"):
            raise InvalidArgumentError(
                f"structural_zeros={structural_zeros!r}: {unknown} not full parameter names "
                "(give a list of names)",
                value=structural_zeros,
                valid=f"a list of names from {list(names)}",
            )


def find_base_parameters(
    samples: np.ndarray,
    names: tuple[str, ...],
    *,
    rtol: float = 1e-8,
    structural_zeros: Collection[str] = (),
) -> BaseParameters:
    """Find a base parameterisation from a stack of full regressors (the in-order rule).

    Parameters
    ----------
    samples:
        W, shape (N, p_full): full regressors at random states, stacked by rows
        (N well above p_full).
    names:
        The p_full full parameter names.
    rtol:
        A column counts as independent of the kept ones when its residual is
        above ``rtol`` times its norm.
    structural_zeros:
        Names (from ``names``) of parameters that are zero by construction:
        never kept, and dropped from the base parameters.
    """
    rtol = positive_number(rtol, "rtol")
    samples = real_array(
        samples, "samples", shape=(None, len(names)), hint=": one column per full parameter name"
    )
    _check_names(structural_zeros, names)
    p_full = samples.shape[1]
    skip = np.array([n in structural_zeros for n in names], dtype=bool)
    columns = _independent_columns(samples, skip, rtol)
    rank = columns.size
    full_to_base = np.zeros((rank, p_full))
    if rank:
        # B solves W[:, columns] B = W exactly where the dependencies are exact.
        full_to_base = np.linalg.lstsq(samples[:, columns], samples, rcond=None)[0]
        full_to_base[np.abs(full_to_base) < 1e-10] = 0.0
        near_one = np.abs(full_to_base - 1.0) < 1e-12
        full_to_base[near_one] = 1.0
        full_to_base[:, columns] = np.eye(rank)
        full_to_base[:, skip] = 0.0
    full_to_base.setflags(write=False)
    columns.setflags(write=False)
    base_names = tuple(
        _combination_name(full_to_base[k], names, int(c)) for k, c in enumerate(columns)
    )
    return BaseParameters(columns=columns, full_to_base=full_to_base, names=base_names)
