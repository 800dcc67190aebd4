"""One code-generation target for the kernels, so a run gives the same bits on every machine that can run it.

Numba compiles for the host CPU by default, and under ``fastmath`` LLVM's choices (vector width, interleaving,
which additions become FMAs) follow that CPU's cost model. The runs are chaotic, so a last-bit difference grows
into other steps and success: on an AMD Zen 4 host, native code gave other steps than an Intel Xeon in 89 of the
200 runs of ``tests/fixtures/exp2_identity.json``. Compiled for ``skylake-avx512`` the same host reproduces all
200, and the trajectory hashes: the Intel host the fixtures were recorded on generated the same code.

So before Numba is imported, ``NUMBA_CPU_NAME`` is set to :data:`REFERENCE_CPU` where the host can run its
instructions (x86-64 with AVX-512 F/CD/BW/DQ/VL). The CPU's features stay the host's, as Numba's cache keys
them; the name sets LLVM's cost model, which is what moved the bits. Elsewhere (AVX2-only CPUs, ARM) Numba keeps
the host's own target: results there follow the same distributions but not the same bits, and the exactness
tests skip (docs/performance.md#one-code-generation-target). An explicit ``NUMBA_CPU_NAME`` wins;
``SHEPHERDING_CPU=native`` keeps the host's target.
"""

from __future__ import annotations

import os
import sys

REFERENCE_CPU = "skylake-avx512"
# the instruction sets skylake-avx512 code may use, as llvmlite names them
REFERENCE_FEATURES = (
    "avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl", "avx2", "avx", "fma", "f16c", "bmi", "bmi2",
    "lzcnt", "movbe", "popcnt", "sse4.2", "adx", "xsave",
)  # fmt: skip


def host_runs_reference() -> bool:
    """Whether this host can run code compiled for :data:`REFERENCE_CPU`."""
    try:
        import llvmlite.binding as ll

        features = ll.get_host_cpu_features()
    except Exception:  # no llvmlite, or a host it cannot read
        return False
    return all(features.get(f, False) for f in REFERENCE_FEATURES)


def choose_target() -> str:
    """Set ``NUMBA_CPU_NAME`` (see the module docstring); returns the target the kernels compile for."""
    if os.environ.get("NUMBA_CPU_NAME"):
        return os.environ["NUMBA_CPU_NAME"]
    if os.environ.get("SHEPHERDING_CPU", "").lower() == "native" or not host_runs_reference():
        return "host"
    os.environ["NUMBA_CPU_NAME"] = REFERENCE_CPU
    if "numba" in sys.modules:  # imported before shepherding: its configuration was read already
        from numba.core import config

        config.CPU_NAME = REFERENCE_CPU  # takes effect if nothing was compiled yet
    return REFERENCE_CPU


TARGET = choose_target()
