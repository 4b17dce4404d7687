"""The command reference: every command, subcommand and option of ``auvsync``, from its argument parser.

:func:`auvsync_orchestrator.cli._parser` is walked as it is built for the command line, so a command or an
option added there appears here with its help text (``%(default)s`` expanded), default, choices
and the exit codes of its epilog.
"""

from __future__ import annotations

import argparse
import os
from contextlib import contextmanager
from pathlib import Path

from auvsync_orchestrator.cli import _parser

from .cells import code, escape

#: the width usage lines are wrapped at (argparse reads COLUMNS)
WIDTH = 100


@contextmanager
def _columns(width: int):
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(width)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old


def commands(parser: argparse.ArgumentParser | None = None) -> list:
    """[(the command's words, e.g. ("campaign", "run"), its parser, its one-line help)], the root first."""
    parser = parser or _parser()
    out = [((), parser, "")]

    def visit(p, words):
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                helps = {a.dest: a.help for a in action._choices_actions}
                for name, sub in action.choices.items():
                    out.append(((*words, name), sub, helps.get(name, "")))
                    visit(sub, (*words, name))

    visit(parser, ())
    return out


def options(parser: argparse.ArgumentParser) -> list:
    """The arguments of one command (its subcommands and -h aside), in the order of its --help."""
    return [a for a in parser._actions
            if not isinstance(a, (argparse._SubParsersAction, argparse._HelpAction)) and a.help is not argparse.SUPPRESS]


def _names(action) -> str:
    if action.option_strings:
        return ", ".join(code(s) for s in action.option_strings)
    return code(action.metavar or action.dest)


def _argument(action) -> str:
    if action.nargs == 0 or (not action.option_strings and action.nargs is None and not action.choices):
        return "-"
    metavar = action.metavar or (action.dest.upper() if action.option_strings else None)
    if metavar is None or action.choices:
        metavar = "{" + ",".join(map(str, action.choices)) + "}" if action.choices else action.dest
    text = {None: metavar, "?": f"[{metavar}]", "*": f"[{metavar} ...]", "+": f"{metavar} [{metavar} ...]"}.get(action.nargs, metavar)
    return code(text)


def _default(action) -> str:
    if isinstance(action, argparse._VersionAction):
        return "-"
    if action.nargs == 0:
        return "off" if not action.default else "on"
    if not action.option_strings and action.nargs is None:
        return "**required**"
    if action.default is None or action.default is argparse.SUPPRESS:
        return "-"
    value = action.default
    return code(_portable(" ".join(map(str, value)) if isinstance(value, list) else str(value))) if value != [] else "(none)"


#: the folder of this checkout, written as this in the page (a default such as fmus/ is a path in it)
ROOT = str(Path(__file__).resolve().parents[2])


def _portable(text: str) -> str:
    return text.replace(ROOT + os.sep, "<repository>/")


def _help(parser, action) -> str:
    formatter = parser._get_formatter()
    return escape(_portable(" ".join(formatter._expand_help(action).split())))


def _paragraphs(text: str) -> list:
    """A RawDescription text as Markdown: its wrapped lines joined, its indented lines kept as code."""
    out, words, block = [], [], []
    for line in text.splitlines() + [""]:
        if line.startswith("  ") and line.strip():
            if words:
                out += [escape(" ".join(words)), ""]
                words = []
            block.append(line.strip())
            continue
        if block:
            out += ["```text", *block, "```", ""]
            block = []
        if line.strip():
            words.append(line.strip())
        elif words:
            out += [escape(" ".join(words)), ""]
            words = []
    return out


def cli_markdown() -> str:
    """The command reference, one section per command, one row per argument."""
    lines = []
    with _columns(WIDTH):
        for words, parser, one_line in commands():
            name = " ".join(("auvsync", *words))
            anchor = "-".join(words) or "auvsync"
            lines += ["", f"{'#' * min(2 + max(len(words) - 1, 0), 4)} {code(name)} {{ #{anchor} }}", ""]
            if one_line:
                lines += [f"*{escape(one_line)}*", ""]
            lines += ["```text", parser.format_usage().strip(), "```", ""]
            lines += _paragraphs(parser.description or "")
            subs = [(w, h) for w, _p, h in commands(parser)[1:] if len(w) == 1]
            if subs:
                lines += ["| command | what it does |", "|---|---|"]
                lines += [f"| [{code(' '.join((name, w[0])))}](#{'-'.join((*words, w[0]))}) | {escape(h)} |" for w, h in subs]
                lines.append("")
            args = options(parser)
            if args:
                lines += ["| argument | value | default | help |", "|---|---|---|---|"]
                lines += [f"| {_names(a)} | {_argument(a)} | {_default(a)} | {_help(parser, a)} |" for a in args]
                lines.append("")
            if parser.epilog:
                lines += ["```text", parser.epilog.rstrip(), "```", ""]
    return "\n".join(lines).lstrip()
