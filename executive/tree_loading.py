"""Load a BehaviorTree.CPP v4 tree file with py_trees' own XML parser, after validating it.

py_trees' parser reports XML syntax errors with a line, but its semantic
errors (an unknown tag, a bad value, a missing subtree) carry none, and some
mistakes pass silently (an unknown attribute becomes a constructor argument,
an unconvertible decorator argument only logs a warning). ``load_tree`` first
walks the file itself, keeping line numbers, and raises ``UserError`` with
``FILE:LINE: what is wrong`` for: XML syntax, unknown node type, unknown port
or attribute, missing required port, a value of the wrong type, a missing
subtree, a wrong number of children, an unknown reason code, and py_trees' own
spellings of control nodes (with the BehaviorTree.CPP name to write: the
vocabulary is executive.behaviours.standard's). Only a file that passes is
handed to the parser; the built tree is then checked for data flow (every
required input reads a key some output writes, and every leaf's failure
reason reaches the recovery node above it), so nothing moves before the whole
tree is known to be well formed.
"""
from __future__ import annotations

import difflib
import importlib.resources
import inspect
import math
import typing
import xml.parsers.expat
from dataclasses import dataclass, field
from pathlib import Path

import py_trees
from py_trees.parsers import behaviour_tree_xml as bt_xml
from py_trees.ports import CONST_PREFIX, PortsMixin
from py_trees.ports_utils import collect_type_hints, convert_str_to_type

from executive.behaviours.base import REASON_PORT, stage_label
from executive.behaviours.ports import NumberPort
from executive.behaviours.standard import OLD_ATTRIBUTES, OLD_SPELLINGS, STANDARD_NODES
from executive.errors import REGISTRIES, UserError, tree_reasons

NON_CONFIG_PARAMETERS = {"self", "name", "child", "children", "behaviour_class_name", "args", "kwargs"}
MAX_TREE_DEPTH = 64  # element nesting; deeper is a generated file, and py_trees' parser recurses per level
MAX_TREE_FILE_BYTES = 1 << 20
VALUE_TYPES = (str, int, float, bool)  # what a tree file can write as a port's value; anything else comes by key
CONSTANT_KEY_SUFFIX = "__const"  # py_trees' key for a port given a value in the file (PortsMixin._constant_storage_key)


def packaged_tree(name: str) -> Path:
    """A tree file installed with the package (``trees/``), found wherever the package was installed."""
    return Path(str(importlib.resources.files("trees").joinpath(name)))


TREE_FILE = packaged_tree("grasp_cycle.xml")


@dataclass
class Element:
    """An XML element with the file and line it came from."""

    tag: str
    attrib: dict
    line: int
    file: Path
    children: list = field(default_factory=list)


def _error(element: Element | None, file: Path, message: str) -> UserError:
    where = f"{element.file}:{element.line}" if element is not None else str(file)
    return UserError(f"{where}: {message}")


