"""The batched plant step compiled by numba: the numpy path's own formulas, run by run.

:func:`wheelarm_sim.plant.rk4_batch_step` is four stages of
:func:`~wheelarm_control.model_lean.accel_rows` (:func:`wheelarm_sim.plant._rk4`) and
then the floor (:func:`wheelarm_sim.plant.floor_lean`). On numpy arrays of a few hundred
runs most of a step is the cost of calling some 150 ufuncs, not the arithmetic. Here
numba compiles those same Python functions (no second copy of a formula) and runs them
one run at a time in one loop. On floats ``accel_rows``' in-place operators rebind, so
every run sees the same IEEE operations in the same order as the numpy rows, and
``np.sin``/``np.cos`` are the C library's: the same bits as the numpy path on a machine
whose numpy uses them too (x86-64 without AVX-512, as here; ``test_plant`` compares the
two paths run by run).

numba is imported (0.4 s) and the kernel compiled on the first batched step of a process,
so the nodes and the tools that never run a batch do not pay for it. The compiled code is
cached in ``~/.cache/wheelarm/numba-<hash>`` (``$XDG_CACHE_HOME``), one directory per
version of the sources it is compiled from: about 2 s the first time, 0.5 s after. Where
that directory cannot be written, every process compiles.
"""

from __future__ import annotations

import hashlib
import os
import types
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wheelarm_control import model
from wheelarm_control.errors import WheelarmError
from wheelarm_control.floor import FLOOR_Q1_RAD
from wheelarm_control.model import ModelConstants

__all__ = ["constants_matrix", "held_forces", "rk4_floor_rows"]

Array = NDArray[np.float64]

#: The compiled step, made on the first call of a process (:func:`_compile`).
_kernel: Callable[..., None] | None = None

# The compiled functions _step calls, set by _compile (numba resolves them on compiling).
_jit_accel_rows: Any = None
_jit_rk4: Any = None
_jit_floor_lean: Any = None
_jit_run_constants: Any = None
_impulse_lean: Any = None  # the name floor_lean's code looks up

#: The sources the kernel is compiled from: a change to any of them is a new cache.
_SOURCES = ("model.py", "model_lean.py", "floor.py")


def constants_matrix(k: ModelConstants) -> Array:
    """The kernel constants as one (fields, runs) array: (15, 1) for one plant, (15, N)."""
    if isinstance(k.beta1, np.ndarray):
        return np.ascontiguousarray(np.stack(k), dtype=np.float64)
    return np.array(k, dtype=np.float64).reshape(len(k), 1)


def _run_constants(kmat: Array, j: int) -> ModelConstants:
    """Column j of a constants matrix as ModelConstants (compiled; 15 fields, in order)."""
    c = kmat[:, j]
    return ModelConstants(
        c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11], c[12],
        c[13], c[14],
    )  # fmt: skip


def _step(kmat: Array, x: Array, f: Array, h: float, out: Array) -> None:
    """rk4_floor_rows' loop (compiled): the plant's RK4 stages and its floor, run by run."""
    one_plant = kmat.shape[1] == 1
    for i in range(x.shape[1]):
        k = _jit_run_constants(kmat, 0 if one_plant else i)
        y = _jit_rk4(
            _jit_accel_rows,
            k,
            (x[0, i], x[1, i], x[2, i], x[3, i], x[4, i], x[5, i]),
            (f[0, i], f[1, i], f[2, i]),
            h,
        )
        if abs(y[0]) >= FLOOR_Q1_RAD:
            y = _jit_floor_lean(k, y)
        for j in range(6):
            out[j, i] = y[j]


def _cache_dir(numba: Any) -> Path | None:
    """A numba cache of these sources' own (numba checks only the compiled function's
    file, not its callees'), or None where it cannot be made."""
    here = Path(__file__).resolve().parent
    control = Path(model.__file__).resolve().parent
    digest = hashlib.sha256(numba.__version__.encode())
    for path in [here / "plant.py", here / "plant_kernel.py", *(control / n for n in _SOURCES)]:
        digest.update(path.read_bytes())
    try:  # (no home directory, a read-only or full disk: compile without a cache)
        root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        path = root / "wheelarm" / f"numba-{digest.hexdigest()[:16]}"
        path.mkdir(parents=True, exist_ok=True)
    except (OSError, RuntimeError):
        return None
    return path if os.access(path, os.W_OK) else None


def _compile() -> Callable[..., None]:
    """Compile the step once per process (numba is imported here, not at module import).

    The plant's own functions are compiled as they are: ``accel_rows`` on floats, ``_rk4``
    (inlined, so ``accel_rows`` is a constant of it and the result can be cached) and
    ``floor_lean`` with its ``_impulse_lean`` compiled too.
    """
    try:
        import numba
    except ImportError:
        raise WheelarmError(
            "numba is not installed, which the batched simulations need (pip install "
            "numba==0.68.0, or rosdep install: the python3-numba key)"
        ) from None

    from wheelarm_control.model_lean import accel_rows

    from . import plant

    g = globals()
    cache = _cache_dir(numba)
    saved = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(cache or "")  # read when each function below is made
    try:
        jit = numba.njit(cache=cache is not None)
        g["_jit_accel_rows"] = jit(accel_rows)
        g["_jit_rk4"] = numba.njit(cache=cache is not None, inline="always")(plant._rk4)
        # floor_lean's own code, its global _impulse_lean looked up here: the compiled one
        g["_impulse_lean"] = jit(plant._impulse_lean)
        f = plant.floor_lean
        g["_jit_floor_lean"] = jit(types.FunctionType(f.__code__, g, f.__name__, f.__defaults__))
        g["_jit_run_constants"] = jit(_run_constants)
        step = jit(_step)
    finally:
        numba.config.CACHE_DIR = saved
    return step


def held_forces(f: Sequence[Any], n: int) -> Array:
    """The forces (Q1 - Q3, Q2, Q3) of n runs as the (3, n) array the kernel reads.

    ``f``: 3 floats or (n,) arrays. A loop that holds its forces for several steps lays
    them out once and hands the array to :func:`rk4_floor_rows`.
    """
    forces = np.empty((3, n))
    for row, value in zip(forces, f, strict=True):
        row[:] = value  # a float or one per run
    return forces


def _is_laid_out(f: Any, n: int) -> bool:
    return (
        isinstance(f, np.ndarray)
        and f.shape == (3, n)
        and f.dtype == np.float64
        and f.flags.c_contiguous
    )


def rk4_floor_rows(kmat: Array, x: Sequence[Array], f: Sequence[Any], h: float) -> Array:
    """One RK4 step and the floor of every run (unchecked): the rows path, compiled.

    Parameters
    ----------
    kmat : ndarray (15, 1) or (15, N)
        :func:`constants_matrix` of the plant.
    x : ndarray (6, N) or sequence of 6 ndarray (N,)
        The rows [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s.
    f : sequence of 3 floats or ndarray (N,), or ndarray (3, N)
        The held forces (Q1 - Q3, Q2, Q3) [N m]; as (3, N) (:func:`held_forces`) they
        are read as they are.
    h : float
        Step [s].

    Returns
    -------
    ndarray (6, N)
        The state after the step; its rows are the new rows (x is not modified).
    """
    global _kernel
    if _kernel is None:
        _kernel = _compile()
    xs = np.ascontiguousarray(x, dtype=np.float64)  # (6, N) already: no copy
    forces = f if _is_laid_out(f, xs.shape[1]) else held_forces(f, xs.shape[1])
    out = np.empty_like(xs)
    _kernel(kmat, xs, forces, float(h), out)
    return out
