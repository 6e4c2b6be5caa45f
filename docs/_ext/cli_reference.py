"""The ``cli-reference`` directive: every subcommand of ``sb3-davnav`` rendered from the
parser itself (:func:`sb3_davnav.cli.build_parser`), so the page cannot drift from the
command line: its usage line, its description and each option with its help and default,
as ``sb3-davnav SUBCOMMAND --help`` prints them.

A subcommand the parser has is a section of the page; one it lost is gone from it at the
next build. The directive takes no arguments::

    ```{cli-reference}
    ```
"""

from __future__ import annotations

import argparse
import functools
import sys
from typing import Any

from docutils import nodes
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, tuple[str, argparse.ArgumentParser]]:
    """name -> (its one-line help, its parser), in the order the parser lists them."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {choice.dest: choice.help or "" for choice in action._choices_actions}
            return {name: (helps.get(name, ""), sub) for name, sub in action.choices.items()}
    return {}


def _usage(parser: argparse.ArgumentParser) -> str:
    return parser.format_usage().strip().removeprefix("usage: ")


def _option_text(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    """The option as ``--help`` names it: ``--seed SEED``, ``-o OUTPUT, --output OUTPUT``."""
    formatter = parser._get_formatter()
    return formatter._format_action_invocation(action)


def _help_text(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    text = parser._get_formatter()._expand_help(action) if action.help else ""
    if action.choices is not None and not isinstance(action, argparse._SubParsersAction):
        choices = ", ".join(str(c) for c in action.choices)
        if choices not in text:
            text += f"{' ' if text else ''}(one of: {choices})"
    return text


def _options(parser: argparse.ArgumentParser) -> list[nodes.Node]:
    """A definition list per argument group: the option, then its help."""
    out: list[nodes.Node] = []
    for group in parser._action_groups:
        actions = [a for a in group._group_actions
                   if a.help != argparse.SUPPRESS and not isinstance(a, argparse._HelpAction)]
        if not actions:
            continue
        rubric = nodes.rubric(text=group.title or "options")
        out.append(rubric)
        if group.description:
            out.append(nodes.paragraph(text=group.description))
        items = nodes.definition_list()
        for action in actions:
            term = nodes.term()
            term += nodes.literal(text=_option_text(parser, action))
            definition = nodes.definition()
            definition += nodes.paragraph(text=_help_text(parser, action))
            items += nodes.definition_list_item("", term, definition)
        out.append(items)
    return out


def _fix_width(parser: argparse.ArgumentParser) -> None:
    """Usage lines wrapped at 88 columns, whatever the terminal the build runs in."""
    parser.formatter_class = functools.partial(argparse.HelpFormatter, width=88)  # type: ignore[assignment]
    for _, sub in _subcommands(parser).values():
        _fix_width(sub)


class CLIReference(SphinxDirective):
    """Renders ``sb3-davnav``'s usage, then a section per subcommand."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        from sb3_davnav.cli import build_parser

        parser = build_parser()
        _fix_width(parser)
        # The page is rebuilt when any module of the package changes (the options come
        # from the config dataclasses, tune's and the learning benchmark's modules...).
        for name, module in list(sys.modules.items()):
            if name.split(".")[0] == "sb3_davnav" and getattr(module, "__file__", None):
                self.env.note_dependency(module.__file__)
        out: list[nodes.Node] = [nodes.literal_block(text=parser.format_usage().strip(), language="text")]
        if parser.description:
            out.append(nodes.paragraph(text=parser.description))
        for name, (summary, sub) in _subcommands(parser).items():
            section = nodes.section(ids=[nodes.make_id(f"sb3-davnav-{name}")], names=[nodes.fully_normalize_name(
                f"sb3-davnav {name}")])
            section += nodes.title(text=f"sb3-davnav {name}")
            if summary:
                section += nodes.paragraph(text=summary[0].upper() + summary[1:] + ("" if summary.endswith(".")
                                                                                      else "."))
            if sub.description and sub.description != summary:
                section += nodes.paragraph(text=sub.description)
            section += nodes.literal_block(text=f"usage: {_usage(sub)}", language="text")
            section.extend(_options(sub))
            self.state.document.note_explicit_target(section, section)
            out.append(section)
        return out


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("cli-reference", CLIReference)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
