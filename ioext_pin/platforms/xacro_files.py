"""``.urdf.xacro`` files expanded as they are, by ROS's own ``xacro`` (the PyPI package), in a
sandbox.

xacro evaluates ``${...}`` with Python's ``eval`` (behind a name filter that format strings and
``vars`` get around) and ``$(eval ...)`` with Python's full builtins; ``$(env ...)`` reads the
environment and ``<xacro:include>`` any file. A platform file may come from someone else, so the
expansion runs in a child Python process (isolated mode, empty environment, CPU, memory and
file-size limits, a wall-clock timeout) and, inside it, xacro is narrowed to macro expansion:

- every ``${...}`` expression is parsed and accepted only when it is arithmetic, comparison,
  logic, literals, subscripts and calls of names (properties, xacro's math and list builtins);
  attribute access only as ``math.NAME``, ``python.NAME`` or ``xacro.arg``; no name or
  attribute starting with ``_``; never ``vars``, ``type``, ``load_yaml`` or ``abs_filename``;
- ``$(eval ...)`` and ``$(env NAME)`` are refused (pass values with ``xacro_args``);
  ``$(optenv NAME default)`` is its default;
- ``$(find PKG)`` resolves only to a folder beside the file (an ancestor folder named ``PKG``
  holding a ``package.xml``, or ``PKG/`` under an ancestor) or under the installed robot
  descriptions (:func:`~ioext_pin.platforms.files.package_dirs`);
- ``<xacro:include>`` reads only regular files under the file's package folder (its nearest
  ancestor holding a ``package.xml``, else its own folder) or a ``$(find)`` folder.
"""

from __future__ import annotations

import ast
import json
import resource
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ioext_pin.errors import PlatformError

__all__ = ["XACRO_SUFFIXES", "is_xacro", "expand_xacro", "check_expression", "XACRO_TIMEOUT_S"]

XACRO_SUFFIXES = (".xacro",)
#: Wall-clock bound of one expansion (s); the child's CPU time is bounded by the same figure.
XACRO_TIMEOUT_S = 20
_MEMORY_BYTES = 2 * 2**30
_OUTPUT_BYTES = 64 * 2**20
_NAMESPACES = {
    "math": None,  # every public name of math
    "python": {"list", "dict", "map", "len", "str", "float", "int", "bool", "min", "max", "round",
               "abs", "all", "any", "divmod", "enumerate", "filter", "frozenset", "ord", "repr",
               "reversed", "slice", "set", "sum", "tuple", "zip", "sorted", "range"},
    "xacro": {"arg"},
}
_FORBIDDEN_NAMES = {"vars", "type", "load_yaml", "abs_filename", "dotify", "isinstance",
                    "issubclass", "hash", "complex", "getattr", "setattr", "delattr", "eval",
                    "exec", "compile", "open", "globals", "locals", "dir", "breakpoint", "input"}
_NODES = (ast.Expression, ast.Constant, ast.Name, ast.Load, ast.BinOp, ast.UnaryOp, ast.BoolOp,
          ast.Compare, ast.IfExp, ast.Call, ast.Attribute, ast.Subscript, ast.Slice, ast.Tuple,
          ast.List, ast.keyword, ast.operator, ast.unaryop, ast.boolop, ast.cmpop)


def is_xacro(path: Path) -> bool:
    """Whether ``path`` names a xacro file (``.xacro``, e.g. ``robot.urdf.xacro``)."""
    return path.suffix in XACRO_SUFFIXES


def check_expression(text: str) -> str | None:
    """Why the xacro expression ``text`` (inside ``${...}``) is refused, or ``None`` when it is
    plain arithmetic on properties (see the module docstring)."""
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        return f"not an expression ({exc.msg})"
    for node in ast.walk(tree):
        if not isinstance(node, _NODES):
            return f"{type(node).__name__} is not accepted in an expression"
        if isinstance(node, ast.Name) and (node.id.startswith("_") or node.id in _FORBIDDEN_NAMES):
            return f"name '{node.id}' is not accepted"
        if isinstance(node, ast.Attribute):
            if not isinstance(node.value, ast.Name) or node.value.id not in _NAMESPACES:
                return f"attribute '.{node.attr}' is accepted only on math, python or xacro"
            allowed = _NAMESPACES[node.value.id]
            if node.attr.startswith("_") or (allowed is not None and node.attr not in allowed):
                return f"'{node.value.id}.{node.attr}' is not accepted"
    return None


