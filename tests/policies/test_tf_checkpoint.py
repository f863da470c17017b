"""The TF1 tensor-bundle reader against the published GA3C-CADRL checkpoint and hand-made bundles."""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

from marl_evo.policies import CheckpointError, read_tf_checkpoint
from marl_evo.policies.tf_checkpoint import crc32c, read_tf_checkpoint_index

# (name, shape, byte offset in the data file), as listed in shared/ga3c_cadrl/README.md.
TRAINABLE = [
    ("rnn/lstm_cell/kernel:0", (71, 256), 1976472),
    ("rnn/lstm_cell/bias:0", (256,), 1830040),
    ("layer1/kernel:0", (68, 256), 931848),
    ("layer1/bias:0", (256,), 791560),
    ("layer2/kernel:0", (256, 256), 1528840),
    ("layer2/bias:0", (256,), 1003528),
    ("fullyconnected1/kernel:0", (256, 256), 527368),
    ("fullyconnected1/bias:0", (256,), 2056),
    ("logits_p/kernel:0", (256, 11), 1813644),
    ("logits_p/bias:0", (11,), 1791072),
    ("logits_v/kernel:0", (256, 1), 1826968),
    ("logits_v/bias:0", (1,), 1824916),
]
TRAINABLE_NAMES = [name for name, _, _ in TRAINABLE]
DATA_SUFFIX = ".data-00000-of-00001"


def _copy_checkpoint(prefix: str, tmp_path: Path) -> Path:
    dst = tmp_path / "ckpt"
    shutil.copyfile(prefix + ".index", str(dst) + ".index")
    shutil.copyfile(prefix + DATA_SUFFIX, str(dst) + DATA_SUFFIX)
    return dst


def _slow_crc32c(data: bytes) -> int:
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F63B78 if crc & 1 else crc >> 1
    return crc ^ 0xFFFFFFFF


# ------------------------------------------------------------------- a minimal bundle writer


def _varint(v: int) -> bytes:
    out = bytearray()
    while True:
        b = v & 0x7F
        v >>= 7
        out.append(b | (0x80 if v else 0))
        if not v:
            return bytes(out)


def _masked(crc: int) -> int:
    return ((((crc >> 15) | (crc << 17)) & 0xFFFFFFFF) + 0xA282EAD8) & 0xFFFFFFFF


def _entry(dtype: int, shape: tuple[int, ...], offset: int, size: int, crc: int) -> bytes:
    dims = b"".join(b"\x12" + _varint(len(d)) + d for d in (b"\x08" + _varint(n) for n in shape))
    return (
        b"\x08"
        + _varint(dtype)
        + b"\x12"
        + _varint(len(dims))
        + dims
        + b"\x20"
        + _varint(offset)
        + b"\x28"
        + _varint(size)
        + b"\x35"
        + struct.pack("<I", _masked(crc))
    )


def _block(items: list[tuple[bytes, bytes]]) -> bytes:
    """A table block with prefix-compressed keys and a restart every two entries."""
    body, restarts, prev = bytearray(), [], b""
    for i, (key, value) in enumerate(items):
        shared = 0
        if i % 2 == 0:
            restarts.append(len(body))
        else:
            while shared < min(len(prev), len(key)) and prev[shared] == key[shared]:
                shared += 1
        body += _varint(shared) + _varint(len(key) - shared) + _varint(len(value)) + key[shared:] + value
        prev = key
    body += b"".join(struct.pack("<I", r) for r in restarts) + struct.pack("<I", len(restarts))
    return bytes(body)


def _write_bundle(
    prefix: Path,
    tensors: dict[str, tuple[int, tuple[int, ...], bytes]],
    size_override: dict[str, int] | None = None,
) -> None:
    data, items = bytearray(), [(b"", b"\x08\x01")]  # header: num_shards = 1
    for name in sorted(tensors):
        dtype, shape, raw = tensors[name]
        size = (size_override or {}).get(name, len(raw))
        items.append((name.encode(), _entry(dtype, shape, len(data), size, crc32c(raw))))
        data += raw
    table = bytearray()

    def add_block(block: bytes) -> bytes:
        handle = _varint(len(table)) + _varint(len(block))
        table.extend(block + b"\x00" + struct.pack("<I", _masked(crc32c(block + b"\x00"))))
        return handle

    data_handle = add_block(_block(items))
    meta_handle = add_block(_block([]))
    index_handle = add_block(_block([(items[-1][0] + b"\xff", data_handle)]))
    footer = (meta_handle + index_handle).ljust(40, b"\x00") + struct.pack("<Q", 0xDB4775248B80FB57)
    Path(str(prefix) + ".index").write_bytes(bytes(table) + footer)
    Path(str(prefix) + DATA_SUFFIX).write_bytes(bytes(data))


# ------------------------------------------------------------------------------------- tests


def test_crc32c_matches_known_value_and_bitwise_definition():
    assert crc32c(b"123456789") == 0xE3069283
    assert crc32c(b"") == 0
    rng = np.random.default_rng(0)
    for n in (1, 31, 2048, 2049, 5000, 65537):
        raw = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert crc32c(raw) == _slow_crc32c(raw), n


def test_index_matches_readme_table(ga3c_prefix):
    index = read_tf_checkpoint_index(ga3c_prefix)
    for name, shape, offset in TRAINABLE:
        entry = index[name]
        assert entry.shape == shape, name
        assert entry.offset == offset, name
        assert entry.dtype == 1 and entry.size == 4 * int(np.prod(shape)), name
        assert entry.shard_id == 0
    assert sum(int(np.prod(shape)) for _, shape, _ in TRAINABLE) == 170_764
    # Adam slots and the step counter are in the bundle too.
    assert "layer1/kernel/Adam:0" in index and "step:0" in index


