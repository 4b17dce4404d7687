"""``python -m auvsync ...``: the same as the ``auvsync`` command."""

from auvsync_orchestrator.cli import entry

entry()