def read_elements(path: Path) -> Element:
    """Parse an XML file into Elements with line numbers; a syntax error names its line and column.

    Refused with FILE:LINE as well: a DOCTYPE (entities could pull in other files or expand without bound;
    a tree file needs none), nesting deeper than MAX_TREE_DEPTH and files over MAX_TREE_FILE_BYTES.
    """
    try:
        with open(path, "rb") as file:
            data = file.read(MAX_TREE_FILE_BYTES + 1)  # bounded: the path may name a device or a pipe
    except OSError as exc:
        raise UserError(f"{path}: cannot read tree file ({exc.strerror}); pass an existing BehaviorTree.CPP XML file") from None
    if len(data) > MAX_TREE_FILE_BYTES:
        raise UserError(f"{path}: larger than a tree file can be ({MAX_TREE_FILE_BYTES} bytes)")
    parser = xml.parsers.expat.ParserCreate()
    open_elements: list[Element] = []
    roots: list[Element] = []

    def refuse(message: str) -> None:
        raise UserError(f"{path}:{parser.CurrentLineNumber}: {message}")

    def start(tag: str, attrib: dict) -> None:
        if len(open_elements) >= MAX_TREE_DEPTH:
            refuse(f"elements nested deeper than {MAX_TREE_DEPTH} levels; split the tree into <SubTree>s")
        element = Element(tag, dict(attrib), parser.CurrentLineNumber, path)
        (open_elements[-1].children if open_elements else roots).append(element)
        open_elements.append(element)

    parser.StartElementHandler = start
    parser.EndElementHandler = lambda tag: open_elements.pop()
    parser.StartDoctypeDeclHandler = lambda *_: refuse("a DOCTYPE is not allowed in a tree file (no entities); remove it")
    parser.SetParamEntityParsing(xml.parsers.expat.XML_PARAM_ENTITY_PARSING_NEVER)
    try:
        parser.Parse(data, True)
    except xml.parsers.expat.ExpatError as exc:
        raise UserError(
            f"{path}:{exc.lineno}: XML syntax error at column {exc.offset + 1}: {xml.parsers.expat.ErrorString(exc.code)}"
        ) from None
    except LookupError as exc:  # <?xml encoding="..."?> names an encoding Python does not know
        raise UserError(f"{path}:1: {exc}; write tree files in UTF-8") from None
    return roots[0]


def _old_spelling(tag: str, nodes: dict) -> str:
    """What to write instead of a py_trees built-in that is not BehaviorTree.CPP v4's (a py_trees-only
    decorator, or a standard node spelt in another case)."""
    if tag in OLD_SPELLINGS:
        return f"{tag} is py_trees' spelling; BehaviorTree.CPP v4 writes {OLD_SPELLINGS[tag]}"
    same = [name for name in nodes if name.lower() == tag.lower()]
    if same:
        return f"unknown node type '{tag}' (node names are case-sensitive: did you mean {same[0]}?)"
    return (f"{tag} is a py_trees decorator that BehaviorTree.CPP v4 does not have; its control nodes: "
            f"{', '.join(sorted(STANDARD_NODES))}")


def _suggest(name: str, known) -> str:
    close = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean {close[0]}?)" if close else ""


def _own_classes(cls) -> list[type]:
    """The MRO's classes that define ``__init__``, without py_trees' own: the parameters of py_trees' bases
    (a Sequence's memory, a Retry's num_failures) are set by the project's class, not by the tree file."""
    return [klass for klass in cls.__mro__
            if "__init__" in vars(klass) and not klass.__module__.startswith(("py_trees.", "builtins"))]


def _type_hints(cls) -> dict:
    """Resolved constructor type hints along the MRO (string annotations evaluated), most derived first."""
    hints: dict = {}
    for klass in _own_classes(cls):
        try:
            resolved = typing.get_type_hints(klass.__init__)
        except Exception:  # an unresolvable annotation: fall back to what py_trees reads
            resolved = collect_type_hints(klass)
        for pname, hint in resolved.items():
            hints.setdefault(pname, hint)
    return hints


def _config_parameters(cls) -> dict[str, inspect.Parameter]:
    """Constructor parameters a tree file may set as attributes (plain configuration)."""
    parameters = {}
    for klass in _own_classes(cls):
        for pname, param in inspect.signature(klass.__init__).parameters.items():
            if pname in NON_CONFIG_PARAMETERS or param.kind in (param.VAR_KEYWORD, param.VAR_POSITIONAL):
                continue
            parameters.setdefault(pname, param)
    return parameters


def _is_key(element: Element, attribute: str, value: str) -> bool:
    try:
        return bool(bt_xml.is_key(value))
    except ValueError:
        raise _error(element, element.file, f"{element.tag}: {attribute}={value!r} is not a valid key (write {{key}})") from None


