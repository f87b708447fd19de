"""Exact discretisation of linear time-invariant models: the package's only one.

Every sampled model (the simulator's plant, the small-signal loop, the virtual lab's
table and anti-alias filters, the Kanai-Tajimi generator, reconstruction's Kalman
models) is discretised here, by the matrix exponential of an augmented matrix:

- :func:`discretise`: ``x' = A x + B_zoh u + B_foh w`` over one step ``T`` with ``u``
  held constant over the step (zero-order hold: a command) and ``w`` linear between
  its samples (first-order hold: a ground motion or a measured acceleration)::

      x[k+1] = Phi x[k] + G_zoh u[k] + G_start w[k] + G_end w[k+1]

  from one ``expm`` of ``[[A, B_zoh, B_foh, 0], [0, 0, 0, 0], [0, 0, 0, I/T], [0,
  0, 0, 0]] T`` (scipy's ``cont2discrete`` methods ``zoh`` and ``foh`` give the same
  matrices);
- :func:`delayed_zoh`: a zero-order-held input that acts a fraction of a step late
  (the modified z-transform: two input matrices, the previous and the current input);
- :func:`van_loan`: the covariance of continuous white noise integrated over one step,
  ``Q = int_0^T e^{A s} W e^{A^T s} ds``, by Van Loan's method.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

__all__ = ["HeldDiscretisation", "delayed_zoh", "discretise", "van_loan"]


@dataclass(frozen=True)
class HeldDiscretisation:
    """One step of ``x' = A x + B_zoh u + B_foh w``, exact for the holds:
    ``x[k+1] = transition x[k] + zoh_gain u[k] + foh_gain_start w[k] + foh_gain_end
    w[k+1]``.

    ``zoh_gain`` ``(n, m_zoh)`` is ``int_0^T e^{A s} ds B_zoh``; ``foh_gain_start`` and
    ``foh_gain_end`` ``(n, m_foh)`` weigh the first-order-hold input at the start and
    the end of the step (their sum is that input's zero-order-hold gain).
    """

    transition: np.ndarray
    zoh_gain: np.ndarray
    foh_gain_start: np.ndarray
    foh_gain_end: np.ndarray


def _columns(B: np.ndarray | None, n: int, what: str) -> np.ndarray:
    """``B`` as ``(n, m)`` columns (a vector is one input; ``None`` none)."""
    if B is None:
        return np.zeros((n, 0))
    B = np.asarray(B, dtype=float)
    if B.shape[:1] != (n,) or B.ndim > 2:
        raise ValueError(f"discretise: {what} must have shape ({n},) or ({n}, m), got {B.shape}")
    return B.reshape(n, -1)


def discretise(
    A: np.ndarray,
    dt_s: float,
    zoh: np.ndarray | None = None,
    foh: np.ndarray | None = None,
) -> HeldDiscretisation:
    """Exact discretisation at step ``dt_s`` (s, > 0) of ``x' = A x + zoh u + foh w``.

    ``zoh`` and ``foh`` are the input matrices ``(n, m)`` (or a vector ``(n,)``: one input)
    of the inputs held constant over a step and of those linear between samples; ``None``:
    no such input. The :class:`HeldDiscretisation` holds views into one matrix exponential
    (the start gains are a new array); a gain is a vector where its input matrix was one.
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"discretise: A must be square, got {A.shape}")
    if not dt_s > 0:
        raise ValueError(f"discretise: dt_s must be > 0, got {dt_s}")
    n = A.shape[0]
    Bz, Bf = _columns(zoh, n, "zoh"), _columns(foh, n, "foh")
    mz, mf = Bz.shape[1], Bf.shape[1]
    aug = np.zeros((n + mz + 2 * mf, n + mz + 2 * mf))
    aug[:n, :n] = A * dt_s
    aug[:n, n : n + mz] = Bz * dt_s
    aug[:n, n + mz : n + mz + mf] = Bf * dt_s
    aug[n + mz : n + mz + mf, n + mz + mf :] = np.eye(mf)  # the ramp w[k+1] - w[k]
    E = scipy.linalg.expm(aug)

    def block(start: int, m: int, vector: bool) -> np.ndarray:
        return E[:n, start] if vector else E[:n, start : start + m]

    one_foh = foh is not None and np.ndim(foh) == 1
    held = block(n + mz, mf, one_foh)  # int_0^T e^{A s} ds B_foh
    ramp = block(n + mz + mf, mf, one_foh)  # its part that the end sample carries
    return HeldDiscretisation(
        transition=E[:n, :n],
        zoh_gain=block(n, mz, zoh is not None and np.ndim(zoh) == 1),
        foh_gain_start=held - ramp,
        foh_gain_end=ramp,
    )


def delayed_zoh(
    A: np.ndarray, b: np.ndarray, dt_s: float, delay_fraction: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A zero-order-held input ``b c`` that takes effect ``delay_fraction * dt_s`` into
    each step (the modified z-transform, ``0 <= f < 1``): ``x[k+1] = Phi x[k] +
    g_previous c[k-1] + g_current c[k]``.

    Returns ``Phi = e^{A T}``, ``g_previous = e^{A (1-f) T} int_0^{f T} e^{A s} ds b`` (the
    previous input, still acting over the first ``f T``) and ``g_current =
    int_0^{(1-f) T} e^{A s} ds b``.
    """
    if not 0.0 <= delay_fraction < 1.0:
        raise ValueError(f"delayed_zoh: delay_fraction must be in [0, 1), got {delay_fraction}")
    Phi = discretise(A, dt_s, zoh=b).transition
    late = discretise(A, (1.0 - delay_fraction) * dt_s, zoh=b)
    if delay_fraction == 0.0:  # no previous input: e^{0} = I, its integral 0
        early = np.zeros_like(late.zoh_gain)
    else:
        early = discretise(A, delay_fraction * dt_s, zoh=b).zoh_gain
    return Phi, late.transition @ early, late.zoh_gain


def van_loan(A: np.ndarray, W: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition and noise covariance of ``x' = A x + noise`` over one step ``dt_s``.

    The noise is white with intensity ``W`` (its covariance ``W delta(t - s)``; for
    ``x' = A x + G w`` with unit white ``w``, ``W = G G^T``). Van Loan's method: the
    exponential of ``[[-A, W], [0, A^T]] dt_s`` holds ``e^{A^T T}`` and ``e^{-A T}
    Q``.

    Returns
    -------
    Phi, Q
        ``e^{A T}`` and ``int_0^T e^{A s} W e^{A^T s} ds`` (symmetrised).
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    vl = np.zeros((2 * n, 2 * n))
    vl[:n, :n] = -A * dt_s
    vl[:n, n:] = np.asarray(W, dtype=float) * dt_s
    vl[n:, n:] = A.T * dt_s
    E = scipy.linalg.expm(vl)
    Phi = E[n:, n:].T
    Q = Phi @ E[:n, n:]
    return Phi, 0.5 * (Q + Q.T)
