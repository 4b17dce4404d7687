"""Mutation score of the fast unit tests (``make mutation``; not part of CI).

Runs mutmut 3 (``pip install -e '.[mutation]'``) as configured in ``pyproject.toml`` ([tool.mutmut]):
mutants of every function in ``src/auvsync_core`` and ``src/sync_fmu``, each against the fast unit tests
that reach it (``AUVSYNC_FAST_TESTS=1``: the tests that build no FMU).  Then prints, per package, the
mutants killed out of those that are not equivalent, and every surviving mutant with its file, line and
change.  A survivor judged equivalent (no test can tell it from the original) is listed with its reason
in ``tests/mutation_equivalent.txt`` and counted apart.

    python benchmarks/mutation.py            # a full run (mutants/ from scratch), then the report
    python benchmarks/mutation.py --resume   # go on with the mutants/ of an interrupted run
    python benchmarks/mutation.py --report   # the report of what mutants/ holds, nothing run
    python benchmarks/mutation.py --rerun-survivors   # test the survivors again (after adding tests)

Exit status 0 whatever the score: it is a measurement, not a gate.
"""

from __future__ import annotations

import argparse
import ast
import difflib
import json
import os
import re
import shutil
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MUTANTS = ROOT / "mutants"
EQUIVALENT = ROOT / "tests" / "mutation_equivalent.txt"

#: mutmut's exit codes (mutmut/stats.py of mutmut 3.8) as this report counts them
KILLED = {1: "killed", 3: "killed", 36: "timeout", 24: "timeout", -24: "timeout", 152: "timeout", 255: "timeout", -9: "segfault",
          -11: "segfault", 37: "type check"}
SURVIVED = {0: "survived", 5: "no tests", 33: "no tests"}


def load_equivalent(path: Path = EQUIVALENT) -> dict:
    """{mutant name: reason} from lines ``name  # reason`` (blank lines and lines starting with # skipped)."""
    out = {}
    if not path.exists():
        return out
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        name, sep, reason = line.partition("#")
        if not sep or not reason.strip():
            raise SystemExit(f"{path}:{n}: an equivalent mutant needs its reason after '#': {line!r}")
        out[name.strip()] = reason.strip()
    return out


def results() -> dict:
    """{mutant name: exit code} of every mutant in mutants/ (None: not run yet)."""
    out = {}
    for meta in sorted(MUTANTS.rglob("*.py.meta")):
        out.update(json.loads(meta.read_text())["exit_code_by_key"])
    return out


def _source_file(name: str) -> Path:
    module = name.split(".x_")[0].split(".xǁ")[0]
    return Path("src", *module.split(".")).with_suffix(".py")


def _function(name: str) -> tuple[str, str]:
    """(mangled function name in the mutants file, qualified name in the source) of a mutant."""
    tail = name.rsplit(".", 1)[1] if ".xǁ" not in name else "xǁ" + name.split(".xǁ", 1)[1]
    mangled = tail.split("__mutmut_")[0]
    if mangled.startswith("xǁ"):
        _, cls, meth = mangled.split("ǁ")
        return mangled, f"{cls}.{meth}"
    return mangled, mangled[2:]


