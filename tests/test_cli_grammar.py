"""One CLI grammar across every command: one name per concept (old spellings accepted, not listed), lists
comma-separated, ``-q/--quiet`` wherever there is progress output, tuning settings in their own help group after
the user's options, and no "(default: None)" nor a default on a required option."""
from __future__ import annotations

import argparse

import pytest

from physaug.cli import build_parser
from physaug.commands import OLD_SPELLINGS, comma_list

#: commands that print no progress (nothing for --quiet to silence)
NO_PROGRESS = {"info", "map", "scan", "convert", "humanoid"}
#: list-valued options that take several files (paths may hold commas), the one exception to comma lists
FILE_LISTS = {"targets", "generated", "eval"}
#: commands with algorithm settings: those go in the "tuning" group
TUNED = {"correct": "samples", "train-cvae": "epochs", "train-policy": "envs", "benchmark-prediction": "gru_hidden"}
#: one spelling per concept: the option and the attribute it sets
CONCEPTS = {"--heldout": "heldout", "--classes": "classes", "--quiet": "quiet", "--out": "out", "--seed": "seed"}


def _commands() -> dict[str, argparse.ArgumentParser]:
    p = build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


COMMANDS = _commands()


def test_every_command_is_there():
    assert {"augment", "info", "scan", "convert", "show", "augment-ik", "humanoid", "train-cvae", "augment-cvae",
            "evaluate-generation", "correct", "render-sim", "train-policy", "benchmark-prediction"} <= set(COMMANDS)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_help_reads_as_one_tool(name):
    sp = COMMANDS[name]
    text = sp.format_help()
    assert "(default: None)" not in text and "(default: False)" not in text and "(default: [])" not in text
    assert "(default: (" not in text and "(default: [" not in text  # a Python repr where the help should say it
    for old in OLD_SPELLINGS:
        assert old not in text.replace(OLD_SPELLINGS[old], ""), f"{name} --help lists {old}"
    fmt = sp._get_formatter()
    for a in sp._actions:
        if a.required and a.option_strings:
            assert fmt._get_help_string(a) == (a.help or ""), f"{name} {a.option_strings[0]}: required, with a default"


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_one_name_per_concept_and_comma_lists(name):
    sp = COMMANDS[name]
    for a in sp._actions:
        if not a.option_strings:
            continue
        for flag, dest in CONCEPTS.items():
            if a.dest == dest:
                assert flag in a.option_strings, f"{name}: {a.option_strings} sets {dest}, spelled {flag} elsewhere"
            if flag in a.option_strings:
                assert a.dest == dest
        if a.nargs in ("+", "*"):
            assert a.dest in FILE_LISTS, f"{name} {a.option_strings[0]}: a list takes one comma-separated value"
        if a.dest == "classes":
            assert a.type is comma_list and a.nargs is None
    has_quiet = any("--quiet" in a.option_strings for a in sp._actions)
    assert has_quiet == (name not in NO_PROGRESS), f"{name}: --quiet {'missing' if not has_quiet else 'has nothing to do'}"


@pytest.mark.parametrize("name", sorted(TUNED))
def test_tuning_settings_come_after_the_users_options(name):
    sp = COMMANDS[name]
    groups = {g.title: g for g in sp._action_groups}
    assert "tuning" in groups, f"{name} has no tuning group"
    tuning = groups["tuning"]._group_actions
    assert TUNED[name] in {a.dest for a in tuning}
    order = [g.title for g in sp._action_groups if g._group_actions]
    assert order.index("tuning") > order.index("options")
    user = {a.dest for a in groups["options"]._group_actions}
    assert not user & {a.dest for a in tuning}


def test_old_spellings_still_parse_to_the_new_names():
    p = build_parser()
    a = p.parse_args(["evaluate-generation", "--data", "d", "--classes", "a,b", "--holdout", "tr", "--no-progress"])
    assert a.heldout == "tr" and a.classes == ["a", "b"] and a.quiet
    a = p.parse_args(["train-cvae", "--data", "d", "--classes", "a", "--out", "o", "--holdout", "tr",
                      "--heldout", "bd,mm"])
    assert a.heldout == ["tr", "bd", "mm"]
    a = p.parse_args(["correct", "x.amc", "--out", "o", "--no-progress"])
    assert a.quiet
    a = p.parse_args(["correct", "x.amc", "--out", "o", "-q"])
    assert a.quiet
    a = p.parse_args(["scan", "dir", "--classes", "kick, grab", "--heldout", "tr"])
    assert a.classes == ["kick", "grab"] and a.heldout == "tr"
    with pytest.raises(SystemExit):
        p.parse_args(["scan", "dir", "--classes", ","])
