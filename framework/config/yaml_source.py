"""Safe YAML reading that remembers where every value came from.

``read_yaml`` composes the file with ``yaml.SafeLoader`` (``get_single_node``: no Python
object is ever constructed by PyYAML), keeps the node tree, and builds plain data from it
(dicts, lists, str, int, float, bool, None, dates). ``YamlDocument.mark`` maps a location
such as ``("sensors", 0, "period_s")`` back to a 1-based line and column, so validation
errors can read ``FILE:LINE:COL: dotted.path: message``.

Rejected, each as a located ``ConfigError`` (never a raw PyYAML exception):

- YAML syntax errors, at PyYAML's problem mark; a file that is not UTF-8 (at the first bad
  byte); more than one document; an empty file or a top level that is not a mapping.
- Duplicate keys in any mapping (PyYAML silently keeps the last one): reported at the second
  occurrence, naming the line of the first. Keys that compare equal in Python collide,
  so ``1`` and ``1.0`` (or ``on`` and ``true``) are duplicates, as they would be in a dict.
- Every tag except the plain safe ones (``!!null !!bool !!int !!float !!str !!timestamp
  !!seq !!map``, explicit or implicit): ``!!python/object/apply:...``, ``!!python/name:...``,
  custom ``!foo``, and also ``!!binary !!set !!omap !!pairs`` (they make bytes, sets or
  pair lists, which no config model takes). Components are named by a ``kind:`` key instead.
- Merge keys (``<<: *defaults``) are rejected, not supported: YAML 1.2 dropped them, and
  merged keys would have no single position to report. Write the keys out, or alias a whole
  value (``model: *common_model``).
- Resource limits, checked before anything is expanded: ``max_bytes`` (file size, read no
  further than the limit), ``max_depth`` (nested mappings/sequences; the top-level mapping is
  depth 1; counted while composing and again through aliases), ``max_aliases`` (alias uses
  ``*name`` in the text) and ``max_nodes`` (size of the document once aliases are expanded,
  computed on the shared node graph without expanding it; this is what stops a
  billion-laughs document whose few dozen aliases expand to ~10^9 nodes). Recursive aliases
  are rejected. Aliased values are built once and shared in ``data``.

YAML 1.1 gotchas kept from PyYAML's safe resolver (config models are strict where it
matters, e.g. a ``str`` field refuses a bool):

- ``yes``/``no``/``on``/``off``/``true``/``false`` in any of their usual cases are booleans
  (``y`` and ``n`` stay strings); so a key written ``on:`` becomes the key ``True``.
- ``010`` is octal (8), ``0x1f`` is 31, ``0b11`` is 3, ``1_000`` is 1000, ``1:30`` is
  sexagesimal (90); ``09`` and ``0o10`` stay strings.
- Floats need a dot and a signed exponent: ``1.5``, ``1.0e+3`` are floats, ``1e3`` and
  ``1.0e3`` are strings. ``.nan``, ``.inf``, ``-.inf`` are floats (models use
  ``allow_inf_nan=False`` to refuse them with a located error).
- ``2024-01-01`` becomes a ``datetime.date``, ``~``/``null``/empty become None. A plain ``=``
  (PyYAML's ``!!value`` tag, which ``safe_load`` cannot construct) is read as the string "=".
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import yaml
from yaml.constructor import SafeConstructor
from yaml.events import AliasEvent, MappingStartEvent, SequenceStartEvent
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from .errors import ConfigError, ConfigIssue

__all__ = ["DEFAULT_MAX_NODES", "Located", "YamlDocument", "read_yaml"]

DEFAULT_MAX_NODES = 1_000_000
_YAML = "tag:yaml.org,2002:"
_SCALAR_TAGS = frozenset(_YAML + t for t in ("null", "bool", "int", "float", "str", "timestamp"))
_AS_STRING_TAGS = frozenset({_YAML + "value", _YAML + "merge"})  # outside a key: plain text
_SEQ, _MAP, _MERGE = _YAML + "seq", _YAML + "map", _YAML + "merge"
_INVALID = object()  # stands in for a value already reported as an issue

Loc = tuple[str | int, ...]


class Located(NamedTuple):
    """Where a location points: 1-based line and column, and the location as a data path."""

    line: int
    column: int
    path: Loc


@dataclass(frozen=True, eq=False)
class YamlDocument:
    """A YAML file read as plain data, with the node tree that gives each value a position.

    ``data`` holds plain dicts, lists and scalars; ``root`` is PyYAML's composed node tree.
    """

    path: Path
    data: Any
    root: Node = field(repr=False)
    _keys: dict[int, dict[Any, tuple[Node, Node]]] = field(repr=False, default_factory=dict)

    def mark(self, loc: Loc, *, key: bool = False) -> tuple[int, int]:
        """1-based (line, column) of the value at ``loc``.

        Components that are not in the data are skipped when a later one is (pydantic puts
        a union's tag into its error locations), otherwise the walk stops at the deepest
        existing ancestor: a missing key points at the mapping that should hold it. With
        ``key=True`` a location ending in a mapping key points at the key itself (for
        "unknown key" errors) rather than at its value.
        """
        where = self.locate(loc, key=key)
        return where.line, where.column

    def locate(self, loc: Loc, *, key: bool = False) -> Located:
        """Like ``mark``, plus ``loc`` with the skipped union-tag components removed."""
        node, key_node, path, i = self.root, None, [], 0
        while i < len(loc):
            part = loc[i]
            child = self._child(node, part)
            if child is not None:
                key_node, node = child
                path.append(part)
            elif part == "[key]" and key_node is not None:
                node, key = key_node, False  # pydantic: the mapping key itself is invalid
            elif not self._is_union_tag(node, loc, i):
                path.extend(p for p in loc[i:] if p != "[key]")
                break
            i += 1
        target = key_node if key and key_node is not None and i == len(loc) else node
        return Located(target.start_mark.line + 1, target.start_mark.column + 1, tuple(path))

    def _child(self, node: Node, part: str | int) -> tuple[Node | None, Node] | None:
        if isinstance(node, MappingNode):
            return self._keys.get(id(node), {}).get(part)
        if isinstance(node, SequenceNode) and type(part) is int and 0 <= part < len(node.value):
            return None, node.value[part]
        return None

    def _is_union_tag(self, node: Node, loc: Loc, i: int) -> bool:
        part = loc[i]
        if not isinstance(part, str) or not isinstance(node, (MappingNode, SequenceNode)):
            return False
        if any(self._child(node, later) is not None for later in loc[i + 1 :]):
            return True
        if isinstance(node, MappingNode):  # a discriminator value, e.g. kind: ir_rotary
            return any(isinstance(v, ScalarNode) and v.value == part for _, v in node.value)
        return False


class _Rejected(Exception):
    """A limit or rule broken while composing or measuring, with the mark to report."""

    def __init__(self, mark: yaml.Mark, message: str) -> None:
        super().__init__(message)
        self.mark, self.message = mark, message


class _LimitedLoader(yaml.SafeLoader):
    """SafeLoader that counts nesting and alias uses while composing (never constructs)."""

    def __init__(self, text: str, max_depth: int, max_aliases: int) -> None:
        super().__init__(text)
        self._max_depth, self._max_aliases = max_depth, max_aliases
        self._depth = self._aliases = 0

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        event = self.peek_event()
        if isinstance(event, AliasEvent):
            self._aliases += 1
            if self._aliases > self._max_aliases:
                raise _Rejected(event.start_mark, f"more than {self._max_aliases} aliases")
        if not isinstance(event, (MappingStartEvent, SequenceStartEvent)):
            return super().compose_node(parent, index)
        self._depth += 1
        try:
            if self._depth > self._max_depth:
                raise _Rejected(event.start_mark, f"nested deeper than {self._max_depth} levels")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _short_tag(tag: str) -> str:
    return "!!" + tag[len(_YAML) :] if tag.startswith(_YAML) else tag


def _dotted(path: Loc) -> str:
    return ".".join(str(p) for p in path)


class _Builder:
    """Measures the node graph (size, depth, cycles), then builds plain data from it."""

    def __init__(self, name: str, max_depth: int, max_nodes: int) -> None:
        self.name, self.max_depth, self.max_nodes = name, max_depth, max_nodes
        self.issues: list[ConfigIssue] = []
        self.keys: dict[int, dict[Any, tuple[Node, Node]]] = {}
        self._measured: dict[int, tuple[int, int]] = {}
        self._open: set[int] = set()
        self._built: dict[int, Any] = {}
        self._ctor = SafeConstructor()

    def measure(self, node: Node, depth: int = 1) -> tuple[int, int]:
        """(expanded node count, nesting height) of ``node``, memoised over shared nodes."""
        if id(node) in self._measured:
            return self._measured[id(node)]
        if id(node) in self._open:
            raise _Rejected(node.start_mark, "recursive alias: a value contains itself")
        if isinstance(node, ScalarNode):
            return self._measured.setdefault(id(node), (1, 0))
        self._open.add(id(node))
        size, height = 1, 0
        pairs = node.value if isinstance(node, MappingNode) else [(None, v) for v in node.value]
        for key_node, value_node in pairs:
            for child in (key_node, value_node):
                if child is None:
                    continue
                child_size, child_height = self.measure(child, depth + 1)
                if depth + child_height > self.max_depth:
                    where = key_node if key_node is not None else node
                    raise _Rejected(
                        where.start_mark,
                        f"nested deeper than {self.max_depth} levels (counting aliased values)",
                    )
                size, height = size + child_size, max(height, child_height)
            if size > self.max_nodes:
                raise _Rejected(
                    node.start_mark,
                    f"expands to more than {self.max_nodes} "
                    "values through aliases (an alias bomb?)",
                )
        self._open.discard(id(node))
        return self._measured.setdefault(id(node), (size, height + 1))

    def issue(self, node: Node, path: Loc, message: str) -> None:
        mark = node.start_mark
        self.issues.append(
            ConfigIssue(self.name, mark.line + 1, mark.column + 1, _dotted(path), message)
        )

    def build(self, node: Node, path: Loc = ()) -> Any:
        if id(node) not in self._built:  # aliases share one built value
            self._built[id(node)] = self._build(node, path)
        return self._built[id(node)]

    def _build(self, node: Node, path: Loc) -> Any:
        tag = node.tag
        if isinstance(node, MappingNode) and tag == _MAP:
            return self._build_mapping(node, path)
        if isinstance(node, SequenceNode) and tag == _SEQ:
            return [self.build(item, (*path, i)) for i, item in enumerate(node.value)]
        if isinstance(node, ScalarNode) and tag in _AS_STRING_TAGS:
            return node.value
        if isinstance(node, ScalarNode) and tag in _SCALAR_TAGS:
            try:
                return SafeConstructor.yaml_constructors[tag](self._ctor, node)
            except (ValueError, KeyError, AttributeError, TypeError, yaml.YAMLError):
                self.issue(node, path, f"{node.value!r} is not a valid {_short_tag(tag)}")
                return _INVALID
        if tag in _SCALAR_TAGS or tag in (_SEQ, _MAP):
            kind = type(node).__name__.removesuffix("Node").lower()
            self.issue(node, path, f"tag {_short_tag(tag)} cannot be applied to a {kind}")
        else:
            self.issue(
                node,
                path,
                f"tag {_short_tag(tag)} is not allowed: configs take plain "
                "YAML values only; components are chosen by their 'kind' key",
            )
        return _INVALID

    def _build_mapping(self, node: MappingNode, path: Loc) -> dict[Any, Any]:
        result: dict[Any, Any] = {}
        index: dict[Any, tuple[Node, Node]] = {}
        for key_node, value_node in node.value:
            if isinstance(key_node, ScalarNode) and key_node.tag == _MERGE:
                self.issue(
                    key_node,
                    path,
                    "merge keys ('<<') are not supported: write the "
                    "keys out, or alias the whole value",
                )
                continue
            key = self.build(key_node, path)
            if key is _INVALID:
                continue
            if isinstance(key, (list, dict)):
                self.issue(key_node, path, "mapping keys must be plain scalars")
                continue
            if key in index:
                first = index[key][0].start_mark
                self.issue(
                    key_node,
                    (*path, key),
                    f"duplicate key {key!r} "
                    f"(first defined at line {first.line + 1}, column {first.column + 1})",
                )
                self.build(value_node, (*path, key))  # still report problems inside it
                continue
            index[key] = (key_node, value_node)
            result[key] = self.build(value_node, (*path, key))
        self.keys[id(node)] = index
        return result


def _issue_at(name: str, text: str, position: int, message: str) -> ConfigIssue:
    before = text[:position]
    line = before.count("\n") + 1
    return ConfigIssue(name, line, position - (before.rfind("\n") + 1) + 1, "", message)


def _read_text(path: Path, name: str, max_bytes: int) -> str:
    try:
        with path.open("rb") as stream:
            raw = stream.read(max_bytes + 1)  # never read (much) past the limit
    except OSError as exc:
        message = f"cannot read file: {exc.strerror or exc}"
        raise ConfigError([ConfigIssue(name, 1, 1, "", message)]) from None
    if len(raw) > max_bytes:
        try:
            size = f"{path.stat().st_size} bytes"
        except OSError:
            size = f"more than {max_bytes} bytes"
        raise ConfigError(
            [ConfigIssue(name, 1, 1, "", f"file is {size}, over the limit of {max_bytes} bytes")]
        )
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        before = raw[: exc.start].decode("utf-8")
        message = f"file is not UTF-8 text (invalid byte 0x{raw[exc.start]:02x})"
        raise ConfigError([_issue_at(name, before, len(before), message)]) from None


_FLOW_TOKENS = re.compile(r"""[\[\]{}]|'(?:[^']|'')*'|"(?:[^"\\]|\\.)*"|#[^\n]*""")


