"""Arithmetic whose every rounding is fixed by IEEE 754, so it gives the same bits on any CPU.

numpy's ``matmul`` goes to a BLAS whose kernels sum in a CPU-dependent order, and numpy's
``tanh`` has SIMD variants per CPU feature level that differ in the last bit (so does the C
library's, between CPUs with and without FMA). The controller uses these instead: sums in a fixed
order of plain additions, and a tanh from a table and exactly rounded ``+ - * /``, within 2 units
in the last place of the true value.
"""

from __future__ import annotations

from decimal import Decimal, localcontext
from functools import cache

import numpy as np

_PER_UNIT = 256  # table spacing 1/256, so the remainder b = x - a has |b| <= 1/512
_LIMIT = 20  # tanh(x) rounds to +-1 for |x| > 19.1
_EDGE = np.float64(_LIMIT * _PER_UNIT)
_SCALE = np.float64(_PER_UNIT)
_ONE = np.float64(1.0)
# tanh(b) = b - b^3/3 + 2b^5/15 - ..., in u = 256 b (|u| <= 1/2); the next term is below 1e-17 of b.
_K1, _K3, _K5 = (np.float64(c / _PER_UNIT**p) for c, p in ((1.0, 1), (-1.0 / 3.0, 3), (2.0 / 15.0, 5)))


@cache
def _table() -> np.ndarray:
    """tanh(k/256) at index k for k = -5120..5120 (negative k from the end, as ``take`` counts them).

    Each entry is correctly rounded from 50-digit decimal arithmetic (exp(2k/256) as powers of exp(1/128)).
    """
    half = _LIMIT * _PER_UNIT
    values = np.empty(2 * half + 1)
    with localcontext() as ctx:
        ctx.prec = 50
        step, e = (Decimal(2) / _PER_UNIT).exp(), Decimal(1)
        for k in range(half + 1):
            values[k] = float((e - 1) / (e + 1))
            values[-k] = -values[k]
            e *= step
    return values


def tanh(x: np.ndarray) -> np.ndarray:
    """tanh of ``x`` as a new array: tanh(a + b) = (tanh a + tanh b) / (1 + tanh a tanh b).

    a is the nearest multiple of 1/256 (tanh a from the table), tanh b comes from its series.
    NaN stays NaN, +-inf gives +-1.
    """
    scaled = np.multiply(x, _SCALE)
    np.maximum(scaled, -_EDGE, out=scaled)
    np.minimum(scaled, _EDGE, out=scaled)
    nearest = np.rint(scaled)
    u = np.subtract(scaled, nearest, out=scaled)  # NaN for NaN, so the table entry it reads is harmless
    ta = _table().take(np.fmax(nearest, -_EDGE, out=nearest).astype(np.intp))
    u2 = u * u
    tb = u2 * _K5
    tb += _K3
    tb *= u2
    tb += _K1
    tb *= u
    den = ta * tb
    den += _ONE
    tb += ta
    tb /= den
    return np.copysign(tb, x, out=tb)  # tanh is odd: this keeps the sign of a zero


def sum_leading(terms: np.ndarray) -> np.ndarray:
    """Sum ``terms`` over its first axis in a fixed order, as a new array.

    numpy adds whole slices elementwise, first to last (plain IEEE additions, the same on every
    CPU) while each slice holds more than one element; a run of single values it would sum
    pairwise instead, so those are halved here in an order of this code's own, and a row's sum
    never depends on how many rows stand beside it.
    """
    if terms[0].size > 1 and terms.shape[-1] > 1:
        return np.add.reduce(terms, axis=0)
    terms = terms.copy()
    m = len(terms)
    while m > 1:
        half = m // 2
        np.add(terms[:half], terms[m - half : m], out=terms[:half])
        m -= half
    return terms[0]


def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` as a new array, its sums taken over the inner axis first to last in plain
    elementwise IEEE operations (no BLAS), so the same bits on every CPU."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    out = np.zeros((a.shape[0], b.shape[1]))
    for k in range(a.shape[1]):
        out += a[:, k : k + 1] * b[k]
    return out


def inverse(a: np.ndarray, tolerance: float = 1e-12) -> np.ndarray:
    """The inverse of the symmetric matrix ``a`` by Gauss-Jordan elimination with partial pivoting,
    in elementwise IEEE operations (the same bits on every CPU). A column whose pivot falls below
    ``tolerance`` times the largest diagonal entry depends on earlier ones: its row and column of
    the result are 0 and the rest is the inverse of what remains (so coefficients solved with it are
    0, as a minimum-norm solution sets them)."""
    a = np.asarray(a, dtype=np.float64)
    m = len(a)
    work = np.concatenate([a, np.eye(m)], axis=1)
    scale = float(np.max(np.abs(np.diag(a)))) if m else 1.0
    kept: list[int] = []
    for col in range(m):
        top = len(kept)
        r = top + int(np.argmax(np.abs(work[top:, col])))
        if abs(work[r, col]) <= tolerance * (scale or 1.0):
            continue
        work[[top, r]] = work[[r, top]]
        factors = work[:, col] / work[top, col]
        factors[top] = 0.0
        work -= factors[:, None] * work[top]
        work[top] /= work[top, col]
        kept.append(col)
        if len(kept) == m:
            return work[:, m:]
    out = np.zeros((m, m))
    if kept:
        out[np.ix_(kept, kept)] = inverse(a[np.ix_(kept, kept)], tolerance)
    return out
