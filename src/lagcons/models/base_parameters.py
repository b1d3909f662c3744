"""Base (minimal, identifiable) inertial parameters, found numerically.

Given a regressor Y_full (m, p_full) in a full parameterisation, many of its
columns are zero or linear combinations of others. Stacking Y_full over random
states into W (N m, p_full) and taking a QR decomposition with column
pivoting, W P = Q R, the first r pivoted columns (r = numerical rank) are
independent and every other column is a combination of them. Keeping those r
columns (in their original order) gives

    Y_base = Y_full[:, columns]                 (m, r), a column selection,
    theta_base = B @ theta_full                 B (r, p_full),
    Y_full = Y_base @ B                          (so Y_base theta_base = Y_full theta_full).

B has an identity block on the kept columns; a dependent column j adds
B[:, j] times its parameter to the base parameters it depends on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .._validation import positive_number, real_array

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
        ``Y_full = Y_base @ B``. Read-only.
    names:
        The r base parameters' names, each a readable combination of full names.
    """

    columns: np.ndarray
    full_to_base: np.ndarray
    names: tuple[str, ...]


def _combination_name(row: np.ndarray, names: tuple[str, ...], lead: int) -> str:
    terms = [names[lead]]
    for j in np.flatnonzero(row):
        if j == lead:
            continue
        coefficient = row[j]
        sign = "-" if coefficient < 0 else "+"
        magnitude = abs(coefficient)
        factor = "" if abs(magnitude - 1.0) < 1e-12 else f"{magnitude:.6g}*"
        terms.append(f"{sign} {factor}{names[j]}")
    return " ".join(terms)


def find_base_parameters(
    samples: np.ndarray, names: tuple[str, ...], *, rtol: float = 1e-9
) -> BaseParameters:
    """Find a base parameterisation from a stack of full regressors.

    Parameters
    ----------
    samples:
        W, shape (N, p_full): full regressors at random states, stacked by rows
        (N well above p_full).
    names:
        The p_full full parameter names.
    rtol:
        A pivot |R_kk| counts as nonzero when above ``rtol * |R_00|``.
    """
    rtol = positive_number(rtol, "rtol")
    samples = real_array(
        samples, "samples", shape=(None, len(names)), hint=": one column per full parameter name"
    )
    p_full = samples.shape[1]
    _, r_factor, perm = scipy.linalg.qr(samples, mode="economic", pivoting=True)
    diagonal = np.abs(np.diag(r_factor))
    if diagonal.size == 0 or diagonal[0] == 0.0:
        rank = 0
    else:
        rank = int(np.count_nonzero(diagonal > rtol * diagonal[0]))
    columns = np.sort(perm[:rank])
    # B solves W[:, columns] B = W exactly where the dependencies are exact.
    full_to_base = np.zeros((rank, p_full))
    if rank:
        full_to_base = np.linalg.lstsq(samples[:, columns], samples, rcond=None)[0]
        full_to_base[np.abs(full_to_base) < 1e-10] = 0.0
        near_one = np.abs(full_to_base - 1.0) < 1e-12
        full_to_base[near_one] = 1.0
        full_to_base[:, columns] = np.eye(rank)
    full_to_base.setflags(write=False)
    columns.setflags(write=False)
    base_names = tuple(
        _combination_name(full_to_base[k], names, int(c)) for k, c in enumerate(columns)
    )
    return BaseParameters(columns=columns, full_to_base=full_to_base, names=base_names)
