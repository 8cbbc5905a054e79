"""Load and validate a tree file (YAML) into a :class:`TreeSpec`, before anything is built or moves.

Every problem is reported with the file, the line and what is wrong (all of them at once, not
only the first): unknown node type or argument, missing or mistyped argument or parameter,
unknown or unreachable subtree, subtree cycles, include cycles, duplicate keys. The format is
documented key by key in docs/trees.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from behaviours.world_model import OPTIONAL, PackParams, check_param
from trees.registry import Registry, default_registry

DATA_DIR = Path(__file__).resolve().parent / "data"
FORMAT_VERSION = 1
TREE_KEYS = {"version", "shoe_type", "description", "include", "params", "root", "subtrees"}
LIBRARY_KEYS = {"version", "description", "include", "subtrees"}


@dataclass(frozen=True)
class Problem:
    file: str
    line: int
    text: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.text}"


class TreeFileError(ValueError):
    """A tree file that cannot be used; ``problems`` lists each with file and line."""

    def __init__(self, problems: list[Problem]) -> None:
        self.problems = problems
        super().__init__("\n".join(str(p) for p in problems))

    def __reduce__(self) -> tuple[type[TreeFileError], tuple[list[Problem]]]:
        return type(self), (self.problems,)  # survives a worker process's pickling


@dataclass(frozen=True)
class NodeSpec:
    """One node of a tree file: its kind, arguments, children (or a subtree reference) and where it is."""

    kind: str
    args: dict[str, Any]
    children: tuple[NodeSpec, ...]
    file: str
    line: int
    ref: str | None = None


@dataclass(frozen=True)
class TreeSpec:
    """A validated tree file: the shoe type, its parameters, the root node and every subtree it can use."""

    shoe_type: str
    path: Path
    params: PackParams
    root: NodeSpec
    subtrees: dict[str, NodeSpec] = field(default_factory=dict)
    description: str = ""


def available_trees() -> tuple[str, ...]:
    """Names of the tree files shipped in trees/data (those with a root, not the shared libraries)."""
    names = []
    for path in sorted(DATA_DIR.glob("*.yaml")):
        try:
            doc = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (yaml.YAMLError, UnicodeDecodeError):
            continue
        if isinstance(doc, dict) and "root" in doc:
            names.append(path.stem)
    return tuple(names)


def resolve_tree_path(name_or_path: str | Path) -> Path:
    """A shipped tree's name (its file's stem in trees/data) or a path to a tree file; raises FileNotFoundError
    with the choices."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise FileNotFoundError(f"tree file {path} does not exist")
        return path
    candidate = DATA_DIR / f"{name_or_path}.yaml"
    if candidate.is_file():
        return candidate
    raise FileNotFoundError(f"no tree named {name_or_path!r} (shipped: {', '.join(available_trees())})")


def load_tree(name_or_path: str | Path, *, overrides: dict[str, Any] | None = None,
              registry: Registry | None = None) -> TreeSpec:
    """Read, validate and return a tree; ``overrides`` replace parameters (e.g. ``use_contact=False``).

    Raises :class:`TreeFileError` naming file, line and problem for every defect found.
    """
    return _Loader(registry or default_registry()).load(resolve_tree_path(name_or_path), overrides or {})


