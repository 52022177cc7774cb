"""The core stays light: importing it never pulls in torch, MuJoCo, Ray or a model client."""

import subprocess
import sys

CORE = ["unograsp", "unograsp.scene", "unograsp.obstruction", "unograsp.query", "unograsp.traces",
        "unograsp.evaluation.metrics", "unograsp.evaluation.evaluate", "unograsp.cli"]
HEAVY = ["torch", "mujoco", "ray", "transformers", "vllm", "openai", "google.genai", "datasets"]


def test_core_imports_no_heavy_backend():
    code = (
        "import importlib, sys\n"
        f"for m in {CORE!r}: importlib.import_module(m)\n"
        f"print([m for m in {HEAVY!r} if m in sys.modules])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


# (module, what importing it may bring of unograsp): the modules every layer may use import nothing of ours
FLOOR_MODULES = [
    ("unograsp.difficulty", {"unograsp", "unograsp.difficulty"}),  # the four levels and their rule
    ("unograsp.degrees", {"unograsp", "unograsp.degrees"}),  # the severity words of one obstruction
    ("unograsp.evaluation.metrics", {"unograsp", "unograsp.evaluation", "unograsp.evaluation.metrics"}),
]


def test_floor_modules_import_nothing_of_the_project():
    for module, allowed in FLOOR_MODULES:
        code = (f"import sys, {module}\n"
                "print(sorted(m for m in sys.modules if m.startswith('unograsp')))\n")
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
        assert set(eval(out)) <= allowed, module


def _import_graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports anywhere in its text (top level or inside functions)."""
    import ast
    from pathlib import Path

    src = Path(__file__).resolve().parents[2] / "src"
    paths = {".".join(p.relative_to(src).with_suffix("").parts).removesuffix(".__init__"): p
             for p in (src / "unograsp").rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in paths}
    for mod, path in paths.items():
        pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = pkg.split(".")[:len(pkg.split(".")) - node.level + 1]
                    base = ".".join(parts + ([node.module] if node.module else []))
                names = [base, *(f"{base}.{a.name}" for a in node.names)]
            else:
                continue
            graph[mod].update(n for n in names if n in paths and n != mod)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected parts of more than one node (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = []
            while not part or part[-1] != v:
                part.append(stack.pop())
                on.discard(part[-1])
            if len(part) > 1:
                out.append(sorted(part))

    for v in list(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_between_files_or_folders():
    graph = _import_graph()
    assert _cycles(graph) == []  # files
    folder = lambda m: m.split(".")[1] if m.count(".") else m  # noqa: E731 - unograsp.builder.build -> builder
    folders: dict[str, set[str]] = {}
    for mod, deps in graph.items():
        folders.setdefault(folder(mod), set()).update(folder(d) for d in deps if folder(d) != folder(mod))
    assert _cycles(folders) == []  # e.g. builder -> unobench -> sources -> builder


# ------------------------------------------------------------------ one CLI convention

def _imports_of(path) -> set[str]:
    """Every module name an ``import`` or ``from`` line in the file names (top level or inside functions)."""
    import ast

    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.add(node.module)
    return out


def test_only_the_commands_and_the_dispatcher_parse_flags():
    from pathlib import Path

    src = Path(__file__).resolve().parents[2] / "src" / "unograsp"
    # `python -m` scripts are command lines of their own (their argv is their interface): argparse is theirs.
    scripts = {src / "train" / "smoke.py"}
    top = {src / "cli.py"} | set((src / "commands").rglob("*.py")) | scripts
    library = sorted(p for p in src.rglob("*.py") if p not in top)
    assert len(library) > 50  # the scan sees the package (a wrong root would pass with nothing)
    flags = [str(p.relative_to(src)) for p in library if any(m.split(".")[0] == "argparse" for m in _imports_of(p))]
    assert flags == []  # a library module takes typed values; its flags belong in unograsp/commands/
    # The commands are the top floor: nothing in the library imports them.
    up = [str(p.relative_to(src)) for p in library if any(m.startswith("unograsp.commands") for m in _imports_of(p))]
    assert up == []


def test_every_command_is_a_module_of_the_commands_package():
    import importlib

    from unograsp import cli

    assert len(cli.COMMANDS) == 10
    for name, (module_name, _) in cli.COMMANDS.items():
        assert module_name.startswith("unograsp.commands."), name  # one home for every subcommand
        module = importlib.import_module(module_name)
        assert callable(getattr(module, "add_arguments", None)) and callable(getattr(module, "run", None)), name
