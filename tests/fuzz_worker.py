"""A process that runs auvsync's commands one request at a time under a memory limit (for tests/test_fuzz_limits.py).

    python tests/fuzz_worker.py LIMIT_MB

It lowers its own address-space limit to ``LIMIT_MB`` (``resource.setrlimit(RLIMIT_AS)``), then
reads one JSON request per line on stdin and answers one JSON line on stdout:

* ``{"argv": [...]}``: ``auvsync_orchestrator.cli.main(argv)`` in this process, its stdout and stderr
  captured: ``{"code", "out", "err"}``;
* ``{"plan": {...}}``: the campaign planner on a spec given as a TOML document
  (``parse_spec`` then ``make_plan``, nothing run): ``{"code": 0, "runs": N}``, or
  ``{"code": 2, "err": message}`` for a :class:`CampaignError`.

Anything else that escapes (a traceback, a MemoryError: past the limit) is answered as
``{"code": "exception", "err": the traceback}``; the process survives it and reads on.
"""

from __future__ import annotations

import contextlib
import io
import json
import resource
import sys
import traceback


def _answer(request: dict) -> dict:
    if "argv" in request:
        from auvsync_orchestrator.cli import main

        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(request["argv"])
        return {"code": code, "out": out.getvalue()[-2000:], "err": err.getvalue()[-4000:]}
    from auvsync_orchestrator.campaign.design import make_plan
    from auvsync_orchestrator.campaign.spec import CampaignError, parse_spec

    try:
        plan = make_plan(parse_spec(request["plan"]))
    except CampaignError as err:
        return {"code": 2, "err": "".join(f"auvsync: error: {line}\n" for line in str(err).splitlines())}  # (as the CLI prints it)
    return {"code": 0, "runs": len(plan.runs)}


def main() -> None:
    limit = int(sys.argv[1]) << 20
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    import auvsync_orchestrator.cli  # noqa: F401 (imported once, before the first request)

    for line in sys.stdin:
        try:
            answer = _answer(json.loads(line))
        except BaseException:  # noqa: BLE001 (a traceback of any kind is the finding)
            answer = {"code": "exception", "err": traceback.format_exc()[-4000:]}
        sys.stdout.write(json.dumps(answer) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
