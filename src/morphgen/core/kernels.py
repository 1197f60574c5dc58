"""The math kernels a run's numbers depend on: pinned before torch loads, recorded, compared on resume.

torch picks its ATen kernels by CPU capability (AVX-512, AVX2, ...) and MKL its own code path per
CPU, and each choice rounds the optimiser's arithmetic differently. morphgen pins both before torch
loads: ATen's portable ``default`` kernels, MKL's conditional-numerical-reproducibility path
``COMPATIBLE`` (the same on every x86-64 CPU), one thread. The rest of a run's arithmetic is either
IEEE-exact everywhere (the controller: ``fixedmath``; Box2D: scalar SSE float32 without FMA) or
comes from the C library (sin, exp, pow, ...: MuJoCo, numpy's Beta draws), whose glibc builds
choose FMA or non-FMA variants by CPU. That part cannot be pinned from inside a process, so the
record carries a fingerprint of it, and a resume on a machine whose record differs is refused.
"""

from __future__ import annotations

import hashlib
import math
import os
import platform
import sys
from typing import Any

from morphgen.errors import ReproducibilityError

PINNED = {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "COMPATIBLE"}
"""Environment settings read once by torch (its CPU capability) and MKL (its code path) as they start."""

TORCH_THREADS = 1


# Inputs on which glibc's FMA and non-FMA variants of each function were seen to round differently.
_LIBM_PROBE = (
    (math.sin, (-2.338673259728234, -0.42033599266997024, -2.3572717045091993)),
    (math.cos, (2.0769417267965222, -1.840642431394172, 1.345278006952989)),
    (math.exp, (-0.06134886390777871, 0.8213346434770329, 3.0371244960983335)),
    (lambda v: math.log(abs(v) + 1e-3), (0.9522454730697311, -1.5155250064497552, 1.1975089600724544)),
    (lambda v: math.pow(abs(v) + 0.5, 0.37), (-1.6223202362865716, -3.8312556618000544, 0.7018360014434399)),
    (lambda v: math.atan2(v, 1.3), (5.92995404259819, 0.1847614253056098, 0.5308637895036719)),
)


def pin() -> None:
    """Set the environment that fixes torch's and MKL's kernels; it takes effect if torch has run nothing yet."""
    os.environ.update(PINNED)


def libm_fingerprint() -> str:
    """A short hash of the C library's results on inputs where its CPU-chosen variants differ."""
    bits = "".join(float(f(v)).hex() for f, values in _LIBM_PROBE for v in values)
    return hashlib.sha256(bits.encode()).hexdigest()[:16]


def pinned_torch() -> None:
    """Check that torch runs the pinned kernels, and give it one thread; ReproducibilityError if it cannot.

    torch fixes its kernel choice at its first operation, so if it ran anything before morphgen
    pinned it, the guarantee is lost for this process and the run is refused here, before any work.
    """
    pin()
    import torch

    capability = torch.backends.cpu.get_cpu_capability()
    if capability != "DEFAULT":
        raise ReproducibilityError(
            f"torch already chose its {capability} kernels (it ran before morphgen could pin them), so this "
            "run's numbers would depend on the CPU: import morphgen before using torch, or set "
            + " ".join(f"{k}={v}" for k, v in PINNED.items())
            + " in the environment"
        )
    torch.set_num_threads(TORCH_THREADS)


def record() -> dict[str, Any]:
    """What decides the run's arithmetic on this machine, for ``config.json``."""
    torch = sys.modules.get("torch")
    return {
        "machine": platform.machine(),
        "libc": " ".join(filter(None, platform.libc_ver())) or platform.system(),
        "libm_fingerprint": libm_fingerprint(),
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability() if torch else None,
        "mkl_cbwr": os.environ.get("MKL_CBWR"),
        "torch_threads": torch.get_num_threads() if torch else None,
    }


ACCEPT_FLAG = "--accept-kernel-change"
"""How a user says that a run may continue (or be scored) under other kernels than it was computed with."""

EPISODE_KEYS = ("machine", "libc", "libm_fingerprint")
"""The parts of the record an episode depends on (torch computes nothing in an episode)."""


def check_same(
    path: Any,
    stored: dict[str, Any] | None,
    current: dict[str, Any],
    keys: tuple[str, ...] = (),
    verb: str = "continue",
) -> None:
    """ReproducibilityError naming the first setting (of ``keys``, default all) in which ``current``
    differs from the run's record, and the flag that accepts the change."""
    accept = f"; {ACCEPT_FLAG} (accept_kernel_change=True) goes on anyway and records the change"
    if stored is None:
        raise ReproducibilityError(
            f"cannot {verb} {path}: it was made by a morphgen that did not pin its math kernels, so no "
            f"machine can {verb} it with its own numbers; train it again{accept}"
        )
    for key, value in current.items():
        if (not keys or key in keys) and stored.get(key) != value:
            raise ReproducibilityError(
                f"cannot {verb} {path} here: it was computed with {key} = {stored.get(key)!r}, this machine "
                f"gives {value!r}, so its numbers would differ{accept}"
            )


HISTORY = "kernel_history"
"""The key of ``config.json`` that lists, when a run's numbers mix kernels, from which generation
each record applied: ``[{"from_generation": 0, "kernels": {...}}, {"from_generation": 1200, ...}]``."""

SCORED_WITH = "scored_with"
"""The key of ``config.json`` holding the record its scores were computed with, where that is not
the run's own (scoring with ``--accept-kernel-change``)."""


def history_after(config: dict[str, Any], generation: int, current: dict[str, Any]) -> list[dict[str, Any]]:
    """A run's kernel history once it continues from ``generation`` under ``current``: the records
    that applied before that generation, then ``current``."""
    history = config.get(HISTORY) or [{"from_generation": 0, "kernels": config.get("kernels")}]
    kept = [entry for entry in history if entry["from_generation"] < generation]
    if kept and kept[-1]["kernels"] == current:
        return kept
    return [*kept, {"from_generation": generation, "kernels": current}]


def mixes_kernels(config: dict[str, Any]) -> bool:
    """Whether a run's numbers (its generations or its scores) were computed under several kernel records."""
    return len(config.get(HISTORY) or ()) > 1 or SCORED_WITH in config
