"""Run the golden and exactness tests (``-m golden``) as on another CPU: ``make test-portable``.

Three things in a run depend on the CPU it runs on, each picked when a library loads:
- glibc's libm: FMA/AVX2 variants of sin, cos, atan2, exp ... (``GLIBC_TUNABLES`` masks the features);
- numpy's dispatched SIMD loops (``NPY_DISABLE_CPU_FEATURES``: every dispatch target of this numpy,
  read from numpy itself, since the names change between versions: 2.4 has X86_V3, X86_V4, ...);
- OpenBLAS's kernels, whose summation order moves the last bits of a dot product, e.g. the norm
  DOP853 controls its steps with (``OPENBLAS_CORETYPE=Prescott``, the generic kernels that no
  AVX2 machine picks by itself, so the run differs from this machine's and from any other's).
The FMUs' Python runs in the test process, so the settings must be in place when the process
starts: this script starts a new pytest with them.  Extra arguments go to pytest.
"""

from __future__ import annotations

import os
import sys

GLIBC = "glibc.cpu.hwcaps=-FMA,-AVX2"
OPENBLAS = "Prescott"


def numpy_dispatch_targets() -> list[str]:
    """Every SIMD target this numpy dispatches to at run time (found on this CPU or not)."""
    import numpy as np

    simd = np.show_config(mode="dicts")["SIMD Extensions"]
    return list(simd.get("found", [])) + list(simd.get("not found", []))


def portable_env(base=None) -> dict:
    env = dict(os.environ if base is None else base)
    env.update(GLIBC_TUNABLES=GLIBC, NPY_DISABLE_CPU_FEATURES=" ".join(numpy_dispatch_targets()), OPENBLAS_CORETYPE=OPENBLAS)
    return env


def native_env(base=None) -> dict:
    env = dict(os.environ if base is None else base)
    for key in ("GLIBC_TUNABLES", "NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE"):
        env.pop(key, None)
    return env


if __name__ == "__main__":
    env = portable_env()
    print(f"portable run: GLIBC_TUNABLES={env['GLIBC_TUNABLES']} NPY_DISABLE_CPU_FEATURES='{env['NPY_DISABLE_CPU_FEATURES']}' "
          f"OPENBLAS_CORETYPE={env['OPENBLAS_CORETYPE']}", flush=True)
    os.execve(sys.executable, [sys.executable, "-m", "pytest", "-m", "golden", *sys.argv[1:]], env)
