"""Many JSON messages of one shape, made at once: the message is serialized once with a slot where each
number goes, and every message is that text with its numbers, formatted in bulk by orjson. The bytes
are those of orjson.dumps of each message's dict (tests/outputs/test_outputs.py checks it), at a fraction of
the cost of building and dumping a dict per message (/tf and /scene carry 50 of them a second)."""

import numpy as np
import orjson


class Slot:
    """Where a value goes: kind "float", "int" or "text" (text: bytes put in as they are, JSON-quoted)."""

    def __init__(self, index: int, kind: str = "float"):
        self.index, self.kind = index, kind


class Template:
    """template = Template(build) where build(slot) makes the message's dict with slot(kind) at each
    value; template.render(floats, ints, texts) gives one message per row, each kind's values in the
    order build made their slots."""

    def __init__(self, build):
        self.slots: list[Slot] = []

        def slot(kind: str = "float") -> Slot:
            self.slots.append(Slot(len(self.slots), kind))
            return self.slots[-1]

        text = orjson.dumps(build(slot), default=lambda s: f"\x00{s.index}\x00").replace(b"%", b"%%")
        markers = [f'"\\u0000{s.index}\\u0000"'.encode() for s in self.slots]
        if any(text.count(m) != 1 for m in markers):
            raise ValueError("each slot goes in one place")
        self.order = np.argsort([text.index(m) for m in markers])  # slots in the order the text has them
        for s, marker in zip(self.slots, markers):
            text = text.replace(marker, b'"%b"' if s.kind == "text" else b"%b")
        self.text = text
        self.kinds = np.array([s.kind for s in self.slots])

    def render(
        self, floats: np.ndarray, ints: np.ndarray | None = None, texts: list[list[bytes]] | None = None
    ) -> list[bytes]:
        """One message per row: floats (m, number of float slots), ints (m, int slots), texts per message
        (the text slots' bytes), each in slot order."""
        m = len(floats)
        if m == 0:
            return []
        columns = np.empty((m, len(self.slots)), dtype=object)
        for kind, values in (("float", floats), ("int", ints)):
            where = np.flatnonzero(self.kinds == kind)
            if len(where):
                rendered = orjson.dumps(np.ascontiguousarray(values), option=orjson.OPT_SERIALIZE_NUMPY)[2:-2]
                columns[:, where] = [row.split(b",") for row in rendered.split(b"],[")]
        where = np.flatnonzero(self.kinds == "text")
        if len(where):
            columns[:, where] = texts
        text = self.text
        return [text % tuple(row) for row in columns[:, self.order].tolist()]
