"""Library error messages name parameters; only the command line speaks of flags.

A message raised by the library reads ``scale must be ...`` or ``(by=material)``, so that it
is right for a Python user; :func:`clogkit.cli.main.as_flag` shows each name as the running
command's flag (``--scale``, ``(--by material)``, a switch ``allow_auxetic=True`` as
``--allow-auxetic``). See docs/architecture.md, "errors a user sees".
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "clogkit"

#: A command-line flag inside message text: ``--name`` not preceded by a word character.
FLAG = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")


def _raise_texts(path: Path) -> list[tuple[int, str]]:
    """The string pieces of every ``raise`` statement of a module, with line numbers."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    texts = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) and node.exc is not None:
            for part in ast.walk(node.exc):
                if isinstance(part, ast.Constant) and isinstance(part.value, str):
                    texts.append((part.lineno, part.value))
    return texts


def _flags_in(path: Path) -> list[str]:
    return [
        f"{path.relative_to(SRC)}:{line}: {hit}"
        for line, text in _raise_texts(path)
        for hit in FLAG.findall(text)
    ]


LIBRARY = [p for p in sorted(SRC.rglob("*.py")) if "cli" not in p.relative_to(SRC).parts]


def test_library_messages_name_no_flags():
    offenders = [hit for path in LIBRARY for hit in _flags_in(path)]
    assert not offenders, f"library messages naming CLI flags: {offenders}"


def test_the_flag_check_sees_a_flag_in_a_message(tmp_path):
    planted = tmp_path / "planted.py"
    planted.write_text(
        "def f(x):\n"
        "    raise ValueError(f'{x}: give it (--spring-constant N/m)')\n"
        "def g():\n"
        "    raise ValueError('x=1 -- no flag', 'a-b --c')\n",
        encoding="utf-8",
    )
    hits = [hit for _, text in _raise_texts(planted) for hit in FLAG.findall(text)]
    assert hits == ["--spring-constant", "--c"]


@pytest.mark.parametrize(
    ("message", "shown"),
    [
        ("scale must be > 0", "--scale must be > 0"),
        ("x.csv: choose one (step=NAME_OR_INDEX)", "x.csv: choose one (--step NAME_OR_INDEX)"),
        (
            "give strain_convention=signed|magnitudes, or allow_auxetic=True if so",
            "give --strain-convention signed|magnitudes, or --allow-auxetic if so",
        ),
        ("give it (spring_constant=K, in N/m)", "give it (--spring-constant K, in N/m)"),
        ("unknown=3 stays", "unknown=3 stays"),
    ],
)
def test_as_flag_shows_parameters_as_the_commands_flags(message, shown):
    import click

    from clogkit.cli.main import as_flag

    command = click.Command(
        "demo",
        params=[
            click.Option(["--scale"]),
            click.Option(["--step"]),
            click.Option(["--strain-convention"]),
            click.Option(["--allow-auxetic"], is_flag=True),
            click.Option(["--spring-constant"], type=float),
        ],
    )
    assert as_flag(message, command) == shown
