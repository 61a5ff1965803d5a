"""The binary encoding of log.mcap's per-step messages (/neuralpd/step, /neuralpd/weights): protobuf.

Every message of a run has the same fields and widths, and the writer sets every field (proto2,
repeated doubles packed), so each message's bytes sit at fixed offsets: a tag, for a vector its
byte length, then little-endian doubles. A block of messages, with their MCAP record headers, is
then one numpy structured array, built and read back as a whole instead of message by message.
Foxglove and any protobuf reader decode them from the schema (a FileDescriptorSet) and plot them by
field path as they did the JSON messages (`/neuralpd/step.x[0]`).

A message that does not fit the fixed layout (one written elsewhere, a field left out) is decoded
by the protobuf library from the log's own schema (mcap_protobuf's decoder): slower, same values.
"""

from dataclasses import dataclass
from functools import cache, cached_property

import numpy as np

from neuralpd.log import step_record

ENCODING = "protobuf"  # the message and schema encoding MCAP and Foxglove know it by
MESSAGE_OPCODE = 0x05
RECORD_HEADER = [
    ("opcode", "u1"),
    ("length", "<u8"),
    ("channel", "<u2"),
    ("sequence", "<u4"),
    ("log_time", "<u8"),
    ("publish_time", "<u8"),
]
RECORD_HEADER_BYTES = 31
_FIXED64, _LENGTH_DELIMITED = 1, 2


def varint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte, value = value & 0x7F, value >> 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


@dataclass(frozen=True)
class Layout:
    """One message type: (name, field number, width) per field, width None for a scalar double."""

    name: str  # the full protobuf name, neuralpd.Step or neuralpd.Weights
    fields: tuple[tuple[str, int, int | None], ...]

    def _prefix(self, number: int, width: int | None) -> bytes:
        if width is None:
            return varint(number << 3 | _FIXED64)
        return varint(number << 3 | _LENGTH_DELIMITED) + varint(8 * width)

    @cached_property
    def payload_dtype(self) -> np.dtype:
        """The message's bytes as a packed structured dtype: each field's tag (and length), its doubles."""
        parts = []
        for i, (name, number, width) in enumerate(self.fields):
            if width == 0:
                continue  # an empty packed field is left out, as protobuf serializers do
            parts.append((f"_head{i}", "u1", (len(self._prefix(number, width)),)))
            parts.append((name, "<f8") if width is None else (name, "<f8", (width,)))
        return np.dtype(parts)

    @cached_property
    def record_dtype(self) -> np.dtype:
        """The whole MCAP Message record: header, then the message."""
        return np.dtype(RECORD_HEADER + [("message", self.payload_dtype)])

    @cached_property
    def heads(self) -> dict[str, np.ndarray]:
        return {
            f"_head{i}": np.frombuffer(self._prefix(number, width), dtype=np.uint8)
            for i, (name, number, width) in enumerate(self.fields)
            if width != 0
        }

    @property
    def size(self) -> int:
        return self.payload_dtype.itemsize

    def fill(
        self,
        records: np.ndarray,
        channel: int,
        sequence: np.ndarray,
        stamps: np.ndarray,
        columns: dict[str, np.ndarray],
    ) -> None:
        """Write a block's Message records into `records` (a record_dtype array, or a field of one)."""
        records["opcode"] = MESSAGE_OPCODE
        records["length"] = self.record_dtype.itemsize - 9
        records["channel"] = channel
        records["sequence"] = sequence
        records["log_time"] = stamps
        records["publish_time"] = stamps
        message = records["message"]
        for head, value in self.heads.items():
            message[head] = value
        for name, _number, width in self.fields:
            if width != 0:
                message[name] = columns[name].reshape(len(records), width) if width else columns[name]

    def read(self, records: np.ndarray, channel: int) -> dict[str, np.ndarray] | None:
        """The columns of record_dtype rows, or None when any row is not this layout's message."""
        message = records["message"]
        if not (
            np.all(records["opcode"] == MESSAGE_OPCODE)
            and np.all(records["channel"] == channel)
            and np.all(records["length"] == self.record_dtype.itemsize - 9)
            and all(np.array_equal(message[h], np.broadcast_to(v, message[h].shape)) for h, v in self.heads.items())
        ):
            return None
        return {
            name: np.array(message[name]) if width != 0 else np.zeros((len(records), 0))
            for name, number, width in self.fields
        }

    def file_descriptor_set(self) -> bytes:
        """The schema MCAP stores for this message: a serialized google.protobuf.FileDescriptorSet."""
        return _descriptor_set(self.name, self.fields)


@cache
def _descriptor_set(name: str, fields) -> bytes:
    from google.protobuf import descriptor_pb2

    package, message_name = name.rsplit(".", 1)
    proto = descriptor_pb2.FileDescriptorProto(name=f"{package}/{message_name}.proto", package=package, syntax="proto2")
    message = proto.message_type.add(name=message_name)
    for field_name, number, width in fields:
        field = message.field.add(
            name=field_name,
            number=number,
            type=descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
            label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL
            if width is None
            else descriptor_pb2.FieldDescriptorProto.LABEL_REPEATED,
        )
        if width is not None:
            field.options.packed = True
    return descriptor_pb2.FileDescriptorSet(file=[proto]).SerializeToString(deterministic=True)


# field numbers stay those of step_record.FIELDS
NUMBERS = {f.name: i for i, f in enumerate(step_record.FIELDS, start=1)}


@cache
def step_layout(n_joints: int, disturbed: bool, dynamic: bool = False) -> Layout:
    """/neuralpd/step: the record's step fields (and disturbed fields, and the dynamics plant's torques and
    measured joint velocities), numbered as in step_record.FIELDS."""
    fields = (
        step_record.STEP_FIELDS
        + (step_record.DISTURBED_FIELDS if disturbed else ())
        + (step_record.LOGGED_DYNAMICS_FIELDS if dynamic else ())
    )
    widths = {"1": None, "3": 3, "joints": n_joints}
    return Layout("neuralpd.Step", tuple((f.name, NUMBERS[f.name], widths[f.width]) for f in fields))


@cache
def weights_layout(n_weights: int) -> Layout:
    """/neuralpd/weights: t and each axis's weights after the step's update."""
    return Layout(
        "neuralpd.Weights", (("t", 1, None), *((axis, i, n_weights) for i, axis in enumerate(step_record.AXES, 2)))
    )


def decode_with_library(schema, messages: list[bytes], fields: list[str]) -> dict[str, np.ndarray]:
    """Messages decoded one by one by the protobuf library from the log's schema: the reader for messages
    that do not fit the fixed layout, and the reference the fast path is tested against."""
    from mcap_protobuf.decoder import DecoderFactory

    decode = DecoderFactory().decoder_for(ENCODING, schema)
    decoded = [decode(m) for m in messages]
    out = {}
    for name in fields:
        values = [v if isinstance(v, float) else list(v) for v in (getattr(m, name) for m in decoded)]
        if len({1 if isinstance(v, float) else len(v) for v in values}) <= 1:
            out[name] = np.array(values, dtype=np.float64)
        # else a field of varying width (left out of some messages): absent, for the reader to judge
    return out