def _limits() -> None:  # runs in the child before exec
    resource.setrlimit(resource.RLIMIT_CPU, (XACRO_TIMEOUT_S, XACRO_TIMEOUT_S))
    resource.setrlimit(resource.RLIMIT_AS, (_MEMORY_BYTES, _MEMORY_BYTES))
    resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def expand_xacro(path: Path, args: Mapping[str, Any]) -> str:
    """The URDF text of the xacro file ``path`` expanded with the arguments ``args``
    (``name = value``; numbers and booleans written as xacro reads them).

    Raises
    ------
    PlatformError
        One line: xacro's own message (unknown macro, missing argument, bad XML), a refused
        expression, include or substitution, or a time, memory or output bound exceeded.
    """
    mappings = {}
    for name, value in args.items():
        if isinstance(value, bool):
            mappings[str(name)] = "true" if value else "false"
        elif isinstance(value, (int, float, str)):
            mappings[str(name)] = str(value)
        else:
            raise PlatformError(path, f"xacro_args.{name} must be a string, number or boolean")
    request = json.dumps({"file": str(path), "args": mappings,
                          "package_dirs": list(_package_dirs())})
    try:
        done = subprocess.run(
            [sys.executable, "-I", "-B", "-m", "ioext_pin.platforms._xacro_child"],
            input=request.encode(), capture_output=True, timeout=XACRO_TIMEOUT_S,
            env={"LANG": "C.UTF-8"}, cwd=path.parent, preexec_fn=_limits, check=False)
    except subprocess.TimeoutExpired:
        raise PlatformError(path, f"xacro expansion took longer than {XACRO_TIMEOUT_S} s") from None
    if len(done.stdout) > _OUTPUT_BYTES:
        raise PlatformError(path, "xacro expansion is larger than 64 MiB")
    try:
        answer = json.loads(done.stdout.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        tail = done.stderr.decode("utf-8", "replace").strip().splitlines()
        why = tail[-1] if tail else f"exit status {done.returncode}"
        if done.returncode < 0:
            why = f"stopped by signal {-done.returncode} (CPU or memory bound)"
        raise PlatformError(path, f"xacro expansion failed: {why[:300]}") from None
    if "error" in answer:
        raise PlatformError(path, f"xacro: {answer['error']}")
    return str(answer["urdf"])


def _package_dirs() -> tuple[str, ...]:
    from ioext_pin.platforms.files import package_dirs

    return package_dirs()


def _is_under(path: Path, roots: list[Path]) -> bool:
    return any(path == root or root in path.parents for root in roots)


def package_root(path: Path) -> Path:
    """The folder a xacro file's includes may read: its nearest ancestor with a
    ``package.xml``, else its own folder."""
    for folder in path.parents:
        if (folder / "package.xml").is_file():
            return folder
    return path.parent


def find_package(pkg: str, path: Path, package_dirs: list[str]) -> Path | None:
    """The folder ``$(find pkg)`` names for the xacro file ``path`` (module docstring)."""
    if not pkg or "/" in pkg or pkg.startswith("."):
        return None
    for folder in path.parents:
        if folder.name == pkg and (folder / "package.xml").is_file():
            return folder
        if (folder / pkg / "package.xml").is_file():
            return folder / pkg
    for share in package_dirs:
        candidate = Path(share) / pkg
        if candidate.is_dir():
            return candidate
    return None


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return (text or type(exc).__name__)[:300]


def child_main() -> None:
    """The sandboxed expansion (``python -I -m ioext_pin.platforms._xacro_child``): request on
    stdin, ``{"urdf": text}`` or ``{"error": line}`` on stdout."""
    import contextlib
    import io

    request = json.loads(sys.stdin.read())
    path = Path(request["file"]).resolve()
    package_dirs = [str(d) for d in request["package_dirs"]]
    roots = [package_root(path)]
    try:
        import xacro
        from xacro import substitution_args
    except ImportError:
        print(json.dumps({"error": "the xacro package is not installed (pip install xacro)"}))
        return

    original_eval = xacro.safe_eval

    def checked_eval(expr: str, globals: dict, locals: Any = None) -> Any:
        problem = check_expression(expr)
        if problem is not None:
            raise xacro.XacroException(f"expression ${{{expr.strip()}}} refused: {problem}")
        return original_eval(expr, globals, locals)

    def refuse_eval(s: str, context: Any) -> str:
        raise substitution_args.SubstitutionException(
            "$(eval ...) is not accepted (it runs Python); write ${...}")

    def refuse_env(name: str) -> str:
        raise substitution_args.SubstitutionException(
            f"$(env {name}) is not accepted: pass the value in xacro_args")

    def optenv_default(name: str, default: str = "") -> str:
        return default

    def find(pkg: str) -> str:
        folder = find_package(pkg, path, package_dirs)
        if folder is None:
            raise substitution_args.SubstitutionException(
                f"$(find {pkg}): no package '{pkg}' beside the file (an ancestor folder "
                f"'{pkg}' with a package.xml, or '{pkg}/package.xml' under one)")
        roots.append(folder.resolve())
        return str(folder)

    original_includes = xacro.get_include_files

    def include_files(filename_spec: str, symbols: Any) -> Any:
        for name in original_includes(filename_spec, symbols):
            target = Path(name)
            resolved = target.resolve()
            if target.is_symlink() or not resolved.is_file() or not _is_under(resolved, roots):
                raise xacro.XacroException(
                    f"include '{name}' refused: only regular files under {roots[0]} or a "
                    "$(find) package are read")
            yield name

    xacro.safe_eval = checked_eval
    substitution_args._eval = refuse_eval
    substitution_args._eval_env = refuse_env
    substitution_args._eval_optenv = optenv_default
    substitution_args._eval_find = find
    substitution_args._eval_dict.update(env=refuse_env, optenv=optenv_default, find=find)
    xacro.get_include_files = include_files
    noise = io.StringIO()
    try:
        with contextlib.redirect_stdout(noise), contextlib.redirect_stderr(noise):
            doc = xacro.process_file(str(path), mappings=dict(request["args"]))
            text = doc.toprettyxml(indent="  ")
    except (Exception, RecursionError) as exc:  # xacro raises its own and Python's errors
        print(json.dumps({"error": _one_line(exc)}))
        return
    print(json.dumps({"urdf": text}))