def _check_value(element: Element, attribute: str, value: str, data_type, what: str, bounds=None) -> None:
    """The value converts to ``data_type``; a number is finite and within ``bounds`` (low, high) if given."""
    if data_type is None or data_type is str:
        return
    try:
        ok, converted = convert_str_to_type(value, data_type)
    except Exception:  # the converters raise ValueError, TypeError, ImportError ... for a bad value
        ok, converted = False, None
    type_name = getattr(data_type, "__name__", str(data_type))
    if not ok:
        raise _error(element, element.file, f"{element.tag}: {what} '{attribute}' expects {type_name}, got {value!r}")
    if data_type in (int, float):
        low, high = bounds or (-math.inf, math.inf)
        if not (math.isfinite(converted) and low <= converted <= high):
            limits = f"{low:g}..{high:g}" if bounds else "a finite number"
            raise _error(element, element.file, f"{element.tag}: {what} '{attribute}' must be {limits}, got {value!r}")


def _check_reasons(element: Element, attribute: str, value: str) -> None:
    """Every code in a ``recover_on`` / ``give_up_on`` list is one some registry holds (a typo would never match)."""
    from executive.behaviours.control import reason_list

    known = tree_reasons()
    for code in reason_list(value):
        if code not in known:
            raise _error(element, element.file,
                         f"{element.tag}: '{attribute}' names unknown reason code {code!r}{_suggest(code, known)}; "
                         "`executive show --nodes-model` lists the codes")


def _port_bounds(info) -> tuple[float, float] | None:
    return (info.low, info.high) if isinstance(info, NumberPort) else None


def _check_config(element: Element, cls, attributes: dict) -> None:
    """Constructor arguments: known, of the hinted type, required ones present."""
    parameters = _config_parameters(cls)
    hints = _type_hints(cls)
    bounds = getattr(cls, "CONFIG_BOUNDS", {})
    for attribute, value in attributes.items():
        if attribute not in parameters:
            known = ", ".join(sorted(parameters)) or "none"
            raise _error(
                element, element.file,
                f"{element.tag}: unknown attribute '{attribute}'{_suggest(attribute, parameters)}; its attributes: {known}",
            )
        if _is_key(element, attribute, value):
            raise _error(element, element.file, f"{element.tag}: attribute '{attribute}' takes a value, not a blackboard key")
        _check_value(element, attribute, value, hints.get(attribute), "attribute", bounds.get(attribute))
        if attribute in getattr(cls, "REASON_ATTRIBUTES", ()):
            _check_reasons(element, attribute, value)
    for pname, param in parameters.items():
        if param.default is inspect.Parameter.empty and pname not in attributes:
            raise _error(element, element.file, f"{element.tag}: missing required attribute '{pname}'")


def _check_ports_node(element: Element, cls) -> None:
    inputs, outputs = cls.input_ports(), cls.output_ports()
    parameters = _config_parameters(cls)
    config = {}
    for attribute, value in element.attrib.items():
        if attribute == "name":
            continue
        if attribute in inputs:
            if not _is_key(element, attribute, value):
                data_type = inputs[attribute].data_type
                if attribute == REASON_PORT:
                    raise _error(element, element.file, f"{element.tag}: input port '{REASON_PORT}' reads the key the leaves "
                                                        f"below write their failure's reason to: name it, like reason=\"{{reason}}\"")
                if data_type not in VALUE_TYPES:
                    type_name = getattr(data_type, "__name__", str(data_type))
                    raise _error(element, element.file, f"{element.tag}: input port '{attribute}' carries a {type_name} "
                                                        f"from another node: name its blackboard key, like {attribute}=\"{{{attribute}}}\"")
                _check_value(element, attribute, value, data_type, "input port", _port_bounds(inputs[attribute]))
        elif attribute in outputs:
            if not _is_key(element, attribute, value):
                raise _error(
                    element, element.file,
                    f"{element.tag}: output port '{attribute}' must name a blackboard key, like {attribute}=\"{{{attribute}}}\"",
                )
        elif attribute in parameters:
            config[attribute] = value
        elif (element.tag, attribute) in OLD_ATTRIBUTES:
            raise _error(element, element.file, f"{element.tag}: '{attribute}' is py_trees' dialect; "
                                                f"{OLD_ATTRIBUTES[(element.tag, attribute)]}")
        else:
            ports = ", ".join(sorted([*inputs, *outputs, *parameters])) or "none"
            raise _error(
                element, element.file,
                f"{element.tag}: unknown port '{attribute}'{_suggest(attribute, [*inputs, *outputs, *parameters])}; "
                f"its ports: {ports}",
            )
    for port, info in inputs.items():
        if info.required and not info.has_default and port not in element.attrib:
            raise _error(element, element.file, f"{element.tag}: missing required input port '{port}'")
    _check_config(element, cls, config)
    if hasattr(cls, "config_problem") and (problem := cls.config_problem(config, len(element.children))):
        raise _error(element, element.file, f"{element.tag}: {problem}")
    is_decorator = issubclass(cls, py_trees.decorators.Decorator)
    is_composite = issubclass(cls, py_trees.composites.Composite)
    if is_decorator and len(element.children) != 1:
        raise _error(element, element.file, f"{element.tag}: a decorator needs exactly one child, has {len(element.children)}")
    if is_composite and not element.children:
        raise _error(element, element.file, f"{element.tag}: a control node needs children")
    if cls.__name__ == "RecoveryNode" and len(element.children) != 2:
        raise _error(element, element.file, f"RecoveryNode needs two children (task, recovery), has {len(element.children)}")
    if not (is_decorator or is_composite) and element.children:
        raise _error(element, element.file, f"{element.tag}: a leaf cannot have children")


