"""Reader for TensorFlow 1 tensor-bundle checkpoints, without TensorFlow or protobuf.

A checkpoint ``prefix`` is two files:

* ``prefix.index``: a LevelDB-format table (uncompressed), mapping each tensor name to a
  ``BundleEntryProto`` (dtype, shape, shard id, byte offset, byte size, masked crc32c); the empty key
  holds a ``BundleHeaderProto`` (number of shards, endianness).
* ``prefix.data-SSSSS-of-NNNNN``: the raw tensor bytes, one file per shard.

The reader parses the table (footer, index block, data blocks with prefix-compressed keys and restart
arrays), decodes the two protobuf messages by hand (varints and length-delimited fields only), and
views the bytes as numpy arrays. It exists so that the project can load the published GA3C-CADRL
weights with nothing but numpy; every malformed input raises :class:`CheckpointError` naming the file.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "CheckpointError",
    "TensorEntry",
    "crc32c",
    "index_path",
    "read_tf_checkpoint",
    "read_tf_checkpoint_index",
]

_TABLE_MAGIC = 0xDB4775248B80FB57  # LevelDB table magic, little-endian fixed64 at the end of the file
_FOOTER_SIZE = 48  # two block handles padded to 40 bytes, then the magic
_BLOCK_TRAILER = 5  # compression type (1 byte) + masked crc32c (4 bytes)
_MASK_DELTA = 0xA282EAD8

# TensorFlow DataType enum -> numpy dtype (little-endian; swapped for big-endian bundles).
_TF_DTYPES: dict[int, np.dtype] = {
    1: np.dtype("<f4"),  # DT_FLOAT
    2: np.dtype("<f8"),  # DT_DOUBLE
    3: np.dtype("<i4"),  # DT_INT32
    4: np.dtype("u1"),  # DT_UINT8
    5: np.dtype("<i2"),  # DT_INT16
    6: np.dtype("i1"),  # DT_INT8
    9: np.dtype("<i8"),  # DT_INT64
    10: np.dtype("?"),  # DT_BOOL
    17: np.dtype("<u2"),  # DT_UINT16
    19: np.dtype("<f2"),  # DT_HALF
    22: np.dtype("<u4"),  # DT_UINT32
    23: np.dtype("<u8"),  # DT_UINT64
}


class CheckpointError(ValueError):
    """A checkpoint file is missing, malformed, or holds data that does not match its index."""


@dataclass(frozen=True)
class TensorEntry:
    """One tensor's record in the bundle index: where its bytes are and what they should be."""

    name: str
    dtype: int  # TensorFlow DataType enum value
    shape: tuple[int, ...]
    shard_id: int
    offset: int
    size: int
    crc32c: int | None  # masked, as stored; None when the writer left it out
    has_slices: bool = False

    @property
    def numpy_dtype(self) -> np.dtype | None:
        return _TF_DTYPES.get(self.dtype)


# ----------------------------------------------------------------------------------------- crc32c


def _make_table() -> np.ndarray:
    poly = np.uint32(0x82F63B78)  # Castagnoli polynomial, reflected
    table = np.arange(256, dtype=np.uint32)
    for _ in range(8):
        table = np.where(table & 1, (table >> 1) ^ poly, table >> 1).astype(np.uint32)
    return table


_CRC_TABLE = _make_table()
_CRC_TABLE_LIST = _CRC_TABLE.tolist()
_BYTE_BITS = ((np.arange(256)[:, None] >> np.arange(8)) & 1).astype(bool)  # [256, 8]


def _op_tables(columns: np.ndarray) -> np.ndarray:
    """Byte lookup tables [4, 256] for the GF(2)-linear map whose image of bit k is ``columns[k]``."""
    cols = columns.reshape(4, 8)
    sel = np.where(_BYTE_BITS[None, :, :], cols[:, None, :], np.uint32(0))  # [4, 256, 8]
    return np.bitwise_xor.reduce(sel, axis=2).astype(np.uint32)


def _apply(tables: np.ndarray, x: np.ndarray) -> np.ndarray:
    return tables[0][x & 0xFF] ^ tables[1][(x >> 8) & 0xFF] ^ tables[2][(x >> 16) & 0xFF] ^ tables[3][x >> 24]


