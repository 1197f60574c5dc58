"""One registration pattern for schedules, tasks and backends: names bound to ``"module:attr"`` entry points.

Built-ins are always present; ``register(name, "module:attr")`` or ``@register(name)`` adds one, a
name clash is an error, an unknown name suggests the closest ("did you mean"). Installed packages
add plugins through Python entry points in the registry's group (e.g. ``morphgen.schedules``), as
gymnasium does for environments. An entry point is a string, so it is what travels to worker and
run processes: anything registered from an importable module is found there too.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from importlib import metadata
from typing import Any

from morphgen.core.checks import did_you_mean
from morphgen.errors import ConfigError, PluginError

_ALL: dict[str, Registry] = {}


def snapshot() -> dict[str, dict[str, str]]:
    """Every registry's entries beyond the built-ins, to hand to a run process."""
    return {kind: reg.user_entries() for kind, reg in _ALL.items()}


def adopt(entries: dict[str, dict[str, str]]) -> None:
    """In a run process: register what ``snapshot`` captured in the parent."""
    for kind, items in entries.items():
        _ALL[kind].adopt(items)


class Registry:
    """Names -> entry points for one kind of plugin (``kind``: "schedule", "task", "backend").

    ``check(name, obj)``, if given, runs once on each object as it is first loaded and raises
    PluginError if the object cannot be used as morphgen will use it (``check_call``). ``files``,
    (suffix, loader): an entry that is a file's path with that suffix (optionally ``#`` and more)
    is loaded by ``loader(entry)`` instead of imported (the task registry's body files).
    """

    def __init__(
        self,
        kind: str,
        group: str,
        builtins: dict[str, str],
        aliases: dict[str, str] | None = None,
        check: Callable[[str, Any], None] | None = None,
        files: tuple[str, Callable[[str], Any]] | None = None,
    ):
        _ALL[kind] = self
        self._check, self._checked = check, set()
        self._files = files
        self.kind, self.group = kind, group
        self._entries = dict(builtins)
        self._builtins = frozenset(builtins)
        self._aliases = dict(aliases or {})
        self._loaded: dict[str, Any] = {}
        self._plugins_read = False

    def register(self, name: str, target: str | Any | None = None, *aliases: str) -> Any:
        """Bind ``name`` (and ``aliases``) to ``target``: a ``"module:attr"`` string or the object itself;
        without ``target``, a decorator. ConfigError if the name is taken by another entry."""
        if target is None:

            def deco(obj: Any) -> Any:
                self.register(name, obj, *aliases)
                return obj

            return deco
        if not isinstance(target, str) and not hasattr(target, "__qualname__"):
            raise ConfigError(
                f"{self.kind} {name!r}: register {type(target).__name__} objects by their entry point, "
                "'module:attr' (only a class or function knows where it is defined)"
            )
        entry = target if isinstance(target, str) else f"{target.__module__}:{target.__qualname__}"
        if ":" not in entry and not self._is_file(entry):
            raise ConfigError(f"{self.kind} {name!r}: an entry point is 'module:attr', got {entry!r}")
        self._read_plugins()
        for key in (name, *aliases):
            taken = self._entries.get(self._aliases.get(key, key))
            if taken is not None and taken != entry:
                raise ConfigError(f"{self.kind} {key!r} is already registered (as {taken}); pick another name")
        self._entries[name] = entry
        self._checked.discard(name)
        for alias in aliases:
            self._aliases[alias] = name
        if not isinstance(target, str):
            self._loaded[name] = target
        return target

    def _is_file(self, entry: str) -> bool:
        return self._files is not None and entry.partition("#")[0].endswith(self._files[0])

    def _read_plugins(self) -> None:
        if self._plugins_read:
            return
        self._plugins_read = True
        for ep in metadata.entry_points(group=self.group):
            taken = self._entries.get(self._aliases.get(ep.name, ep.name))
            if taken is not None and taken != ep.value:
                self._plugins_read = False
                dist = f" (package {ep.dist.name})" if getattr(ep, "dist", None) else ""
                raise ConfigError(
                    f"entry point {ep.name!r} = {ep.value!r} in group {self.group}{dist}: that {self.kind} name "
                    f"is taken (by {taken}); the plugin must pick another name"
                )
            self._entries.setdefault(ep.name, ep.value)

    def names(self) -> tuple[str, ...]:
        """Registered names (built-ins first, aliases not included)."""
        self._read_plugins()
        return tuple(self._entries)

    def canonical(self, name: str) -> str:
        """The registered name for ``name`` or an alias; ConfigError with the closest names otherwise."""
        self._read_plugins()
        if not isinstance(name, str):
            raise ConfigError(f"a {self.kind} is named by a string, got {name!r}; allowed: {', '.join(self._entries)}")
        name = self._aliases.get(name, name)
        if name not in self._entries:
            choices = [*self._entries, *self._aliases]
            raise ConfigError(
                f"unknown {self.kind} {name!r}; allowed: {', '.join(choices)}{did_you_mean(name, choices)}"
            )
        return name

    def entry(self, name: str) -> str:
        """The entry point of ``name``: what a worker needs to find it."""
        return self._entries[self.canonical(name)]

    def describe(self, name: str) -> str:
        """``name`` as errors name a plugin: its kind, name and entry point."""
        return f"{self.kind} {name!r} ({self.entry(name)})"

    def load(self, name: str) -> Any:
        """The object ``name`` stands for (imported on first use)."""
        name = self.canonical(name)
        if name not in self._loaded:
            entry = self._entries[name]
            try:
                self._loaded[name] = self._files[1](entry) if self._is_file(entry) else load_entry(entry)
            except Exception as exc:  # a plugin's module may fail in any way; name it, in one line
                reason = f"{type(exc).__name__}: {exc}".splitlines()[0]
                raise PluginError(
                    f"{self.kind} {name!r}: its entry point {entry!r} cannot be loaded ({reason})"
                ) from None
        if self._check is not None and name not in self._checked:
            self._check(name, self._loaded[name])
            self._checked.add(name)
        return self._loaded[name]

    def user_entries(self) -> dict[str, str]:
        """Entries registered in this process beyond the built-ins (to hand to other processes)."""
        return {k: v for k, v in self._entries.items() if k not in self._builtins}

    def adopt(self, entries: dict[str, str]) -> None:
        """Register, in this process, entries another process registered (skipping those present)."""
        for name, entry in entries.items():
            if self._entries.get(name) != entry:
                self.register(name, entry)


