"""The wire protocol: round trips, corruption recovery with exact counters, fuzzing."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from layeranim_rs.sensor import protocol as P
from sensor_frames import random_frames


def test_round_trip_every_field():
    frames = random_frames(40, seed=1)
    data = P.encode_many(frames)
    assert len(data) == sum(P.frame_size(len(f.points)) for f in frames)
    got, stats = P.decode(data)
    assert got == frames
    for g, f in zip(got, frames, strict=True):
        np.testing.assert_array_equal(g.points, f.points)
        np.testing.assert_array_equal(g.valid, f.valid)
        assert (g.seq, g.sweep, g.timestamp_us) == (f.seq, f.sweep, f.timestamp_us)
        assert (g.sweep_start, g.sweep_end) == (f.sweep_start, f.sweep_end)
    assert stats.frames == 40 and stats.bytes_skipped == 0 and stats.frames_missing == 0
    assert stats.bytes_in_frames == len(data) and stats.damaged == 0
    assert [g.offset for g in got] == list(
        np.cumsum([0] + [P.frame_size(len(f.points)) for f in frames])[:-1]
    )


def test_chunked_feeding_equals_whole():
    frames = random_frames(30, seed=2)
    data = P.encode_many(frames)
    rng = np.random.default_rng(0)
    d = P.Decoder()
    got = []
    i = 0
    while i < len(data):
        k = int(rng.integers(1, 200))
        got += d.feed(data[i : i + k])
        i += k
    got += d.finish()
    assert got == frames and d.stats.frames == 30


def test_encoder_rejects_what_the_format_cannot_hold():
    f = random_frames(1)[0]
    f.quaternion = np.array([0, 0, 0, 2], np.float32)
    with pytest.raises(ValueError, match="quaternion norm"):
        P.encode(f)
    g = random_frames(1)[0]
    g.points = np.zeros((P.MAX_POINTS + 1, 3), np.float32)
    g.valid = np.ones(P.MAX_POINTS + 1, bool)
    with pytest.raises(ValueError, match="at most"):
        P.encode(g)


def test_sequence_gaps_and_restarts_are_counted():
    frames = random_frames(10, seed=3)
    kept = [frames[i] for i in (0, 1, 4, 5, 9)]  # gaps of 2 and 3
    _, stats = P.decode(P.encode_many(kept))
    assert stats.gaps == 2 and stats.frames_missing == 5
    _, stats = P.decode(P.encode_many(frames[:5] + frames[:3]))
    assert stats.seq_restarts == 1 and stats.frames_missing == 0


def corrupt(data: bytes, rate: float, seed: int, protect: tuple[int, int]):
    """Flip, insert and delete bytes at ``rate`` each per byte, never inside
    ``protect`` = (start, end). Returns the new bytes and the set of original byte
    positions that were damaged (a flipped/deleted byte, or a byte with an insertion
    just before it)."""
    rng = np.random.default_rng(seed)
    n = len(data)
    op = rng.random(n)
    flip = op < rate
    ins = (op >= rate) & (op < 2 * rate)
    dele = (op >= 2 * rate) & (op < 3 * rate)
    allowed = np.ones(n, bool)
    allowed[protect[0] : protect[1]] = False
    flip &= allowed
    ins &= allowed
    dele &= allowed
    arr = np.frombuffer(data, np.uint8).copy()
    arr[flip] ^= rng.integers(1, 256, size=int(flip.sum())).astype(np.uint8)
    out = bytearray()
    for i in range(n):
        if ins[i]:
            out.append(int(rng.integers(0, 256)))
        if not dele[i]:
            out.append(int(arr[i]))
    return bytes(out), flip | dele, ins


@pytest.mark.parametrize("rate", [1e-5, 1e-4, 3e-4, 1e-3])
def test_corruption_recovers_every_intact_frame_and_counts_the_loss(rate):
    frames = random_frames(400, seed=4, points=(20, 150))
    blobs = [P.encode(f) for f in frames]
    starts = np.cumsum([0] + [len(b) for b in blobs])
    data = b"".join(blobs)
    # keep the first and last frame intact so that every loss is a sequence gap
    mutated, hit, ins = corrupt(data, rate, seed=int(rate * 1e7), protect=(0, starts[1]))
    damaged = set()
    for k in range(len(frames)):
        a, b = starts[k], starts[k + 1]
        # an insertion before a frame's first byte falls between two frames
        if hit[a:b].any() or ins[a + 1 : b].any():
            damaged.add(k)
    extra = P.encode(
        P.Frame(
            seq=len(frames),
            sweep=999,
            timestamp_us=0,
            position=np.zeros(3, np.float32),
            quaternion=np.array([0, 0, 0, 1], np.float32),
            points=np.zeros((0, 3), np.float32),
            valid=np.zeros(0, bool),
        )
    )
    got, stats = P.decode(mutated + extra)
    # `extra` closes the stream, so that a damaged last frame shows as a gap too
    intact = [k for k in range(len(frames)) if k not in damaged]
    assert [g.seq for g in got] == [*intact, len(frames)]
    for g in got[:-1]:
        assert P.encode(g) == blobs[g.seq]  # no corrupted frame accepted
    assert stats.frames_missing == len(damaged)
    assert stats.frames == len(intact) + 1
    assert stats.bytes_in == stats.bytes_in_frames + stats.bytes_skipped + stats.bytes_pending
    assert stats.bytes_pending == 0
    if rate >= 1e-4:
        assert damaged  # the test exercised corruption
        assert stats.damaged >= 1


def test_garbage_between_frames_is_skipped_and_counted():
    frames = random_frames(20, seed=5)
    rng = np.random.default_rng(1)
    parts, junk = [], 0
    for f in frames:
        g = rng.integers(0, 256, size=int(rng.integers(0, 50)), dtype=np.uint8).tobytes()
        g = g.replace(P.SYNC[:1], b"\x00")
        parts += [g, P.encode(f)]
        junk += len(g)
    got, stats = P.decode(b"".join(parts) + P.SYNC + b"\x01\x00")
    assert got == frames
    assert stats.bytes_skipped == junk + 6 and stats.frames_missing == 0


def test_truncated_tail_is_counted_at_finish():
    data = P.encode_many(random_frames(3, seed=6, points=(10, 10)))
    got, stats = P.decode(data[:-5])
    assert [g.seq for g in got] == [0, 1] and stats.truncated == 1


@settings(max_examples=300, deadline=2000)
@given(st.binary(max_size=4000), st.integers(1, 512))
def test_decoder_never_crashes_on_arbitrary_bytes(data, chunk):
    d = P.Decoder()
    for i in range(0, len(data), chunk):
        d.feed(data[i : i + chunk])
    d.finish()
    s = d.stats
    assert s.bytes_in == len(data)
    assert s.bytes_in == s.bytes_in_frames + s.bytes_skipped + s.bytes_pending
    assert s.bytes_pending == 0


@settings(max_examples=100, deadline=2000)
@given(st.lists(st.binary(max_size=80), min_size=6, max_size=6), st.integers(1, 300))
def test_frames_survive_arbitrary_garbage_between_them(junk, chunk):
    frames = random_frames(5, seed=7, points=(0, 30))
    data = b"".join(j + P.encode(f) for j, f in zip(junk, frames, strict=False)) + junk[-1]
    d = P.Decoder()
    got = []
    for i in range(0, len(data), chunk):
        got += d.feed(data[i : i + chunk])
    got += d.finish()
    # garbage may hold a fake sync marker whose header crc fails; frames still all come back
    assert [g.seq for g in got] == [0, 1, 2, 3, 4]
    assert got == frames