_BASIS = np.uint32(1) << np.arange(32, dtype=np.uint32)


def _square(tables: np.ndarray) -> np.ndarray:
    """Tables of A o A from those of A (advancing over m zero bytes twice = over 2m)."""
    return _op_tables(_apply(tables, _apply(tables, _BASIS)))


def _zeros_operator(nbytes: int) -> np.ndarray:
    """Tables of the map 'run the crc register over ``nbytes`` zero bytes' (a power of two)."""
    cols = _BASIS
    for _ in range(8):  # one zero byte = eight shift steps
        cols = np.where(cols & 1, (cols >> 1) ^ np.uint32(0x82F63B78), cols >> 1).astype(np.uint32)
    tables = _op_tables(cols)
    length = 1
    while length < nbytes:
        tables = _square(tables)
        length *= 2
    return tables


def crc32c(data: bytes | bytearray | memoryview | np.ndarray) -> int:
    """CRC-32C (Castagnoli) of ``data``, as TensorFlow and LevelDB compute it.

    The bytes are cut into equal chunks whose registers advance in lock-step (one numpy operation per
    byte position across all chunks); the chunk registers are then merged pairwise by the linear
    'advance over L zero bytes' operator, so a 2 MB buffer takes milliseconds, not seconds.
    """
    buf = np.frombuffer(memoryview(data).cast("B"), dtype=np.uint8)
    n = buf.size
    reg = 0xFFFFFFFF
    chunk = 1 << max(4, int(np.ceil(np.log2(max(np.sqrt(n), 1.0)))))
    count = n // chunk
    if count >= 2 and n > 2048:
        width = 1 << int(np.ceil(np.log2(count)))
        lanes = np.zeros(width, dtype=np.uint32)  # leading padding lanes hold 0 and stay 0
        real = np.zeros(count, dtype=np.uint32)
        real[0] = reg
        block = buf[: count * chunk].reshape(count, chunk)
        for i in range(chunk):
            real = _CRC_TABLE[(real ^ block[:, i]) & 0xFF] ^ (real >> 8)
        lanes[width - count :] = real
        shift = _zeros_operator(chunk)
        while lanes.size > 1:
            pairs = lanes.reshape(-1, 2)
            lanes = _apply(shift, pairs[:, 0]) ^ pairs[:, 1]
            if lanes.size > 1:
                shift = _square(shift)
        reg = int(lanes[0])
        tail = buf[count * chunk :].tolist()
    else:
        tail = buf.tolist()
    table = _CRC_TABLE_LIST
    for b in tail:
        reg = table[(reg ^ b) & 0xFF] ^ (reg >> 8)
    return reg ^ 0xFFFFFFFF


def _mask(crc: int) -> int:
    """TensorFlow/LevelDB stored-crc mask: rotate right by 15 bits and add a constant."""
    return ((((crc >> 15) | (crc << 17)) & 0xFFFFFFFF) + _MASK_DELTA) & 0xFFFFFFFF


# ---------------------------------------------------------------------------- protobuf / varints


def _varint(buf: bytes, pos: int, where: str) -> tuple[int, int]:
    result = shift = 0
    while True:
        if pos >= len(buf) or shift > 63:
            raise CheckpointError(f"{where}: truncated or malformed varint")
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, pos
        shift += 7


def _fields(msg: bytes, where: str) -> Iterable[tuple[int, int, int | bytes]]:
    """Yield (field number, wire type, value) for each field of a serialised protobuf message."""
    pos = 0
    while pos < len(msg):
        key, pos = _varint(msg, pos, where)
        field, wire = key >> 3, key & 7
        if wire == 0:
            value, pos = _varint(msg, pos, where)
        elif wire == 1:
            if pos + 8 > len(msg):
                raise CheckpointError(f"{where}: truncated fixed64 field")
            value, pos = struct.unpack_from("<Q", msg, pos)[0], pos + 8
        elif wire == 2:
            length, pos = _varint(msg, pos, where)
            if pos + length > len(msg):
                raise CheckpointError(f"{where}: truncated length-delimited field")
            value, pos = msg[pos : pos + length], pos + length
        elif wire == 5:
            if pos + 4 > len(msg):
                raise CheckpointError(f"{where}: truncated fixed32 field")
            value, pos = struct.unpack_from("<I", msg, pos)[0], pos + 4
        else:
            raise CheckpointError(f"{where}: unsupported protobuf wire type {wire}")
        yield field, wire, value