class _Validator:
    def __init__(self, path: Path, registry: dict):
        self.path = path
        self.registry = {**STANDARD_NODES, **registry}
        self.trees: dict[str, Element] = {}
        root = read_elements(path)
        if root.tag != "root":
            raise _error(root, path, f"the top element must be <root BTCPP_format=\"4\">, not <{root.tag}>")
        self.root = root
        self._collect(root, seen={path.resolve()})

    def _collect(self, root: Element, seen: set) -> None:
        for child in root.children:
            tag = child.tag.lower()
            if tag == "behaviortree":
                tree_id = child.attrib.get("ID")
                if not tree_id:
                    raise _error(child, child.file, "<BehaviorTree> needs an ID attribute")
                if tree_id in self.trees:
                    other = self.trees[tree_id]
                    raise _error(child, child.file, f"BehaviorTree ID '{tree_id}' is defined twice (also {other.file}:{other.line})")
                self.trees[tree_id] = child
            elif tag in ("include", "import"):
                src = child.attrib.get("src") or child.attrib.get("file")
                if not src:
                    raise _error(child, child.file, f"<{child.tag}> needs a file=\"...\" attribute")
                target = (child.file.parent / src).resolve()
                if not target.is_file():
                    raise _error(child, child.file, f"included file {src!r} not found (looked for {target})")
                if target not in seen:
                    seen.add(target)
                    included = read_elements(target)
                    self._collect(included, seen)

    def main_tree_id(self) -> str:
        main = self.root.attrib.get("main_tree_to_execute")
        if main is None:
            if len(self.trees) != 1:
                raise _error(self.root, self.path, "several BehaviorTrees: say which runs with main_tree_to_execute=\"ID\"")
            return next(iter(self.trees))
        if main not in self.trees:
            raise _error(self.root, self.path, f"main_tree_to_execute '{main}' is not a BehaviorTree in the file{_suggest(main, self.trees)}")
        return main

    def check(self) -> str:
        main = self.main_tree_id()
        self._check_tree(main, trail=())
        return main

    def _check_tree(self, tree_id: str, trail: tuple) -> None:
        if tree_id in trail:
            raise _error(self.trees[tree_id], self.path, f"subtree '{tree_id}' includes itself ({' -> '.join(trail + (tree_id,))})")
        tree = self.trees[tree_id]
        if len(tree.children) != 1:
            raise _error(tree, tree.file, f"BehaviorTree '{tree_id}' must have exactly one root node, has {len(tree.children)}")
        self._check(tree.children[0], trail + (tree_id,))

    def _check(self, element: Element, trail: tuple) -> None:
        tag = element.tag.lower()
        if element.tag in self.registry:
            _check_ports_node(element, self.registry[element.tag])
        elif tag in bt_xml.PARENT_NODES_TAGS:
            raise _error(element, element.file, _old_spelling(element.tag, self.registry))
        elif tag in ("subtree", "subtreeplus"):
            subtree_id = element.attrib.get("ID")
            if subtree_id not in self.trees:
                raise _error(
                    element, element.file,
                    f"missing subtree '{subtree_id}'{_suggest(subtree_id or '', self.trees)}; defined: {', '.join(sorted(self.trees))}",
                )
            self._check_tree(subtree_id, trail)
            return
        else:
            raise _error(element, element.file, f"unknown node type '{element.tag}'{_suggest(element.tag, [*self.registry, 'SubTree'])}")
        for child in element.children:
            self._check(child, trail)