def _def_lines(path: Path) -> dict:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    lines = {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            lines[node.name] = node.lineno
        elif isinstance(node, ast.ClassDef):
            for item in node.body:
                if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    lines[f"{node.name}.{item.name}"] = item.lineno
    return lines


def describe(name: str, cache: dict) -> str:
    """``file:line: old -> new`` of one mutant (from the mutated copy in mutants/ and its spans)."""
    src = _source_file(name)
    key = str(src)
    if key not in cache:
        mutated = MUTANTS / src
        spans = json.loads(Path(str(mutated) + ".spans").read_text())["spans"]
        cache[key] = (mutated.read_text(encoding="utf-8").splitlines(), spans, _def_lines(ROOT / src))
    lines, spans, defs = cache[key]
    mangled, qualified = _function(name)
    short = name.rsplit(".", 1)[1] if ".xǁ" not in name else "xǁ" + name.split(".xǁ", 1)[1]
    try:
        a0, a1 = spans[f"{mangled}__mutmut_orig"]
        b0, b1 = spans[short]
    except KeyError:
        return f"{src}: {name} (no source span)"
    # the decorators, def line and body of each (0-based half-open spans); the def lines differ by the name
    orig = [re.sub(r"__mutmut_\w+", "", x) for x in lines[a0:a1]]
    mut = [re.sub(r"__mutmut_\w+", "", x) for x in lines[b0:b1]]
    def_at = next((k for k, x in enumerate(orig) if x.lstrip().startswith(("def ", "async def "))), 0)
    old, new, at = [], [], None
    for op, i1, i2, j1, j2 in difflib.SequenceMatcher(a=orig, b=mut, autojunk=False).get_opcodes():
        if op != "equal":
            at = i1 if at is None else at
            old += [x.strip() for x in orig[i1:i2]]
            new += [x.strip() for x in mut[j1:j2]]
    line = defs.get(qualified, 0) + (at or 0) - def_at
    return f"{src}:{line}: {' '.join(old)[:150]}  ->  {' '.join(new)[:150]}"


def report(equivalent: dict) -> None:
    res = results()
    if not res:
        print("no mutants/ to report: run without --report first")
        return
    cache = {}
    by_package = {}
    for name, code in res.items():
        package = name.split(".")[0]
        by_package.setdefault(package, Counter())
        c = by_package[package]
        if code is None:
            c["not run"] += 1
        elif name in equivalent:
            c["equivalent"] += 1
        elif code in KILLED:
            c["killed"] += 1
        else:
            c[SURVIVED.get(code, "suspicious")] += 1
    stale = sorted(set(equivalent) - set(res))
    print("mutation score of the fast unit tests (killed / (mutants - equivalent - not run)):")
    for package, c in sorted(by_package.items()):
        judged = sum(c.values()) - c["equivalent"] - c["not run"]
        score = 100.0 * c["killed"] / judged if judged else float("nan")
        print(f"  {package:14s} {score:5.1f} %  killed {c['killed']} of {judged};  survived {c['survived']}, no test {c['no tests']}, "
              f"suspicious {c['suspicious']}, equivalent {c['equivalent']}, not run {c['not run']}")
    survivors = sorted(n for n, code in res.items() if code is not None and code not in KILLED and n not in equivalent)
    if survivors:
        print(f"\n{len(survivors)} surviving mutants (file:line: original -> mutant):")
        for name in survivors:
            print(f"  {describe(name, cache)}   [{name}, {SURVIVED.get(res[name], 'suspicious')}]")
    if stale:
        print(f"\n{len(stale)} names in the equivalent list match no mutant (the code changed): {stale[:5]}")


def run_mutmut(args: list) -> float:
    env = dict(os.environ, AUVSYNC_FAST_TESTS="1")
    t0 = time.perf_counter()
    done = subprocess.run([str(Path(sys.executable).parent / "mutmut"), "run", *args], cwd=ROOT, env=env,
                          stdout=subprocess.DEVNULL if "--quiet" in sys.argv else None)
    took = time.perf_counter() - t0
    if done.returncode != 0:
        print(f"mutmut exited with {done.returncode}", file=sys.stderr)
    return took


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--report", action="store_true", help="only report what mutants/ holds")
    ap.add_argument("--resume", action="store_true", help="keep mutants/ and go on with the mutants not run yet")
    ap.add_argument("--rerun-survivors", action="store_true", help="test the current survivors again (e.g. after adding tests)")
    ap.add_argument("--max-children", type=int, default=2)
    ap.add_argument("--quiet", action="store_true", help="hide mutmut's progress line")
    ap.add_argument("--equivalent", type=Path, default=EQUIVALENT, help="the list of equivalent mutants (default: %(default)s)")
    a = ap.parse_args()
    equivalent = load_equivalent(a.equivalent)
    if not a.report:
        extra = ["--max-children", str(a.max_children)]
        if a.rerun_survivors:
            names = sorted(n for n, code in results().items() if code is not None and code not in KILLED and n not in equivalent)
            took = run_mutmut(extra + names) if names else 0.0
        else:
            if not a.resume and MUTANTS.exists():
                shutil.rmtree(MUTANTS)
            took = run_mutmut(extra)
        print(f"\nmutmut ran for {took / 60:.1f} min")
    report(equivalent)


if __name__ == "__main__":
    main()
