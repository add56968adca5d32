"""Registries of the benchmark's plug-in kinds (methods, tasks, observation models and
simulation engines), and the plug-ins that add to them.

Built-ins and plug-ins are found the same way, by name. The built-ins are the modules of
`BUILT_INS`, imported on a registry's first lookup, with no install metadata. A plug-in is a
module that registers its objects when imported (``register_method(MyMethod())``); it is
found through

- the entry point groups ``tsmrpm_bench.methods``, ``tsmrpm_bench.tasks``,
  ``tsmrpm_bench.observations`` and ``tsmrpm_bench.engines`` of an installed distribution (an
  entry point naming a module, which registers on import, or an object to register), or
- a config's ``[run] plugins``: module names (``my_lab.methods``) or paths of Python files
  (relative to the config file), imported before the config's names are checked.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
import types
import warnings
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path
from typing import Generic, TypeVar

from tsmrpm_bench.errors import UserError

KINDS = ("method", "task", "observation", "engine")
ENTRY_POINT_GROUPS = {kind: f"tsmrpm_bench.{kind}s" for kind in KINDS}
# The modules that register the built-ins of each kind, in the order their names are listed.
BUILT_INS = {
    "method": ("tsmrpm_bench.methods", "tsmrpm_bench.cpd_methods", "tsmrpm_bench.overhand"),
    "task": ("tsmrpm_bench.paper", "tsmrpm_bench.loop", "tsmrpm_bench.overhand"),
    "observation": ("tsmrpm_bench.records", "tsmrpm_bench.camera"),
    "engine": ("tsmrpm_bench.engines",),
}

Item = TypeVar("Item")


class PluginError(UserError, ValueError):
    """A plug-in that cannot be loaded, or a name that no built-in or plug-in registers."""


class Registry(Generic[Item]):
    """Objects with a `name`, registered once each; lookups load the built-ins and the entry
    points first."""

    def __init__(self, kind: str):
        self.kind = kind
        self.items: dict[str, Item] = {}
        self._loaded = False

    def register(self, item: Item, replace: bool = False) -> Item:
        """Add `item` under `item.name`; another object of the same name is an error unless
        `replace`. The same plug-in imported twice (by module name and by file, say) registers
        objects alike in class name and fields: that is no conflict."""
        name = getattr(item, "name", None)
        if not isinstance(name, str) or not name:
            raise PluginError(f"A {self.kind} needs a non-empty string `name`, got {name!r}.")
        known = self.items.get(name)
        if known is not None and not replace and repr(known) != repr(item):
            raise PluginError(f"A {self.kind} named {name!r} is already registered.")
        self.items[name] = item
        return item

    def get(self, name: str) -> Item:
        """The object registered as `name`; PluginError listing the names if there is none."""
        self._load()
        if name not in self.items:
            raise PluginError(
                f"Unknown {self.kind} {name!r}; known: {', '.join(self.names())} (a plug-in "
                "adds more: see [run] plugins)."
            )
        return self.items[name]

    def names(self) -> list[str]:
        self._load()
        return sorted(self.items)

    def _load(self) -> None:
        if self._loaded:
            return
        self._loaded = True
        for module in BUILT_INS[self.kind]:
            importlib.import_module(module)
        for entry_point in metadata.entry_points(group=ENTRY_POINT_GROUPS[self.kind]):
            try:
                loaded = entry_point.load()
            except Exception as error:  # noqa: BLE001 - named, not swallowed
                raise PluginError(
                    f"Entry point {entry_point.name!r} of group {entry_point.group} "
                    f"({entry_point.value}) failed to load: {error}"
                ) from error
            if not isinstance(loaded, types.ModuleType):  # a module registers on import
                self.register(loaded)


def load_plugins(plugins: Iterable[str], base: Path | None = None) -> None:
    """Import each plug-in: a module name, or a path of a Python file (relative to `base`).
    Importing one twice does nothing; a failing one raises PluginError naming it."""
    for plugin in plugins:
        try:
            if plugin.endswith(".py"):
                _import_file((base or Path.cwd()) / plugin)
            else:
                importlib.import_module(plugin)
        except PluginError:
            raise
        except Exception as error:  # noqa: BLE001 - named, not swallowed
            raise PluginError(f"Plug-in {plugin!r} failed to load: {error}") from error


def _import_file(path: Path) -> None:
    path = path.resolve()
    if not path.is_file():
        raise PluginError(f"Plug-in file {path} does not exist.")
    digest = hashlib.sha1(str(path).encode()).hexdigest()[:10]
    name = f"tsmrpm_bench_plugin_{path.stem}_{digest}"
    if name in sys.modules:
        return
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise PluginError(f"Plug-in file {path} cannot be imported as a module.")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise


# (class, hook) pairs already warned of: a plug-in's missing hook is said once per process.
_WARNED: set[tuple[type, str]] = set()


def hook(item: object, name: str, defaults: type):
    """`item`'s hook `name`, as its kind's protocol declares it. A plug-in written before the
    hook was declared (in version 0.7) may lack it: it then gets the default of `defaults`
    (the kind's base class), with a DeprecationWarning naming that base, until version 0.8
    requires it."""
    try:
        return getattr(item, name)
    except AttributeError:
        pass
    kind = item if isinstance(item, type) else type(item)
    if (kind, name) not in _WARNED:
        _WARNED.add((kind, name))
        warnings.warn(
            f"{kind.__qualname__} lacks the hook `{name}`, which version 0.7 declares: subclass "
            f"{defaults.__module__}.{defaults.__qualname__}, or declare it; until version 0.8 "
            "its default is used.",
            DeprecationWarning,
            stacklevel=3,
        )
    default = getattr(defaults, name)
    return types.MethodType(default, item) if isinstance(default, types.FunctionType) else default
