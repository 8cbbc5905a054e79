"""`cell tree show NAME|PATH [--format ascii|dot|svg|png]`: validate a tree file and render it.

Loading validates the whole file first (see trees.loader); a broken file prints every problem
with file and line and exits 2, so nothing is ever built from a bad file. The ascii rendering
starts with the tree's parameters and every skill a tree may name (skills/registry.py), marking
those this tree uses. svg and png are the outline picture of trees.render (png needs ``--output``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from skills.registry import SKILLS
from trees.builder import build_tree
from trees.loader import NodeSpec, TreeFileError, TreeSpec, available_trees, load_tree
from trees.registry import default_registry
from trees.render import FORMATS, png_tree, render


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser("tree", help="show the packing trees (validate and render a tree file)",
                              description="Work with packing tree files (trees/data, docs/trees.md).")
    sub = p.add_subparsers(dest="tree_command", metavar="ACTION", required=True)
    show = sub.add_parser("show", help="validate a tree file and render it",
                          description=f"Render a tree. Shipped trees: {', '.join(available_trees())}.")
    show.add_argument("tree", metavar="NAME|PATH", help="a shipped tree's name or a path to a tree file")
    show.add_argument("--format", choices=FORMATS, default="ascii",
                      help="ascii (default), dot, svg or png (a picture: boxes, symbols, legend; png needs -o)")
    show.add_argument("--no-contact", action="store_true", help="render with use_contact overridden to false")
    show.add_argument("--output", "-o", type=Path, help="write to this file instead of stdout")
    show.set_defaults(func=show_tree)
    lst = sub.add_parser("list", help="list the shipped trees")
    lst.set_defaults(func=list_trees)


def show_tree(args: argparse.Namespace) -> int:
    if args.format == "png" and args.output is None:
        print("cell tree show: --format png writes a binary picture: name the file with --output/-o FILE.png",
              file=sys.stderr)
        return 2
    try:
        spec = load_tree(args.tree, overrides={"use_contact": False} if args.no_contact else None)
    except FileNotFoundError as exc:
        print(f"cell tree show: {exc}", file=sys.stderr)
        return 2
    except TreeFileError as exc:
        print(f"cell tree show: {len(exc.problems)} problem(s) in the tree file:\n{exc}", file=sys.stderr)
        return 2
    root = build_tree(spec)
    if args.format == "png":
        return write_output(args.output, png_tree(root))
    text = render(root, args.format)
    if args.format == "ascii":
        params = ", ".join(f"{k}={v}" for k, v in spec.params.to_json().items())
        text = f"# {spec.shoe_type}: {spec.path}\n# params: {params}\n{skills_header(spec)}{text}"
    if args.output is not None:
        return write_output(args.output, text.encode("utf-8"))
    sys.stdout.write(text if text.endswith("\n") else text + "\n")
    return 0


def write_output(path: Path, data: bytes) -> int:
    """Write the rendering to ``path``: 0, or 2 with the reason when the file cannot be written."""
    try:
        path.write_bytes(data)
    except OSError as exc:
        print(f"cell tree show: cannot write {path}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


def skills_used(spec: TreeSpec) -> set[str]:
    """The skills the tree's skill leaves name, through its subtrees and the Python subtrees it uses."""
    used: set[str] = set()
    factories = default_registry().subtrees

    def walk(node: NodeSpec) -> None:
        if node.ref is not None:
            if node.ref in spec.subtrees:
                walk(spec.subtrees[node.ref])
            elif node.ref in factories:
                used.update(factories[node.ref].skills)
            return
        if node.kind == "skill":
            used.add(str(node.args["skill"]))
        for child in node.children:
            walk(child)

    walk(spec.root)
    return used


def skills_header(spec: TreeSpec) -> str:
    """One comment line per registered skill: ``*`` where this tree uses it, its stage, kind and what it does."""
    used = skills_used(spec)
    lines = ["# skills (skills/registry.py; * = named by this tree):"]
    lines += [f"#  {'*' if name in used else ' '} {s.describe()}" for name, s in SKILLS.items()]
    return "\n".join(lines) + "\n"


def list_trees(args: argparse.Namespace) -> int:
    for name in available_trees():
        spec = load_tree(name)
        print(f"{name:<12} {spec.description}")
    return 0