def _flow_depth_check(text: str, name: str, max_depth: int) -> None:
    """Reject flow brackets nested deeper than ``max_depth`` before PyYAML scans them.

    PyYAML's scanner looks ahead through every open flow collection (each is a possible
    simple key) and costs O(depth^2): 10,000 nested ``[`` take about 0.3 s before the
    composer's depth check can say no. This pass counts ``[ { ] }`` outside quoted strings
    and comments in one regex sweep. It can only under-count (a ``'`` or ``#`` inside a plain
    scalar hides what follows on the line), never reject a file the composer would accept:
    a flow collection at bracket depth ``d`` is at least at depth ``d`` of the document.
    """
    if text.count("[") + text.count("{") <= max_depth:
        return
    depth = 0
    for match in _FLOW_TOKENS.finditer(text):
        token = match.group()
        if token in "[{":
            depth += 1
            if depth > max_depth:
                message = f"nested deeper than {max_depth} levels"
                raise ConfigError([_issue_at(name, text, match.start(), message)])
        elif token in "]}":
            depth = max(depth - 1, 0)


def _compose(text: str, name: str, max_depth: int, max_aliases: int) -> Node | None:
    _flow_depth_check(text, name, max_depth)
    loader = _LimitedLoader(text, max_depth, max_aliases)
    try:
        return loader.get_single_node()
    except _Rejected as exc:
        line, column = exc.mark.line + 1, exc.mark.column + 1
        raise ConfigError([ConfigIssue(name, line, column, "", exc.message)]) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        message = f"invalid YAML: {exc.problem or exc.context}"
        if exc.problem and exc.context:
            message += f" ({exc.context}"
            if exc.context_mark is not None:
                ctx = exc.context_mark
                message += f" at line {ctx.line + 1}, column {ctx.column + 1}"
            message += ")"
        line, column = (mark.line + 1, mark.column + 1) if mark is not None else (1, 1)
        raise ConfigError([ConfigIssue(name, line, column, "", message)]) from None
    except yaml.reader.ReaderError as exc:
        message = f"invalid YAML: unacceptable character #x{exc.character:04x}"
        raise ConfigError([_issue_at(name, text, exc.position, message)]) from None
    except yaml.YAMLError as exc:
        raise ConfigError([ConfigIssue(name, 1, 1, "", f"invalid YAML: {exc}")]) from None
    except RecursionError:
        message = f"nested too deeply for the parser (max_depth={max_depth} is too large)"
        raise ConfigError([ConfigIssue(name, 1, 1, "", message)]) from None
    finally:
        loader.dispose()


def read_yaml(
    path: str | Path,
    *,
    max_bytes: int = 1_000_000,
    max_depth: int = 64,
    max_aliases: int = 100,
    max_nodes: int = DEFAULT_MAX_NODES,
) -> YamlDocument:
    """Read one YAML file safely into plain data plus its positions; raise ``ConfigError``.

    The limits are described in the module docstring; the top level must be a mapping.
    """
    path = Path(path)
    name = str(path)
    text = _read_text(path, name, max_bytes)
    root = _compose(text, name, max_depth, max_aliases)
    if root is None or (isinstance(root, ScalarNode) and root.tag == _YAML + "null"):
        raise ConfigError(
            [
                ConfigIssue(
                    name, 1, 1, "", "empty file: expected a mapping of settings (key: value lines)"
                )
            ]
        )
    builder = _Builder(name, max_depth, max_nodes)
    try:
        builder.measure(root)
    except _Rejected as exc:
        line, column = exc.mark.line + 1, exc.mark.column + 1
        raise ConfigError([ConfigIssue(name, line, column, "", exc.message)]) from None
    data = builder.build(root)
    if not isinstance(root, MappingNode):
        kind = "sequence" if isinstance(root, SequenceNode) else "single value"
        builder.issue(root, (), f"the top level must be a mapping (key: value lines), not a {kind}")
    if builder.issues:
        raise ConfigError(builder.issues)
    return YamlDocument(path, data, root, builder.keys)