class _Loader:
    def __init__(self, registry: Registry) -> None:
        self.registry = registry
        self.problems: list[Problem] = []
        self.subtrees: dict[str, NodeSpec] = {}
        self.subtree_files: dict[str, str] = {}
        self.main_subtrees: dict[str, int] = {}

    # ------------------------------------------------------------------------------------ helpers

    def problem(self, file: str, node: yaml.Node | None, text: str) -> None:
        self.problems.append(Problem(file, 0 if node is None else node.start_mark.line + 1, text))

    def mapping(self, file: str, node: yaml.Node, what: str) -> dict[str, tuple[yaml.Node, yaml.Node]] | None:
        """A mapping node as {key: (key_node, value_node)}, reporting duplicates and non-string keys."""
        if not isinstance(node, yaml.MappingNode):
            self.problem(file, node, f"{what}: expected a mapping, got {_describe(node)}")
            return None
        out: dict[str, tuple[yaml.Node, yaml.Node]] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                self.problem(file, key_node, f"{what}: keys must be names")
                continue
            key = key_node.value
            if key in out:
                self.problem(file, key_node, f"{what}: duplicate key {key!r}")
                continue
            out[key] = (key_node, value_node)
        return out

    @staticmethod
    def value(node: yaml.Node) -> Any:
        return yaml.SafeLoader("").construct_object(node, deep=True)

    # --------------------------------------------------------------------------------------- files

    def read(self, path: Path, chain: tuple[Path, ...]) -> yaml.Node | None:
        file = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            self.problem(str(chain[-1]) if chain else file, None, f"cannot read {file}: {exc}")
            return None
        except UnicodeDecodeError as exc:
            self.problem(file, None, f"not a text file (UTF-8): byte {exc.start} cannot be decoded")
            return None
        try:
            node = yaml.compose(text, Loader=yaml.SafeLoader)
        except yaml.YAMLError as exc:
            mark = exc.problem_mark if isinstance(exc, yaml.MarkedYAMLError) else None
            self.problems.append(Problem(file, 0 if mark is None else mark.line + 1, f"not valid YAML: {exc}"))
            return None
        if node is None:
            self.problem(file, None, "the file is empty")
        return node

    def load(self, path: Path, overrides: dict[str, Any]) -> TreeSpec:
        file = str(path)
        node = self.read(path, ())
        top = None if node is None else self.mapping(file, node, "tree file")
        if node is None or top is None:
            raise TreeFileError(self.problems)
        self.check_keys(file, top, TREE_KEYS, "tree file")
        self.check_version(file, top, node)
        self.includes(path, top, (path.resolve(),))
        self.read_subtrees(file, top, main=True)
        shoe_type = self.string(file, top, "shoe_type", node, required=True)
        description = self.string(file, top, "description", node, required=False)
        params = self.params(file, top, node, overrides)
        root = None
        if "root" not in top:
            self.problem(file, node, "missing 'root' (the tree's top node)")
        else:
            root = self.node(file, top["root"][1])
        if root is not None:
            self.check_references(root)
        if self.problems or root is None or params is None:
            raise TreeFileError(self.problems)
        return TreeSpec(shoe_type or path.stem, path, params, root, dict(self.subtrees), description or "")

    def check_keys(self, file: str, top: dict[str, tuple[yaml.Node, yaml.Node]], allowed: set[str],
                   what: str) -> None:
        for key, (key_node, _) in top.items():
            if key not in allowed:
                self.problem(file, key_node, f"unknown key {key!r} in a {what} (allowed: "
                                             f"{', '.join(sorted(allowed))})")

    def check_version(self, file: str, top: dict[str, tuple[yaml.Node, yaml.Node]], node: yaml.Node) -> None:
        if "version" not in top:
            self.problem(file, node, f"missing 'version' (this loader reads version {FORMAT_VERSION})")
            return
        value = self.value(top["version"][1])
        if value != FORMAT_VERSION:
            self.problem(file, top["version"][1], f"version {value!r} is not supported (expected {FORMAT_VERSION})")

    def string(self, file: str, top: dict[str, tuple[yaml.Node, yaml.Node]], key: str, node: yaml.Node,
               required: bool) -> str | None:
        if key not in top:
            if required:
                self.problem(file, node, f"missing {key!r}")
            return None
        value = self.value(top[key][1])
        if not isinstance(value, str) or not value:
            self.problem(file, top[key][1], f"{key}: expected a non-empty string, got {value!r}")
            return None
        return value

    def includes(self, path: Path, top: dict[str, tuple[yaml.Node, yaml.Node]], chain: tuple[Path, ...]) -> None:
        file = str(path)
        if "include" not in top:
            return
        inc_node = top["include"][1]
        if not isinstance(inc_node, yaml.SequenceNode):
            self.problem(file, inc_node, "include: expected a list of file names")
            return
        for item in inc_node.value:
            name = self.value(item)
            if not isinstance(name, str):
                self.problem(file, item, f"include: expected a file name, got {name!r}")
                continue
            target = (path.parent / name).resolve()
            if target in chain:
                self.problem(file, item, f"include cycle: {' -> '.join(p.name for p in chain + (target,))}")
                continue
            if not target.is_file():
                self.problem(file, item, f"include: {name} does not exist next to {path.name}")
                continue
            node = self.read(target, chain)
            lib = None if node is None else self.mapping(str(target), node, "library file")
            if node is None or lib is None:
                continue
            self.check_keys(str(target), lib, LIBRARY_KEYS, "library file (only subtrees)")
            self.check_version(str(target), lib, node)
            self.includes(target, lib, chain + (target,))
            self.read_subtrees(str(target), lib, main=False)

    def read_subtrees(self, file: str, top: dict[str, tuple[yaml.Node, yaml.Node]], main: bool) -> None:
        if "subtrees" not in top:
            return
        entries = self.mapping(file, top["subtrees"][1], "subtrees")
        for name, (key_node, value_node) in (entries or {}).items():
            if name in self.subtrees or name in self.registry.subtrees:
                where = self.subtree_files.get(name, "the registry")
                self.problem(file, key_node, f"subtree {name!r} is already defined in {where}")
                continue
            spec = self.node(file, value_node)
            if spec is not None:
                self.subtrees[name] = spec
                self.subtree_files[name] = file
                if main:
                    self.main_subtrees[name] = key_node.start_mark.line + 1

    # ----------------------------------------------------------------------------------- parameters

    def params(self, file: str, top: dict[str, tuple[yaml.Node, yaml.Node]], node: yaml.Node,
               overrides: dict[str, Any]) -> PackParams | None:
        if "params" not in top:
            self.problem(file, node, "missing 'params' (the shoe type's parameters)")
            return None
        key_line, value_node = top["params"]
        entries = self.mapping(file, value_node, "params")
        if entries is None:
            return None
        values: dict[str, Any] = {}
        for key, (k_node, v_node) in entries.items():
            value = self.value(v_node)
            problem = check_param(key, value)
            if problem:
                self.problem(file, k_node if "unknown parameter" in problem else v_node, f"params.{key}: {problem}")
            else:
                values[key] = float(value) if isinstance(value, int) and not isinstance(value, bool) \
                    and key in ("contact_offset_m", "grip_pressure", "speed_scale") else value
        for f in fields(PackParams):
            if f.name not in entries and f.name not in OPTIONAL:
                self.problem(file, key_line, f"params: missing parameter {f.name!r}")
        for key, value in overrides.items():
            problem = check_param(key, value)
            if problem:
                self.problem(file, key_line, f"override {key}: {problem}")
            else:
                values[key] = value
        if any(f.name not in values and f.name not in OPTIONAL for f in fields(PackParams)):
            return None
        return PackParams(**values)

    # ---------------------------------------------------------------------------------------- nodes

    def node(self, file: str, node: yaml.Node) -> NodeSpec | None:
        entries = self.mapping(file, node, "node")
        if entries is None:
            return None
        if len(entries) != 1:
            self.problem(file, node, f"a node is a mapping with exactly one key (its type), got "
                                     f"{', '.join(entries) or 'none'}")
            return None
        ((kind, (kind_node, body)),) = entries.items()
        line = kind_node.start_mark.line + 1
        if kind == "subtree":
            ref = self.value(body)
            if not isinstance(ref, str):
                self.problem(file, body, f"subtree: expected a subtree name, got {ref!r}")
                return None
            return NodeSpec("subtree", {}, (), file, line, ref=ref)
        node_type = self.registry.node_types.get(kind)
        if node_type is None:
            known = ", ".join(sorted(self.registry.node_types) + ["subtree"])
            self.problem(file, kind_node, f"unknown behaviour {kind!r} (known: {known})")
            return None
        fields_ = self.mapping(file, body, kind)
        if fields_ is None:
            return None
        structural = {"composite": {"children"}, "decorator": {"child"}, "leaf": set()}[node_type.category]
        args: dict[str, Any] = {}
        ok = True
        for key, (k_node, v_node) in fields_.items():
            if key in structural:
                continue
            spec = node_type.args.get(key)
            if spec is None:
                self.problem(file, k_node, f"{kind}: unknown argument {key!r} (takes: "
                                           f"{', '.join(list(node_type.args) + sorted(structural))})")
                ok = False
                continue
            value = self.value(v_node)
            problem = spec.check(value)
            if problem:
                self.problem(file, v_node, f"{kind}.{key}: {problem}")
                ok = False
            args[key] = value
        for key, spec in node_type.args.items():
            if key not in fields_:
                if spec.required:
                    self.problem(file, kind_node, f"{kind}: missing argument {key!r} ({spec.doc or spec.kind.__name__})")
                    ok = False
                else:
                    args[key] = spec.default
        children: list[NodeSpec | None] = []
        for key in structural:
            if key not in fields_:
                self.problem(file, kind_node, f"{kind}: missing {key!r}")
                ok = False
                continue
            sub = fields_[key][1]
            if key == "child":
                children.append(self.node(file, sub))
            elif not isinstance(sub, yaml.SequenceNode) or not sub.value:
                self.problem(file, sub, f"{kind}.children: expected a non-empty list of nodes")
                ok = False
            else:
                children.extend(self.node(file, c) for c in sub.value)
        if not ok or any(c is None for c in children):
            return None
        return NodeSpec(kind, args, tuple(c for c in children if c is not None), file, line)

    # ----------------------------------------------------------------------------------- references

    def check_references(self, root: NodeSpec) -> None:
        reached: set[str] = set()

        def walk(node: NodeSpec, stack: tuple[str, ...]) -> None:
            if node.ref is not None:
                if node.ref in stack:
                    self.problems.append(Problem(node.file, node.line,
                                                 f"subtree cycle: {' -> '.join(stack + (node.ref,))}"))
                    return
                if node.ref in self.subtrees:
                    reached.add(node.ref)
                    walk(self.subtrees[node.ref], stack + (node.ref,))
                elif node.ref not in self.registry.subtrees:
                    known = ", ".join(sorted(set(self.subtrees) | set(self.registry.subtrees)))
                    self.problems.append(Problem(node.file, node.line,
                                                 f"unknown subtree {node.ref!r} (known: {known})"))
                return
            for child in node.children:
                walk(child, stack)

        walk(root, ())
        for name, line in self.main_subtrees.items():
            if name not in reached:
                self.problems.append(Problem(self.subtree_files[name], line,
                                             f"subtree {name!r} is unreachable from the root"))


def _describe(node: yaml.Node) -> str:
    if isinstance(node, yaml.ScalarNode):
        return f"the value {node.value!r}"
    return "a list" if isinstance(node, yaml.SequenceNode) else type(node).__name__