def test_reads_all_tensors_with_checksums(ga3c_prefix):
    tensors = read_tf_checkpoint(ga3c_prefix)
    index = read_tf_checkpoint_index(ga3c_prefix)
    assert set(tensors) == set(index)
    for name, shape, _ in TRAINABLE:
        assert tensors[name].shape == shape and tensors[name].dtype == np.float32
        assert np.isfinite(tensors[name]).all()
    assert sum(tensors[n].size for n in TRAINABLE_NAMES) == 170_764
    assert tensors["step:0"].shape == () and np.issubdtype(tensors["step:0"].dtype, np.integer)
    # Values are exactly the little-endian bytes at the listed offsets.
    raw = Path(ga3c_prefix + DATA_SUFFIX).read_bytes()
    name, shape, offset = TRAINABLE[0]
    expected = np.frombuffer(raw, "<f4", count=int(np.prod(shape)), offset=offset).reshape(shape)
    np.testing.assert_array_equal(tensors[name], expected)


def test_names_selects_a_subset(ga3c_prefix):
    tensors = read_tf_checkpoint(ga3c_prefix, names=["layer1/bias:0", "logits_v/bias:0"])
    assert set(tensors) == {"layer1/bias:0", "logits_v/bias:0"}
    with pytest.raises(CheckpointError, match="no tensor named 'nope:0'"):
        read_tf_checkpoint(ga3c_prefix, names=["nope:0"])


def test_flipped_byte_in_data_fails_checksum(ga3c_prefix, tmp_path):
    prefix = _copy_checkpoint(ga3c_prefix, tmp_path)
    data_path = Path(str(prefix) + DATA_SUFFIX)
    raw = bytearray(data_path.read_bytes())
    raw[1976472 + 1000] ^= 0x10  # inside rnn/lstm_cell/kernel:0
    data_path.write_bytes(bytes(raw))
    with pytest.raises(CheckpointError, match=r"checksum mismatch for tensor 'rnn/lstm_cell/kernel:0'"):
        read_tf_checkpoint(prefix, names=TRAINABLE_NAMES)
    # Other tensors still read, and the check can be turned off.
    read_tf_checkpoint(prefix, names=["layer1/kernel:0"])
    read_tf_checkpoint(prefix, names=TRAINABLE_NAMES, verify_crc=False)


def test_truncated_data_file(ga3c_prefix, tmp_path):
    prefix = _copy_checkpoint(ga3c_prefix, tmp_path)
    data_path = Path(str(prefix) + DATA_SUFFIX)
    data_path.write_bytes(data_path.read_bytes()[:1_000_000])
    with pytest.raises(CheckpointError, match="beyond the end of the file") as err:
        read_tf_checkpoint(prefix, names=TRAINABLE_NAMES)
    assert str(data_path) in str(err.value)


def test_truncated_or_corrupt_index(ga3c_prefix, tmp_path):
    prefix = _copy_checkpoint(ga3c_prefix, tmp_path)
    index_path = Path(str(prefix) + ".index")
    good = index_path.read_bytes()
    index_path.write_bytes(good[:-10])
    with pytest.raises(CheckpointError, match="bad table magic") as err:
        read_tf_checkpoint_index(prefix)
    assert str(index_path) in str(err.value)
    index_path.write_bytes(good[:20])
    with pytest.raises(CheckpointError, match="too short"):
        read_tf_checkpoint(prefix)
    flipped = bytearray(good)
    flipped[100] ^= 0x01
    index_path.write_bytes(bytes(flipped))
    with pytest.raises(CheckpointError, match="checksum mismatch in table block"):
        read_tf_checkpoint_index(prefix)


def test_missing_files(ga3c_prefix, tmp_path):
    with pytest.raises(CheckpointError, match="index file not found") as err:
        read_tf_checkpoint(tmp_path / "absent")
    assert str(tmp_path / "absent.index") in str(err.value)
    assert isinstance(err.value, ValueError)
    prefix = _copy_checkpoint(ga3c_prefix, tmp_path)
    Path(str(prefix) + DATA_SUFFIX).unlink()
    with pytest.raises(CheckpointError, match="data file not found"):
        read_tf_checkpoint(prefix)


def test_hand_written_bundle_dtypes(tmp_path):
    arrays = {
        "a/f32:0": np.arange(6, dtype="<f4").reshape(2, 3) / 7,
        "a/f64:0": np.array([1.5, -2.25, np.pi], dtype="<f8"),
        "b/i32:0": np.array([[-1, 2], [3, -4]], dtype="<i4"),
        "b/i64:0": np.array(2**40 + 3, dtype="<i8"),
    }
    enums = {"a/f32:0": 1, "a/f64:0": 2, "b/i32:0": 3, "b/i64:0": 9}
    _write_bundle(tmp_path / "t", {n: (enums[n], a.shape, a.tobytes()) for n, a in arrays.items()})
    out = read_tf_checkpoint(tmp_path / "t")
    assert set(out) == set(arrays)
    for name, arr in arrays.items():
        assert out[name].dtype == arr.dtype and out[name].shape == arr.shape
        np.testing.assert_array_equal(out[name], arr)
    assert read_tf_checkpoint_index(tmp_path / "t")["b/i64:0"].offset == 24 + 24 + 16


def test_size_not_matching_shape(tmp_path):
    raw = np.zeros(4, dtype="<f4").tobytes()
    _write_bundle(tmp_path / "t", {"w:0": (1, (2, 3), raw)})
    with pytest.raises(CheckpointError, match=r"tensor 'w:0' has 16 bytes but shape \[2, 3\]"):
        read_tf_checkpoint(tmp_path / "t")
