"""`make test-portable` (tests/portable.py) really runs the golden tests with other CPU variants of libm, numpy and BLAS."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from tests.portable import native_env, portable_env

# In a fresh process: libm on 60 000 arguments (about 1 in 1 500 results differs in the last bit
# between glibc's FMA and plain variants), OpenBLAS dot products, and numpy's dispatched SIMD targets.
PROBE = """
import json, math, random
import numpy as np
rng = random.Random(1)
xs = [rng.uniform(-50.0, 50.0) for _ in range(20000)]
libm = [f(x) for f in (math.sin, math.exp, math.atan) for x in xs]
g = np.random.default_rng(0)
dots = [float(v.dot(v)) for v in (g.standard_normal(n) for n in (5, 8, 12, 20, 40) for _ in range(200))]
print(json.dumps({"libm": [x.hex() for x in libm], "dots": [x.hex() for x in dots],
                  "simd": np.show_config(mode="dicts")["SIMD Extensions"].get("found", [])}))
"""


def _probe(env):
    done = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _cpu_flags() -> set[str]:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


def test_the_portable_run_changes_libm_and_blas_and_turns_numpy_simd_off():
    native, portable = _probe(native_env()), _probe(portable_env())
    assert portable["simd"] == []  # every dispatch target off, the names accepted by this numpy
    flags = _cpu_flags()
    if "fma" in flags:  # glibc then uses its FMA variants natively; masked, other results
        differ = sum(a != b for a, b in zip(native["libm"], portable["libm"]))
        assert differ >= 5, differ
    if "avx2" in flags:  # OpenBLAS then picks Haswell kernels or newer natively, not the generic ones
        differ = sum(a != b for a, b in zip(native["dots"], portable["dots"]))
        assert differ >= 50, differ
    if native["simd"]:
        assert native["simd"] != portable["simd"]
