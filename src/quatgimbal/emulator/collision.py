"""Two servos answering at once: what a half-duplex TTL bus carries, at the UART level.

Servos sharing an ID (two factory-new servos are both ID 1) both answer a packet sent to
that ID. They start within a few bit times of each other (their clocks and return delays
are never identical) and drive the one data line at the same time. :func:`collide` models
this: each reply becomes its 8N1 bit stream (idle 1, start bit 0, 8 data bits LSB first,
stop bit 1), each is shifted by its skew in bit times, the line carries the wired AND (a
driven 0 wins) and a UART decodes the result again (start-bit search; a byte with a
framing error is delivered as read, as Linux does by default). The host receives bytes
that almost never form a valid status packet, as on real hardware.
"""

from __future__ import annotations

from collections.abc import Sequence

#: Bit times between the starts of two colliding replies (one servo a little later).
DEFAULT_SKEW_BITS = 3


def uart_bits(data: bytes) -> list[int]:
    """The 8N1 line levels of ``data``: per byte a start bit 0, 8 data bits LSB first, stop 1."""
    bits: list[int] = []
    for byte in data:
        bits.append(0)
        bits.extend((byte >> k) & 1 for k in range(8))
        bits.append(1)
    return bits


def uart_decode(bits: Sequence[int]) -> bytes:
    """Bytes a UART reads from line levels ``bits`` (idle 1): each 0 after idle starts a frame."""
    out = bytearray()
    i = 0
    while i < len(bits):
        if bits[i]:
            i += 1
            continue
        frame = list(bits[i + 1:i + 9]) + [1] * max(0, 8 - len(bits[i + 1:i + 9]))
        out.append(sum(bit << k for k, bit in enumerate(frame)))
        i += 10  # start + 8 data + stop: the next frame starts after the stop bit's time
    return bytes(out)


def collide(replies: Sequence[bytes], skew_bits: int = DEFAULT_SKEW_BITS) -> bytes:
    """What the host reads when ``replies`` are sent at once, the k-th ``k * skew_bits`` late."""
    if len(replies) == 1:
        return bytes(replies[0])
    streams = [[1] * (k * skew_bits) + uart_bits(data) for k, data in enumerate(replies)]
    length = max(len(s) for s in streams)
    line = [1] * length
    for stream in streams:
        for i, bit in enumerate(stream):
            line[i] &= bit
    return uart_decode(line)
