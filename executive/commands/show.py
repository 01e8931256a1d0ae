"""``executive show TREE``: validate a tree file and print it (unicode), optionally as a Graphviz dot file."""
from __future__ import annotations

import argparse
import re
from pathlib import Path

NAME = "show"
HELP = "validate a tree file and print its structure (optionally write it as a Graphviz dot file)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("tree", type=Path, nargs="?", help="BehaviorTree.CPP v4 XML file (default: trees/grasp_cycle.xml)")
    parser.add_argument("--dot", type=Path, metavar="FILE", help="also write the tree as a Graphviz dot file")
    parser.add_argument("--nodes-model", action="store_true",
                        help="print the project's node types and the tree's subtrees as a BehaviorTree.CPP / Groot2 "
                             "<TreeNodesModel> and the reason codes recover_on / give_up_on may name, instead of the tree")


def short_names(text: str) -> str:
    """Drop the parent prefixes the XML parser puts into node names ("Cycle.Attempt.Perceive" -> "Perceive")."""
    return re.sub(r"\b(?:[A-Za-z_][A-Za-z0-9_]*\.)+([A-Za-z_][A-Za-z0-9_]*)", r"\1", text)


def run(args: argparse.Namespace) -> int:
    import py_trees

    from executive.tree_loading import TREE_FILE, load_tree, nodes_model_xml, reason_codes_comment

    if args.nodes_model:
        from executive.behaviours import REGISTRY

        print(nodes_model_xml(REGISTRY, args.tree or TREE_FILE))
        print(reason_codes_comment())
        return 0
    path = args.tree or TREE_FILE
    tree = load_tree(path)
    print(f"{path}: valid")
    print(short_names(py_trees.display.unicode_tree(tree.root)), end="")
    if args.dot is not None:
        graph = py_trees.display.dot_tree(tree.root)
        for node in graph.get_nodes():  # node ids stay the full (unique) names; only the labels are shortened
            label = node.get_label()
            if label:
                node.set_label(short_names(label))
        args.dot.parent.mkdir(parents=True, exist_ok=True)
        args.dot.write_text(graph.to_string())
        print(f"wrote {args.dot}")
    return 0