def _subtree_ports(validator: _Validator, tree_id: str) -> dict[str, str]:
    """The ports of subtree ``tree_id``: every key a ``<SubTree ID=...>`` passes in. An input_port when no node
    inside writes it, an output_port when only nodes inside do, an inout_port when nodes outside write it too."""
    names = {attribute for tree in validator.trees.values() for element in _walk(tree)
             if element.tag.lower() == "subtree" and element.attrib.get("ID") == tree_id
             for attribute in element.attrib if attribute not in ("ID", "name", "_autoremap")}

    def written(trees) -> set[str]:
        keys = set()
        for tree in trees:
            for element in _walk(tree):
                cls = validator.registry.get(element.tag)
                if cls is not None and issubclass(cls, PortsMixin):
                    keys |= {value[1:-1] for attribute, value in element.attrib.items()
                             if attribute in cls.output_ports() and value.startswith("{") and value.endswith("}")}
        return keys

    inside = written([validator.trees[tree_id]])
    outside = written([tree for other, tree in validator.trees.items() if other != tree_id])
    return {name: ("inout_port" if name in outside else "output_port") if name in inside else "input_port"
            for name in sorted(names)}


def _walk(element: Element):
    yield element
    for child in element.children:
        yield from _walk(child)


def nodes_model_xml(registry: dict, tree: Path | None = None) -> str:
    """The registry as a BehaviorTree.CPP ``<TreeNodesModel>``, so Groot2 shows each node's ports when editing;
    with ``tree``, also the models of that file's subtrees (their ports: the keys passed in)."""
    from xml.sax.saxutils import escape, quoteattr

    lines = ["<TreeNodesModel>"]
    for tag, cls in sorted(registry.items()):
        kind = (
            "Decorator" if issubclass(cls, py_trees.decorators.Decorator)
            else "Control" if issubclass(cls, py_trees.composites.Composite)
            else "Action"
        )
        lines.append(f"  <{kind} ID={quoteattr(tag)}>")
        ports = [("input_port", name, info) for name, info in cls.input_ports().items()]
        ports += [("output_port", name, info) for name, info in cls.output_ports().items()]
        for direction, name, info in ports:
            default = f" default={quoteattr(str(info.default_value))}" if info.has_default else ""
            type_name = getattr(info.data_type, "__name__", str(info.data_type))
            lines.append(f"    <{direction} name={quoteattr(name)} type={quoteattr(type_name)}{default}>"
                         f"{escape(info.description)}</{direction}>")
        for name, param in _config_parameters(cls).items():
            lines.append(f"    <input_port name={quoteattr(name)} default={quoteattr(str(param.default))}/>")
        lines.append(f"  </{kind}>")
    if tree is not None:
        validator = _Validator(Path(tree), registry)
        main = validator.check()
        for tree_id in sorted(set(validator.trees) - {main}):
            lines.append(f"  <SubTree ID={quoteattr(tree_id)}>")
            lines += [f"    <{direction} name={quoteattr(name)}/>" for name, direction in _subtree_ports(validator, tree_id).items()]
            lines.append("  </SubTree>")
    lines.append("</TreeNodesModel>")
    return "\n".join(lines)


