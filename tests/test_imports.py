"""The package's import graph has no circle (module-level and function-level imports alike)."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

import sphflume

PACKAGE = Path(sphflume.__file__).parent


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def import_graph() -> dict[str, set[str]]:
    """module -> the package's modules it imports anywhere in its source."""
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        edges: set[str] = set()
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:  # relative import
                    base = name if is_pkg else name.rsplit(".", 1)[0]
                    for _ in range(node.level - 1):
                        base = base.rsplit(".", 1)[0]
                    mod = f"{base}.{node.module}" if node.module else base
                else:
                    mod = node.module or ""
                # `from pkg import sub` imports the submodule; `from pkg import name` the package
                targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in modules else mod
                           for a in node.names]
            else:
                continue
            for t in targets:
                while t and t not in modules:
                    t = t.rpartition(".")[0]
                if t and t != name and not name.startswith(t + "."):
                    edges.add(t)
        graph[name] = edges
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return [*stack[stack.index(m):], m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def test_the_graph_sees_the_package() -> None:
    graph = import_graph()
    assert {"sphflume.cli", "sphflume.runner", "sphflume.output.hdf5"} <= set(graph)
    assert "sphflume.runner" in graph["sphflume.cli"]
    assert "sphflume.output.hdf5" in graph["sphflume.output"]


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_no_import_cycle() -> None:
    cycle = _cycle(import_graph())
    assert cycle is None, " -> ".join(cycle or [])


def test_only_the_cli_knows_argparse_and_exit_codes() -> None:
    for name, path in _modules().items():
        if name == "sphflume.cli":
            continue
        text = path.read_text()
        assert "import argparse" not in text, name
        assert "EXIT_" not in text, name


def test_no_path_outside_the_repository_is_named() -> None:
    """Code and tests name no machine path: the data they read is in the tree."""
    roots = ("/work", "/home", "/root", "/opt", "/mnt", "/srv", "/data")
    tests = Path(__file__).parent
    for path in [*PACKAGE.rglob("*.py"), *tests.rglob("*.py")]:
        if path.resolve() == Path(__file__).resolve():
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                assert not node.value.startswith(roots), (path.name, node.value)


def test_validation_data_is_carried_by_the_package() -> None:
    from sphflume import dambreak

    assert dambreak.VALIDATION_DIR.resolve().is_relative_to(PACKAGE.resolve())
    for series in dambreak.MARTIN_MOYCE_FILES:
        T, Z = dambreak.load_martin_moyce(series)
        assert len(T) >= 5 and np.all(np.diff(T) >= 0)
        # the front starts at the column's width and runs out: Z/a from about 1 to over 3
        assert 0.99 <= Z.min() <= 1.3 and Z.max() > 3.0


def _wait_env(**env) -> tuple[str | None, str | None, str]:
    """OMP_WAIT_POLICY, GOMP_SPINCOUNT and the run summary's `waits:` text after `import
    sphflume` in a fresh interpreter."""
    base = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    code = ("import os, sphflume, sphflume.runner as r; print(os.environ.get('OMP_WAIT_POLICY'),"
            " os.environ.get('GOMP_SPINCOUNT')); print(r.wait_policy())")
    out = subprocess.run([sys.executable, "-c", code], env={**base, **env}, check=True,
                         capture_output=True, text=True).stdout.splitlines()
    policy, spin = (None if v == "None" else v for v in out[0].split())
    return policy, spin, out[1]


def test_the_package_sets_the_engines_wait_unless_the_user_set_one():
    # Threads spin 3000 times, then sleep (README, Step cost); the runtime reads both at load,
    # and a run's summary prints them.
    assert _wait_env() == ("PASSIVE", "3000", "OMP_WAIT_POLICY=PASSIVE, GOMP_SPINCOUNT=3000")
    # A policy set by the user is not overridden by a spin count (which would win over it).
    assert _wait_env(OMP_WAIT_POLICY="ACTIVE") == ("ACTIVE", None, "OMP_WAIT_POLICY=ACTIVE")
    assert _wait_env(GOMP_SPINCOUNT="0")[:2] == ("PASSIVE", "0")