def check_call(
    what: str, fn: Any, call: str, args: tuple = (), kwargs: dict[str, Any] | None = None, protocol: str = ""
) -> None:
    """PluginError if ``fn`` cannot take ``args`` and ``kwargs``, the call morphgen makes (``call``, as
    the error shows it); ``what`` names the plugin, ``protocol`` where the calls are described. A
    callable whose signature cannot be read (a builtin) passes."""
    see = f" (see {protocol})" if protocol else ""
    if not callable(fn):
        raise PluginError(f"{what} has no method {call}{see}")
    try:
        signature = inspect.signature(fn)
    except (TypeError, ValueError):
        return
    try:
        signature.bind(*args, **(kwargs or {}))
    except TypeError:
        raise PluginError(
            f"{what}: {call.split('(')[0]}{signature} cannot be called as {call}, as morphgen calls it{see}"
        ) from None


def check_methods(what: str, cls: Any, calls: dict[str, tuple[tuple, dict[str, Any], str]], protocol: str) -> None:
    """``check_call`` for each method of ``calls`` (name: (arguments after self, keywords, the call as
    the error shows it)) on class ``cls``."""
    for method, (args, kwargs, call) in calls.items():
        check_call(what, getattr(cls, method, None), call, (None, *args), kwargs, protocol=protocol)


def load_entry(entry: str) -> Any:
    """Import ``"module:attr"`` (attr may be dotted)."""
    module, _, attr = entry.partition(":")
    obj: Any = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj
