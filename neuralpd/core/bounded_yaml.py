"""YAML read with bounds, for every file neuralpd reads (specs, maps, plant files, sweep and tune files,
a run directory's config.yaml): a document is composed into its node graph, measured, and only then
constructed. Refused, each in one line:

- an alias bomb: aliases that expand the document past MAX_EXPANDED nodes (a few hundred bytes of
  nested aliases can stand for billions of nodes, which validation or a dump would then walk);
- an alias that refers to itself (a recursive structure no spec part can be);
- nesting deeper than MAX_DEPTH (no neuralpd file nests past a dozen levels; thousands would
  exhaust Python's stack in the composer, the validation or a dump).
"""

import yaml

MAX_EXPANDED = 200_000  # nodes, aliases counted as often as they are used
MAX_DEPTH = 100


class BoundsError(yaml.YAMLError):
    """A YAML document past a bound: one line saying which."""


def _children(node) -> list:
    if isinstance(node, yaml.SequenceNode):
        return node.value
    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    return []


def check_bounds(root) -> None:
    """Raise BoundsError where the node graph under root passes a bound. Iterative, with each distinct
    node measured once, so the check itself is linear in the text, whatever the aliases stand for."""
    size: dict[int, int] = {}
    on_path: set[int] = set()
    stack = [(root, 0, False)]
    while stack:
        node, depth, done = stack.pop()
        key = id(node)
        if done:
            on_path.discard(key)
            size[key] = 1 + sum(size[id(child)] for child in _children(node))
            if size[key] > MAX_EXPANDED:
                raise BoundsError(
                    f"too many aliases: the document expands to more than {MAX_EXPANDED} nodes (an "
                    "alias bomb?); write the values out, or use fewer aliases"
                )
            continue
        if key in size:
            continue
        if key in on_path:
            raise BoundsError(f"a recursive alias (line {node.start_mark.line + 1}): an anchor used inside itself")
        if depth > MAX_DEPTH:
            raise BoundsError(
                f"nested deeper than {MAX_DEPTH} levels (line {node.start_mark.line + 1}); no neuralpd "
                "file nests so deep"
            )
        on_path.add(key)
        stack.append((node, depth, True))
        stack.extend((child, depth + 1, False) for child in _children(node) if id(child) not in size)


def load(text: str, loader=yaml.SafeLoader):
    """The single document of text, as yaml.load with loader would give it, once its node graph is
    within the bounds; BoundsError (a yaml.YAMLError) when it is not."""
    reader = loader(text)
    try:
        try:
            root = reader.get_single_node()
        except RecursionError:
            raise BoundsError(
                f"nested deeper than Python's stack allows (more than {MAX_DEPTH} levels); no neuralpd "
                "file nests so deep"
            ) from None
        if root is None:
            return None
        check_bounds(root)
        return reader.construct_document(root)
    finally:
        reader.dispose()


def safe_load(text: str):
    """yaml.safe_load within the bounds."""
    return load(text)
