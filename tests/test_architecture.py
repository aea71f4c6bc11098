"""The house rules, kept by tests so that they hold after the next feature too (docs/architecture
in the README): imports point one way, files stay readable, the policy class stays small, and
what is defined once is not written again."""

import ast
import dataclasses
import inspect
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = {"lerobot_particle": REPO / "lerobot_particle", "gym_pour": REPO / "envs" / "gym_pour"}
MAX_FILE_LINES = 500
MAX_POLICY_CLASS_LINES = 250


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg, root in PACKAGES.items():
        for path in root.rglob("*.py"):
            parts = [pkg, *path.relative_to(root).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = path
    return mods


def _imported(module: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """Every module of ours that ``module`` imports anywhere in its body (function-level imports
    too), with the packages Python executes on the way; its own ancestor packages excepted (they
    are always loaded before it)."""
    is_package = path.name == "__init__.py"
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module
            names = [prefix] + [f"{prefix}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            for i in range(1, len(parts) + 1):
                candidate = ".".join(parts[:i])
                if candidate in mods and candidate != module and not module.startswith(candidate + "."):
                    found.add(candidate)
    return found


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_packages_have_no_import_cycles():
    mods = _modules()
    graph = {m: _imported(m, p, mods) for m, p in mods.items()}
    assert _cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_layers_import_downwards_only():
    """geometry < planning < data < policy < the edges (evaluation, sim, baseline, cli); gym_pour alone."""
    mods = _modules()
    shared = {"lerobot_particle.errors", "lerobot_particle.provenance"}  # shallow: import nothing of ours
    below = {
        "lerobot_particle.geometry": {"lerobot_particle.geometry", *shared},
        "lerobot_particle.planning": {"lerobot_particle.geometry", "lerobot_particle.planning", *shared},
        "lerobot_particle.data": {"lerobot_particle.geometry", "lerobot_particle.data", *shared},
        "lerobot_particle.errors": set(),
        "lerobot_particle.provenance": set(),
    }
    bad = []
    for module, path in mods.items():
        for layer, allowed in below.items():
            if module == layer or module.startswith(layer + "."):
                for dep in _imported(module, path, mods):
                    if dep.startswith("lerobot_particle") and not any(dep == a or dep.startswith(a + ".") for a in allowed) \
                            and dep != "lerobot_particle":
                        bad.append(f"{module} -> {dep}")
        if module.startswith("gym_pour"):
            bad += [f"{module} -> {dep}" for dep in _imported(module, path, mods) if dep.startswith("lerobot_particle")]
    assert bad == []


@pytest.mark.parametrize("package", sorted(PACKAGES))
def test_no_file_is_over_500_lines(package):
    long = {str(p.relative_to(REPO)): n for p in PACKAGES[package].rglob("*.py")
            if (n := len(p.read_text().splitlines())) > MAX_FILE_LINES}
    assert long == {}


def test_the_policy_class_stays_small():
    path = REPO / "lerobot_particle" / "policy" / "modeling_particle.py"
    cls = next(n for n in ast.parse(path.read_text()).body
               if isinstance(n, ast.ClassDef) and n.name == "ParticleDiffusionPolicy")
    assert cls.end_lineno - cls.lineno + 1 <= MAX_POLICY_CLASS_LINES


def test_the_planner_fields_are_defined_once():
    """The policy config inherits PlannerConfig's fields: none is declared (or defaulted) again."""
    from lerobot_particle.planning import PlannerConfig
    from lerobot_particle.policy import ParticleDiffusionConfig

    planner_fields = {f.name for f in dataclasses.fields(PlannerConfig)}
    assert issubclass(ParticleDiffusionConfig, PlannerConfig)
    assert planner_fields & set(inspect.get_annotations(ParticleDiffusionConfig)) == set()
    config, planner = ParticleDiffusionConfig(device="cpu"), PlannerConfig()
    assert {f: getattr(config, f) for f in planner_fields} == {f: getattr(planner, f) for f in planner_fields}
    source = (REPO / "lerobot_particle" / "policy" / "configuration_particle.py").read_text()
    assert "PlannerConfig()" not in source


def test_the_arms_are_the_same_everywhere():
    """The evaluation's arms, the planner's descriptions and gym_pour's robots and tasks name the same arms."""
    from gym_pour.robots import ROBOTS
    from gym_pour.tasks import TASKS
    from lerobot_particle.evaluation.protocol import ARMS
    from lerobot_particle.planning.kinematics import KNOWN_ARMS

    assert tuple(ROBOTS) == ARMS == tuple(KNOWN_ARMS) == tuple(dict.fromkeys(t.robot for t in TASKS if t.robot))
    assert {name: spec.description_file for name, spec in ROBOTS.items()} == KNOWN_ARMS


def test_every_split_has_a_unique_report_folder_and_valid_flags():
    """The registry's splits: the results page and the runners agree on every name, and every
    split's flags parse as grid-eval's."""
    from lerobot_particle.cli import build_parser
    from lerobot_particle.evaluation import registry

    parser = build_parser()
    for table in (registry.MAIN_JOB, registry.EXPERIMENTS, registry.CLOSED_LOOP, registry.VISUAL):
        for name, split in table.items():
            assert split.name == name
            args = parser.parse_args(["grid-eval", "--policy.path=x", "--output", "o",
                                      *split.grid_eval_args(seed=0, trials=split.trials or 4)])
            assert args.robot == split.robot and args.trials == (split.trials or 4)
    assert not set(registry.MAIN_JOB) & set(registry.EXPERIMENTS)
    for split in registry.RESULT_ROWS.values():
        assert all(ref in registry.RESULT_ROWS or ref == registry.FRANKA_ROW2.name for ref in split.compare_with)
