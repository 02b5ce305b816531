"""What gcs-swarm -h and each subcommand's -h tell a new user: every subcommand, the live form's options, every
option with a help text and its default, no markdown."""
import argparse
import subprocess
import sys

import pytest

from gcs import cli
from gcs.live import flyargs

SUBCOMMANDS = ("simulate", "check", "sweep", "replay", "demo", "agent", "watch")


def run_help(*argv) -> str:
    p = subprocess.run([sys.executable, "-m", "gcs", *argv, "--help"], capture_output=True, text=True, timeout=60,
                       env={"COLUMNS": "200", **__import__("os").environ})
    assert p.returncode == 0, p.stderr
    return p.stdout


def test_the_top_help_lists_every_subcommand_and_the_live_forms_options_with_defaults():
    text = run_help()
    for name in SUBCOMMANDS:
        assert f"\n    {name} " in text, name
    for option in ("--connect URL", "--wait S", "--time-scale K", "--min-vehicles K", "--signing-key FILE"):
        assert option in text, option
    assert "(default: hold)" in text and "exit status of a live flight" in text
    assert "`" not in text


def options_of(parser, name):
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sub, p in a.choices.items():
                yield from options_of(p, f"{name} {sub}")
        elif a.option_strings and a.dest != "help":
            yield name, a


@pytest.mark.parametrize("parser", [cli.build_parser(), flyargs.build_parser()], ids=["subcommands", "live"])
def test_every_option_has_help_and_its_default_shown(parser):
    formatter = flyargs.HelpFormatter("gcs-swarm")
    for where, action in options_of(parser, "gcs-swarm"):
        text = formatter._get_help_string(action)
        assert action.help and "`" not in text, (where, action.option_strings)
        if action.default not in (None, False, []) and not isinstance(action.default, bool):
            assert "default" in text, (where, action.option_strings, text)


@pytest.mark.parametrize("name", SUBCOMMANDS)
def test_each_subcommand_help_says_what_it_does(name):
    text = run_help(name)
    assert text.startswith("usage: gcs-swarm " + name) and "`" not in text
