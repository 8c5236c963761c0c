"""Command-line options generated from a settings dataclass (`A2CConfig`, `ExperimentConfig`).

A field's type, default and ``metadata["help"]`` make its option, so a setting is written
once, in the library. The command line adds only what is its own: an option name where it
differs from the field's (``num_envs`` is ``--envs``) and bounds such as ``min=1``.

Typer reads a command's parameters from `inspect.signature`; `with_settings` gives the
command a signature with one ``Annotated[type, typer.Option(...)]`` parameter per field,
and the command receives them as keyword arguments.
"""

from __future__ import annotations

import dataclasses
import enum
import inspect
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any, TypeVar

import typer

Command = TypeVar("Command", bound=Callable[..., Any])


@dataclass(frozen=True)
class Opt:
    """How one field shows on the command line: its option name (default ``--field-name``),
    the values it may take, and further `typer.Option` arguments (``min=1``)."""

    name: str | None = None
    choices: tuple[str, ...] | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)


def help_of(config: type, name: str) -> str:
    """The help text of field ``name`` of the dataclass ``config``."""
    return next(f.metadata["help"] for f in dataclasses.fields(config) if f.name == name)


def opt(name: str | None = None, *, choices: Sequence[str] | None = None, **extra: Any) -> Opt:
    """`Opt` written as a call: ``opt("--envs", min=1)``."""
    return Opt(name, tuple(choices) if choices is not None else None, extra)


@dataclass(frozen=True)
class Settings:
    """The options of some fields of ``config``: ``fields`` (default all of them), with
    ``defaults``' values (default ``config()``), shown in help panel ``panel``."""

    config: type
    opts: Mapping[str, Opt] = field(default_factory=dict)
    fields: Sequence[str] | None = None
    defaults: Any = None
    panel: str | None = None

    @property
    def names(self) -> list[str]:
        """The fields that are options, in the dataclass's order."""
        every = [f.name for f in dataclasses.fields(self.config)]
        return every if self.fields is None else [n for n in every if n in self.fields]

    def parameters(self) -> list[inspect.Parameter]:
        """One keyword-only parameter per field, annotated for typer."""
        types = typing.get_type_hints(self.config)
        defaults = self.defaults if self.defaults is not None else self.config()
        parameters = []
        for name in self.names:
            spec = self.opts.get(name, Opt())
            kind = types[name]
            if spec.choices:  # typer shows an Enum's values as the choices
                kind = enum.Enum(name, {choice: choice for choice in spec.choices}, type=str)
            names = (spec.name,) if spec.name else ()  # typer derives --x/--no-x itself
            extra = {"rich_help_panel": self.panel, **spec.extra}
            option = typer.Option(*names, help=help_of(self.config, name), **extra)
            parameters.append(
                inspect.Parameter(
                    name,
                    inspect.Parameter.KEYWORD_ONLY,
                    default=getattr(defaults, name),
                    annotation=Annotated[kind, option],
                )
            )
        return parameters

    def values(self, given: Mapping[str, Any]) -> dict[str, Any]:
        """The values of this group's fields among a command's keyword arguments (a choice
        as its plain string)."""
        plain = {name: given[name] for name in self.names}
        return {k: v.value if isinstance(v, enum.Enum) else v for k, v in plain.items()}


def with_settings(*groups: Settings, after: str | None = None) -> Callable[[Command], Command]:
    """Give a command (which takes ``**settings``) the options of ``groups``: after its own
    parameter ``after``, or before its own parameters when None."""

    def decorate(command: Command) -> Command:
        own = [
            p
            for p in inspect.signature(command, eval_str=True).parameters.values()
            if p.kind is not inspect.Parameter.VAR_KEYWORD
        ]
        cut = 0 if after is None else [p.name for p in own].index(after) + 1
        generated = [p for group in groups for p in group.parameters()]
        keyword = [p.replace(kind=inspect.Parameter.KEYWORD_ONLY) for p in own]
        command.__signature__ = inspect.Signature([*keyword[:cut], *generated, *keyword[cut:]])
        return command

    return decorate