def _signed64(v: int) -> int:
    return v - (1 << 64) if v >= 1 << 63 else v


def _parse_shape(msg: bytes, where: str) -> tuple[int, ...]:
    dims = []
    for field, wire, value in _fields(msg, where):
        if field == 2 and wire == 2:  # TensorShapeProto.dim
            size = 0
            for f, w, v in _fields(value, where):
                if f == 1 and w == 0:  # Dim.size
                    size = _signed64(v)
            dims.append(size)
        elif field == 3 and value:  # unknown_rank
            raise CheckpointError(f"{where}: tensor of unknown rank")
    return tuple(dims)


def _parse_entry(name: str, msg: bytes, where: str) -> TensorEntry:
    dtype = shard = offset = size = 0
    shape: tuple[int, ...] = ()
    crc = None
    slices = False
    for field, wire, value in _fields(msg, where):
        if field == 1 and wire == 0:
            dtype = value
        elif field == 2 and wire == 2:
            shape = _parse_shape(value, where)
        elif field == 3 and wire == 0:
            shard = value
        elif field == 4 and wire == 0:
            offset = _signed64(value)
        elif field == 5 and wire == 0:
            size = _signed64(value)
        elif field == 6 and wire == 5:
            crc = value
        elif field == 7:
            slices = True
    return TensorEntry(name, dtype, shape, shard, offset, size, crc, slices)


# ------------------------------------------------------------------------------- LevelDB table


def _read_block(data: bytes, offset: int, size: int, where: str) -> bytes:
    end = offset + size
    if offset < 0 or end + _BLOCK_TRAILER > len(data):
        raise CheckpointError(f"{where}: block at {offset}+{size} runs past the end of the file (truncated?)")
    block = data[offset:end]
    kind = data[end]
    if kind != 0:
        raise CheckpointError(f"{where}: block at {offset} is compressed (type {kind}); not supported")
    stored = struct.unpack_from("<I", data, end + 1)[0]
    if _mask(crc32c(data[offset : end + 1])) != stored:
        raise CheckpointError(f"{where}: checksum mismatch in table block at offset {offset}")
    return block


def _block_entries(block: bytes, where: str) -> list[tuple[bytes, bytes]]:
    """Decode a table block: prefix-compressed (shared, unshared, value length) entries + restarts."""
    if len(block) < 4:
        raise CheckpointError(f"{where}: table block too short")
    num_restarts = struct.unpack_from("<I", block, len(block) - 4)[0]
    limit = len(block) - 4 - 4 * num_restarts
    if limit < 0:
        raise CheckpointError(f"{where}: restart array larger than its block")
    entries = []
    key = b""
    pos = 0
    while pos < limit:
        shared, pos = _varint(block, pos, where)
        unshared, pos = _varint(block, pos, where)
        vlen, pos = _varint(block, pos, where)
        if shared > len(key) or pos + unshared + vlen > limit:
            raise CheckpointError(f"{where}: corrupt entry in table block")
        key = key[:shared] + block[pos : pos + unshared]
        pos += unshared
        entries.append((key, block[pos : pos + vlen]))
        pos += vlen
    return entries


