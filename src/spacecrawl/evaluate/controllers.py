"""The controller registry: every name `track`, `faults`, `validate` and `reproduce` accept.

An entry names its factory as "module:attribute", imported on first use, so that building the
CLI imports neither torch nor MuJoCo. A new controller is one class (a `Controller`,
control/interface.py) plus one line in CONTROLLERS, or a `register_controller` call at run time.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from spacecrawl.errors import SpacecrawlError

if TYPE_CHECKING:
    from spacecrawl.control.interface import Controller


@dataclass(frozen=True)
class ControllerEntry:
    name: str
    factory: str | Callable[..., "Controller"]  # "module:attribute", or the factory itself
    summary: str
    takes_policy: bool = False  # accepts policy=PATH (an exported policy)
    shipped: str | None = None  # "module:attribute" of the directory whose policy.pt it uses by default

    def make(self, **options) -> "Controller":
        fn = self.factory
        if isinstance(fn, str):
            fn = _resolve(fn)
        return fn(**options)

    def available(self) -> bool:
        """Whether it runs without options here: its shipped policy is installed (and torch with it)."""
        if self.shipped is None:
            return True
        try:
            return (Path(_resolve(self.shipped)) / "policy.pt").is_file()
        except ImportError:  # torch (the 'learn' extra) is not installed
            return False


def _resolve(ref: str):
    module, attr = ref.split(":")
    return getattr(importlib.import_module(module), attr)


_RL = "spacecrawl.learn.controller:SHIPPED_POLICY"
_RL_PAPER = "spacecrawl.learn.controller:SHIPPED_PAPER_POLICY"

CONTROLLERS: dict[str, ControllerEntry] = {e.name: e for e in (
    ControllerEntry("diffik", "spacecrawl.control.diffik:DiffIKController", "differential IK, joint position targets"),
    ControllerEntry("impedance", "spacecrawl.control.impedance:ImpedanceController",
                    "diff IK + joint impedance with model feed-forward"),
    ControllerEntry("rl-base", "spacecrawl.learn.controller:make_base_controller",
                    "the rl policy's base alone (zero residual): what the network adds", True, _RL),
    ControllerEntry("rl", "spacecrawl.learn.controller:make_policy_controller",
                    "the shipped residual policy on its base (or --policy PATH)", True, _RL),
    ControllerEntry("rl-paper", "spacecrawl.learn.controller:make_paper_controller",
                    "the paper's formulation: direct joint targets + thrust (or --policy PATH)", True, _RL_PAPER),
)}


def register_controller(name: str, factory: Callable[..., "Controller"], summary: str = "",
                        takes_policy: bool = False) -> None:
    """Make a controller available by name at run time (e.g. a test's replay)."""
    CONTROLLERS[name] = ControllerEntry(name, factory, summary, takes_policy)


def make_controller(name: str, **options) -> "Controller":
    """A fresh controller by name; `policy=PATH` for the ones that take a policy."""
    if name not in CONTROLLERS:
        raise SpacecrawlError(f"unknown controller '{name}' (available: {', '.join(sorted(CONTROLLERS))})")
    entry = CONTROLLERS[name]
    if options.get("policy") is not None and not entry.takes_policy:
        raise SpacecrawlError(f"--policy applies to --controller {', '.join(policy_controllers())}, not '{name}'")
    if not entry.takes_policy:
        options.pop("policy", None)
    return entry.make(**options)


def policy_controllers() -> list[str]:
    return [n for n, e in CONTROLLERS.items() if e.takes_policy]


def default_controllers() -> list[str]:
    """What `reproduce` compares: every registered controller that runs without options here."""
    return [n for n, e in CONTROLLERS.items() if e.available()]


def names_help() -> str:
    return "; ".join(f"{n}: {e.summary}" for n, e in CONTROLLERS.items())
