"""Models drawn from the identified parameters' covariance, to carry the identified
model's uncertainty into what is simulated with it.

The identified model's :class:`~pipeline.data.ParameterCovariance` holds the fits'
parameters and their joint stated covariance (each fit's Jacobian correlations, its
standard deviations the stated ones, :func:`~pipeline.identify.spectra.stated_covariance`;
one block a fit, :func:`joint_covariance`). :func:`draw_models` draws correlated
parameter sets from it (a seeded multivariate normal) and builds each one's
:class:`~pipeline.data.IdentifiedModel` as identification assembles the central one
(:func:`model_with_parameters`): the structure as tested from its stiffness and
damping parameters, the frame as it less the locked brace at the control floor, the
tendons' ``k_h``, the locked brace and the actuator path.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from pipeline.data import IdentifiedModel, ParameterCovariance
from pipeline.identify.model_choice import frame_stiffness
from pipeline.physics.structure import (
    StructuralModel,
    modal_damping_matrix,
    shear_stiffness_matrix,
)

__all__ = [
    "MAX_DRAW_ATTEMPTS",
    "draw_models",
    "draw_parameters",
    "joint_covariance",
    "model_with_parameters",
    "scalar_covariance",
]

#: A draw with a stiffness, damping ratio or actuator bandwidth that is not positive,
#: or a stiffness that is not positive definite, is drawn again, up to this many times
#: the number asked for in all (a parameter whose stated error is a sizeable fraction of
#: its value, such as the damping of an unresolved mode).
MAX_DRAW_ATTEMPTS = 4

_INDEX = re.compile(r"^(?P<name>[^\[]+)\[(?P<index>[0-9,]+)\]$")


def joint_covariance(blocks: Sequence[ParameterCovariance | None]) -> ParameterCovariance | None:
    """The parameters of several fits and their block-diagonal covariance (the fits are
    independent: each from its own run or signals); ``None`` blocks are left out, and
    ``None`` when none is left."""
    got = [b for b in blocks if b is not None]
    if not got:
        return None
    n = sum(len(b.names) for b in got)
    cov = np.zeros((n, n))
    a = 0
    for b in got:
        k = len(b.names)
        cov[a : a + k, a : a + k] = np.asarray(b.covariance, float)
        a += k
    return ParameterCovariance(
        names=tuple(x for b in got for x in b.names),
        values=np.concatenate([np.asarray(b.values, float) for b in got]),
        covariance=cov,
    )


def scalar_covariance(name: str, value: float, stderr: float | None) -> ParameterCovariance | None:
    """One parameter with its standard error as a covariance block (``None`` without a
    finite error)."""
    if stderr is None or not np.isfinite(stderr):
        return None
    return ParameterCovariance((name,), np.array([float(value)]), np.array([[float(stderr) ** 2]]))


def _indexed(
    cov: ParameterCovariance, values: np.ndarray, name: str
) -> dict[tuple[int, ...], float]:
    """The entries of ``values`` called ``name[i]`` or ``name[i,j]``, by index."""
    out: dict[tuple[int, ...], float] = {}
    for key, v in zip(cov.names, values, strict=True):
        m = _INDEX.match(key)
        if m and m["name"] == name:
            out[tuple(int(x) for x in m["index"].split(","))] = float(v)
    return out


def model_with_parameters(model: IdentifiedModel, values: np.ndarray) -> IdentifiedModel:
    """``model`` with its covariance's parameters set to ``values`` (in the order of
    ``model.covariance.names``): the structure as tested rebuilt from its stiffness and
    damping parameters (classical damping of the drawn ratios, plus the dashpot of the
    general model), the frame as it less the locked brace at the control floor, modal
    properties recomputed, ``k_h``, the locked brace and the actuator fields set. The
    result has no covariance, flags or steps of its own (it is a draw)."""
    cov = model.covariance
    if cov is None:
        raise ValueError("model_with_parameters: the model has no parameter covariance")
    p = dict(zip(cov.names, np.asarray(values, float), strict=True))
    m = np.asarray(model.masses_kg, float)
    M = np.diag(m)
    n, c = m.size, model.control_floor - 1
    k_h = p.get("tendon_horizontal_stiffness_N_per_m", model.tendon_horizontal_stiffness_N_per_m)
    brace = model.locked_brace_stiffness_N_per_m
    brace = p.get("locked_brace_stiffness_N_per_m", brace) if brace is not None else None
    locked = k_h if brace is None else brace
    central_locked = model.locked_brace_N_per_m
    stories = _indexed(cov, values, "tested_story_stiffness_N_per_m")
    upper = _indexed(cov, values, "tested_stiffness_K_N_per_m")
    if upper:
        K_t = np.zeros((n, n))
        for (i, j), v in upper.items():
            K_t[i, j] = K_t[j, i] = v
        frame_K, story = frame_stiffness(m, locked, c + 1, tested_K=K_t)
    elif stories:
        k_fit = np.array([stories[(i,)] for i in range(n)])
        frame_K, story = frame_stiffness(m, locked, c + 1, tested_story_N_per_m=k_fit)
        K_t = shear_stiffness_matrix(story)
        K_t[c, c] += locked
    else:
        frame_K, story = None, np.asarray(model.story_stiffness_N_per_m, float)
        K_t = shear_stiffness_matrix(story)
        K_t[c, c] += central_locked
    zeta = _indexed(cov, values, "damping_ratios")
    if zeta:
        C = modal_damping_matrix(M, K_t, np.array([zeta[(r,)] for r in range(n)]))
        C[c, c] += p.get("dashpot_N_s_per_m", 0.0)
    else:
        C = np.asarray(model.damping_C, float)
    modal = StructuralModel(M=M, K=K_t, C=C, control_floor=c + 1).modal()
    drawn: dict[str, Any] = {
        k.split(".", 1)[1]: float(v) for k, v in p.items() if k.startswith("actuator.")
    }
    actuator = dataclasses.replace(model.actuator, **drawn)
    return dataclasses.replace(
        model,
        story_stiffness_N_per_m=story,
        stiffness_K_N_per_m=frame_K,
        tendon_horizontal_stiffness_N_per_m=float(k_h),
        locked_brace_stiffness_N_per_m=None if brace is None else float(brace),
        damping_C=C,
        frequencies_hz=modal.frequencies_hz,
        damping_ratios=modal.damping_ratios,
        mode_shapes=modal.shapes,
        actuator=actuator,
        covariance=None,
        flags=(),
        steps=(),
    )


def _valid(cov: ParameterCovariance, values: np.ndarray) -> bool:
    """Every stiffness, damping ratio and actuator bandwidth or gain positive, the
    actuator delay not negative, the tested stiffness matrix positive definite."""
    for name, v in zip(cov.names, values, strict=True):
        positive = name.startswith(("tested_story", "damping_ratios", "tendon", "locked"))
        positive |= name in ("actuator.bandwidth_hz", "actuator.gain")
        if (positive and not v > 0) or (name == "actuator.delay_s" and not v >= 0):
            return False
    upper = [v for name, v in zip(cov.names, values, strict=True) if "stiffness_K" in name]
    if upper:
        n = round((math.sqrt(8 * len(upper) + 1) - 1) / 2)
        K = np.zeros((n, n))
        K[np.triu_indices(n)] = upper
        K = K + np.triu(K, 1).T
        return bool(np.all(np.linalg.eigvalsh(K) > 0))
    return True


def draw_parameters(cov: ParameterCovariance, n_draws: int, seed: int) -> np.ndarray:
    """``(n_draws, n_params)`` correlated draws from the normal distribution of
    ``cov`` (seeded), each valid (positive stiffnesses, ratios, bandwidth and gain; a
    positive definite stiffness): an invalid draw is replaced by the next one, up to
    :data:`MAX_DRAW_ATTEMPTS` x ``n_draws`` draws in all (then ``ValueError``)."""
    rng = np.random.default_rng(seed)
    mean = np.asarray(cov.values, float)
    total = MAX_DRAW_ATTEMPTS * n_draws
    raw = rng.multivariate_normal(
        mean, np.asarray(cov.covariance, float), size=total, method="eigh"
    )
    good = [x for x in raw if _valid(cov, x)][:n_draws]
    if len(good) < n_draws:
        raise ValueError(
            f"draw_parameters: only {len(good)} of {total} draws valid (a parameter's "
            "stated error is too large a fraction of its value)"
        )
    return np.array(good)


def draw_models(model: IdentifiedModel, n_draws: int, seed: int) -> list[IdentifiedModel]:
    """``n_draws`` models drawn from the model's parameter covariance (seeded,
    :func:`draw_parameters`, :func:`model_with_parameters`); empty without one."""
    if model.covariance is None or n_draws <= 0:
        return []
    values = draw_parameters(model.covariance, n_draws, seed)
    return [model_with_parameters(model, v) for v in values]
