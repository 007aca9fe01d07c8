"""The ``physaug`` command line.

Each subcommand lives in its own module under :mod:`physaug.commands` and
exposes ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.
Modules are discovered automatically; they must import nothing heavy at module
level (numpy, torch, mujoco are imported inside ``run``) so that
``physaug --help`` stays instant.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys

from physaug import __version__


#: the optional dependencies, by the top-level module a command imports, and the extra that brings each
EXTRAS = {"torch": "learn", "tensorboard": "learn", "stable_baselines3": "learn", "ray": "dist"}


def missing_dependency_line(e: ModuleNotFoundError) -> str | None:
    """The one line for a missing dependency: the ``pip install`` that brings it (None: not a dependency)."""
    root = (e.name or "").split(".")[0]
    if root in EXTRAS:
        return f"this needs {root}, which is not installed: pip install 'physaug[{EXTRAS[root]}]'"
    if root in ("mujoco", "gymnasium", "numpy", "scipy", "matplotlib", "imageio", "tqdm", "ezc3d", "numba", "PIL"):
        return f"{root} is not installed (a dependency of physaug): pip install physaug"
    return None


class _Unavailable:
    """A command whose module failed to import: it keeps its name, and running it prints why."""

    def __init__(self, name: str, error: Exception):
        self.NAME, self.HELP, self.ORDER = name.replace("_", "-"), f"(unavailable: {error})", 1000
        self._error = error

    def add_arguments(self, p: argparse.ArgumentParser) -> None:
        p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)

    def run(self, args: argparse.Namespace) -> int:
        from physaug.errors import PhysaugError

        e = self._error
        if isinstance(e, ModuleNotFoundError) and missing_dependency_line(e):
            raise e
        raise PhysaugError(f"the command could not be loaded ({type(e).__name__}: {e})")


def _command_modules():
    import physaug.commands as pkg

    mods = []
    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        try:
            mod = importlib.import_module(f"physaug.commands.{info.name}")
        except Exception as e:  # one broken command must not take the others down, nor vanish from the list
            logging.getLogger("physaug.cli").debug("command module %s failed to import: %s", info.name, e)
            mods.append(_Unavailable(info.name, e))
            continue
        if hasattr(mod, "NAME") and hasattr(mod, "run"):
            mods.append(mod)
    return sorted(mods, key=lambda m: getattr(m, "ORDER", 100))


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Defaults where they say something (not "(default: None)" nor on required options or flags), and one
    name per option: the old spellings (:data:`physaug.commands.OLD_SPELLINGS`) stay accepted but unlisted."""

    def _get_help_string(self, action: argparse.Action) -> str:
        h = action.help or ""
        d = action.default
        if action.required or d is None or d is False or d == [] or d == argparse.SUPPRESS or "default" in h:
            return h
        return super()._get_help_string(action)

    def _format_action_invocation(self, action: argparse.Action) -> str:
        from physaug.commands import OLD_SPELLINGS

        shown = [s for s in action.option_strings if s not in OLD_SPELLINGS]
        if len(shown) == len(action.option_strings):
            return super()._format_action_invocation(action)
        saved = action.option_strings
        action.option_strings = shown
        try:
            return super()._format_action_invocation(action)
        finally:
            action.option_strings = saved


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="physaug",
        description="Grow a small motion-capture dataset into a large, class-true, physically plausible one "
                    "(IK and CVAE augmentation, MuJoCo physics correction, motion-prediction benchmark).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Run 'physaug COMMAND --help' for the options of a command.\n\n"
               "Environment: PHYSAUG_PORTABLE_NUMERICS=1 holds torch's MKL and oneDNN kernels to AVX2, so that a\n"
               "seed trains the same network on AVX2 and AVX-512 CPUs (checked: CVAE, PPO, GRU predictor), at AVX2\n"
               "speed (docs/pipeline.md).\n\n"
               "Exit status: 0 success; 1 an error, or a batch command (augment-ik, augment-cvae, correct) none of\n"
               "whose items succeeded; 3 a batch command some of whose items failed or were rejected (its last\n"
               "line gives the counts); 2 a usage error; 130 interrupted.",
    )
    p.add_argument("--version", action="version", version=f"physaug {__version__}")
    p.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for mod in _command_modules():
        sp = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                            formatter_class=HelpFormatter)
        mod.add_arguments(sp)
        sp.set_defaults(_run=mod.run)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # PyOpenGL's notes when MuJoCo loads its EGL backend
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    from physaug.errors import PhysaugError

    try:
        return int(args._run(args) or 0)
    except PhysaugError as e:
        print(f"physaug {args.command}: error: {e}", file=sys.stderr)
        return 1
    except ModuleNotFoundError as e:
        line = missing_dependency_line(e)
        if line is None:
            raise
        print(f"physaug {args.command}: error: {line}", file=sys.stderr)
        return 1
    except OSError as e:  # a system fault (permissions, a file where a folder should be, a full disk): one line
        from physaug.io.batch import os_error_line

        print(f"physaug {args.command}: error: {os_error_line(e)}", file=sys.stderr)
        return 1
    except MemoryError:
        print(f"physaug {args.command}: error: out of memory (an input whose header asks for too much?)",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"physaug {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