def _read_table(path: Path) -> list[tuple[bytes, bytes]]:
    where = str(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise CheckpointError(f"{where}: checkpoint index file not found") from None
    if len(data) < _FOOTER_SIZE:
        raise CheckpointError(f"{where}: file too short for a table footer ({len(data)} bytes)")
    footer = data[-_FOOTER_SIZE:]
    if struct.unpack_from("<Q", footer, 40)[0] != _TABLE_MAGIC:
        raise CheckpointError(f"{where}: bad table magic (not a TensorFlow checkpoint index, or truncated)")
    pos = 0
    _meta_off, pos = _varint(footer, pos, where)
    _meta_size, pos = _varint(footer, pos, where)
    index_off, pos = _varint(footer, pos, where)
    index_size, pos = _varint(footer, pos, where)
    entries = []
    for _, handle in _block_entries(_read_block(data, index_off, index_size, where), where):
        off, p = _varint(handle, 0, where)
        size, _ = _varint(handle, p, where)
        entries.extend(_block_entries(_read_block(data, off, size, where), where))
    return entries


def index_path(prefix: str | Path) -> Path:
    """The index file of the checkpoint ``prefix`` (``PREFIX.index``): a checkpoint exists if it does."""
    return Path(str(prefix) + ".index")


def _read_index(prefix: str | Path) -> tuple[dict[str, TensorEntry], int, bool]:
    path = index_path(prefix)
    where = str(path)
    num_shards, big_endian = 1, False
    entries: dict[str, TensorEntry] = {}
    for key, value in _read_table(path):
        if key == b"":  # BundleHeaderProto
            for field, wire, v in _fields(value, where):
                if field == 1 and wire == 0:
                    num_shards = v
                elif field == 2 and wire == 0:
                    big_endian = v == 1
            continue
        name = key.decode("utf-8", errors="replace")
        entries[name] = _parse_entry(name, value, f"{where} [{name}]")
    return entries, num_shards, big_endian


def read_tf_checkpoint_index(prefix: str | Path) -> dict[str, TensorEntry]:
    """Parse ``prefix.index`` and return every tensor's :class:`TensorEntry`, keyed by name."""
    return _read_index(prefix)[0]


def read_tf_checkpoint(
    prefix: str | Path,
    names: Iterable[str] | None = None,
    verify_crc: bool = True,
) -> dict[str, np.ndarray]:
    """Read the tensors of a TF1 checkpoint ``prefix`` (the path without ``.index``) as numpy arrays.

    ``names`` restricts reading (and checksumming) to those tensors; an unknown name is an error.
    ``verify_crc`` compares each tensor's bytes against the masked crc32c stored in the index (the
    index's own table blocks are always checked; they are small).
    Arrays are returned in native byte order and are writable copies.
    """
    entries, num_shards, big_endian = _read_index(prefix)
    if names is None:
        wanted = list(entries)
    else:
        wanted = list(names)
        missing = [n for n in wanted if n not in entries]
        if missing:
            raise CheckpointError(f"{index_path(prefix)}: no tensor named {missing[0]!r} in the checkpoint")
    shards: dict[int, tuple[Path, memoryview]] = {}
    out: dict[str, np.ndarray] = {}
    for name in wanted:
        e = entries[name]
        dtype = e.numpy_dtype
        if e.has_slices:
            raise CheckpointError(
                f"{index_path(prefix)}: tensor {name!r} is stored in slices; not supported"
            )
        if dtype is None:
            raise CheckpointError(
                f"{index_path(prefix)}: tensor {name!r} has unsupported dtype enum {e.dtype}"
            )
        if e.shard_id not in shards:
            path = Path(f"{prefix}.data-{e.shard_id:05d}-of-{num_shards:05d}")
            try:
                shards[e.shard_id] = (path, memoryview(path.read_bytes()))
            except FileNotFoundError:
                raise CheckpointError(f"{path}: checkpoint data file not found") from None
        path, data = shards[e.shard_id]
        count = int(np.prod(e.shape, dtype=np.int64))
        if count * dtype.itemsize != e.size:
            raise CheckpointError(
                f"{index_path(prefix)}: tensor {name!r} has {e.size} bytes but shape {list(e.shape)} "
                f"of {dtype} needs {count * dtype.itemsize}"
            )
        if e.offset < 0 or e.offset + e.size > len(data):
            raise CheckpointError(
                f"{path}: tensor {name!r} at bytes {e.offset}..{e.offset + e.size} lies beyond the end of "
                f"the file ({len(data)} bytes; truncated?)"
            )
        raw = data[e.offset : e.offset + e.size]
        if verify_crc and e.crc32c is not None and _mask(crc32c(raw)) != e.crc32c:
            raise CheckpointError(f"{path}: checksum mismatch for tensor {name!r} (corrupt data file)")
        arr = np.frombuffer(raw, dtype=dtype.newbyteorder(">") if big_endian else dtype)
        out[name] = arr.astype(dtype.newbyteorder("="), copy=True).reshape(e.shape)
    return out
