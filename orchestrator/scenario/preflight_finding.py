"""Pre-flight: a :class:`Finding`, and the findings as the console and ``summary.json`` show them."""

from __future__ import annotations

from dataclasses import dataclass, field

SEVERITIES = ("warning", "info")


@dataclass(frozen=True)
class Finding:
    """One thing the pre-flight found; ``numbers`` are SI (their keys say the unit)."""

    kind: str
    severity: str
    message: str
    remedy: str = ""
    vehicles: tuple = ()
    links: tuple = ()
    numbers: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"kind": self.kind, "severity": self.severity, "vehicles": list(self.vehicles),
                "links": [list(link) for link in self.links], "numbers": dict(self.numbers),
                "message": self.message, "remedy": self.remedy}

    def text(self) -> str:
        return f"{self.message}; {self.remedy}" if self.remedy else self.message


def warnings(findings) -> list:
    """The warnings as the one-line texts of ``summary.json``'s ``warnings``."""
    return [f"preflight [{f.kind}]: {f.text()}" for f in findings if f.severity == "warning"]


def report_lines(findings) -> list:
    """Lines for the console: a count, then one line per finding."""
    n_warn = sum(f.severity == "warning" for f in findings)
    n_info = len(findings) - n_warn
    if not findings:
        return ["preflight: nothing found"]
    lines = [f"preflight: {n_warn} warning(s), {n_info} note(s)"]
    lines += [f"  {f.severity} [{f.kind}]: {f.text()}" for f in findings]
    return lines