def reason_codes_comment() -> str:
    """Every registered reason code with its meaning, as an XML comment to print beside the nodes model."""
    lines = ["<!-- Reason codes a failure carries (what recover_on / give_up_on may name), by package:"]
    for package, registry in REGISTRIES.items():
        for member in registry:
            lines.append(f"  {package:<10} {member.value:<24} {member.meaning.replace('--', '-')}")
    lines.append("-->")
    return "\n".join(lines)


def validate_tree_file(path: Path, registry: dict) -> str:
    """Check the file against the registry; return the main tree's ID or raise UserError (FILE:LINE: problem)."""
    return _Validator(Path(path), registry).check()


def _element_lines(validator: _Validator) -> dict[str, list[Element]]:
    """Elements by their ``name`` attribute, to point at the line of a node of the built tree."""
    named: dict[str, list[Element]] = {}
    for tree in validator.trees.values():
        for element in _walk(tree):
            if "name" in element.attrib:
                named.setdefault(element.attrib["name"], []).append(element)
    return named


def _element_of(named: dict[str, list[Element]], node: py_trees.behaviour.Behaviour) -> Element | None:
    """The file element of a built node, when its name is unique in the file (else the error has no line)."""
    elements = named.get(stage_label(node.name), [])
    return elements[0] if len(elements) == 1 else None


def check_data_flow(root: py_trees.behaviour.Behaviour, validator: _Validator) -> None:
    """Every required input port (without default or constant) must read a key some node's output writes."""
    nodes = [node for node in root.iterate() if isinstance(node, PortsMixin)]
    written = {node._get_blackboard_key(port) for node in nodes for port in node.output_ports()}
    named = _element_lines(validator)
    for node in nodes:
        for port, info in node.input_ports().items():
            if not info.required or info.has_default:
                continue
            key = node._get_blackboard_key(port)
            if CONST_PREFIX in key or key.endswith(CONSTANT_KEY_SUFFIX) or key in written:
                continue  # a value written in the file (py_trees stores it under the node's own constant key)
            raise _error(
                _element_of(named, node), validator.path,
                f"{node.behaviour_class_name} '{stage_label(node.name)}': input port '{port}' reads {key}, which no node writes "
                "(wire it to an output's key)",
            )


def check_reason_wiring(root: py_trees.behaviour.Behaviour, validator: _Validator) -> None:
    """A node that chooses by reason (a ``reason`` input) must see every failure below it: each leaf below
    writes its ``reason`` output to the key that node reads, or a misrouted failure would silently never match."""
    named = _element_lines(validator)
    for chooser in root.iterate():
        if not isinstance(chooser, PortsMixin) or REASON_PORT not in chooser.input_ports() or not chooser.children:
            continue
        key = chooser._get_blackboard_key(REASON_PORT)
        for leaf in chooser.iterate():
            if leaf is chooser or not isinstance(leaf, PortsMixin) or REASON_PORT not in leaf.output_ports():
                continue
            if leaf._get_blackboard_key(REASON_PORT) != key:
                raise _error(
                    _element_of(named, leaf), validator.path,
                    f"{leaf.behaviour_class_name} '{stage_label(leaf.name)}': its failures' reason is not seen by "
                    f"{chooser.behaviour_class_name} '{stage_label(chooser.name)}' above it: "
                    f"wire both to one key, like reason=\"{{reason}}\" (through any SubTree between them)",
                )


def load_tree(path: Path | str | None = None, registry: dict | None = None) -> py_trees.trees.BehaviourTree:
    """Validate, then build the tree with py_trees' XML parser; the blackboard starts empty."""
    if registry is None:
        from executive.behaviours import REGISTRY as registry
    path = Path(path) if path is not None else TREE_FILE
    validator = _Validator(path, registry)
    main = validator.check()
    py_trees.blackboard.Blackboard.clear()
    try:
        root = bt_xml.parse_behaviour_tree_xml(str(path), main_tree_id=main, node_registry=validator.registry)
    except (ValueError, TypeError, KeyError, NotImplementedError, AssertionError, bt_xml.XMLParserError) as exc:
        raise UserError(f"{path}: {exc}") from None
    check_data_flow(root, validator)
    check_reason_wiring(root, validator)
    return py_trees.trees.BehaviourTree(root)
