"""Kestrel-style CommBox framing: start/end bytes, byte stuffing, 16-bit XOR check.

Frame on the wire (before stuffing, after the start byte)::

    FF | type | src lo | src hi | dst lo | dst hi | payload ... | packet ID | chk lo | chk hi | FE

Every 0xFD, 0xFE, 0xFF, 0xCC between the start and end bytes is sent as 0xFD 0x00/01/02/03.
The check XORs the bytes from `type` to `packet ID` two at a time, the first of each pair into
the high byte and the second into the low byte (an odd trailing byte goes into the high byte);
it is sent low byte first. See docs/protocols/commbox.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

START = 0xFF
END = 0xFE
ESC = 0xFD
RSSI = 0xCC
_STUFF = {ESC: 0x00, END: 0x01, START: 0x02, RSSI: 0x03}
_UNSTUFF = {v: k for k, v in _STUFF.items()}
MIN_BODY = 8  # type, 4 address bytes, packet ID, 2 check bytes
MAX_BODY = 512


class CommBoxError(ValueError):
    """A frame or packet that cannot be decoded (the only error the codec raises)."""


@dataclass(frozen=True)
class Frame:
    """One Kestrel packet: type, 16-bit addresses, payload bytes and the 8-bit packet ID."""

    type: int
    src: int
    dst: int
    payload: bytes = b""
    pid: int = 0


def xor_check(data: bytes) -> int:
    """The 16-bit pairwise XOR over `data` (first byte of a pair -> high byte).

    The bytes read as one big-endian integer of 16-bit words (an odd last byte padded into a
    high byte), folded onto itself half by half: every word XORed into the lowest one."""
    if len(data) % 2:
        data = bytes(data) + b"\0"
    words = len(data) // 2
    x = int.from_bytes(data, "big")
    while words > 1:
        low = words // 2
        x = (x >> (16 * low)) ^ (x & ((1 << (16 * low)) - 1))
        words -= low
    return x


def stuff(data: bytes) -> bytes:
    out = bytes(data).replace(b"\xfd", b"\xfd\x00")  # the escape byte first: the later
    for b, code in ((END, 1), (START, 2), (RSSI, 3)):  # replacements only add FD 01..03
        out = out.replace(bytes([b]), bytes([ESC, code]))
    return out


def unstuff(data: bytes) -> bytes:
    data = bytes(data)
    for b in (START, END, RSSI):
        if b in data:
            raise CommBoxError(f"unescaped reserved byte 0x{b:02X} inside a frame")
    first, *escaped = data.split(b"\xfd")
    out = bytearray(first)
    for i, part in enumerate(escaped):
        if not part:  # FD at the very end, or FD FD
            shown = "<end>" if i == len(escaped) - 1 else "FD"
            raise CommBoxError(f"bad escape sequence FD {shown}")
        if part[0] not in _UNSTUFF:
            raise CommBoxError(f"bad escape sequence FD {part[0]:02X}")
        out.append(_UNSTUFF[part[0]])
        out += part[1:]
    return bytes(out)


def _body(frame: Frame) -> bytes:
    for name, value, bits in (
        ("type", frame.type, 8),
        ("src", frame.src, 16),
        ("dst", frame.dst, 16),
        ("pid", frame.pid, 8),
    ):
        if not 0 <= value < (1 << bits):
            raise CommBoxError(f"{name} {value} does not fit in {bits} bits")
    if len(frame.payload) > MAX_BODY - MIN_BODY:
        raise CommBoxError(f"payload of {len(frame.payload)} bytes is too long")
    return (
        bytes([frame.type, frame.src & 0xFF, frame.src >> 8, frame.dst & 0xFF, frame.dst >> 8])
        + bytes(frame.payload)
        + bytes([frame.pid])
    )


def encode_frame(frame: Frame) -> bytes:
    """Bytes on the wire for `frame` (stuffed, with check, start and end bytes)."""
    body = _body(frame)
    chk = xor_check(body)
    return bytes([START]) + stuff(body + bytes([chk & 0xFF, chk >> 8])) + bytes([END])


def decode_body(stuffed: bytes) -> Frame:
    """Decode what lies between a start and an end byte; raises CommBoxError."""
    body = unstuff(stuffed)
    if len(body) < MIN_BODY:
        raise CommBoxError(f"frame of {len(body)} bytes is shorter than {MIN_BODY}")
    chk = body[-2] | (body[-1] << 8)
    calc = xor_check(body[:-2])
    if chk != calc:
        raise CommBoxError(f"check mismatch: got 0x{chk:04X}, computed 0x{calc:04X}")
    return Frame(
        type=body[0],
        src=body[1] | (body[2] << 8),
        dst=body[3] | (body[4] << 8),
        payload=bytes(body[5:-3]),
        pid=body[-3],
    )


def decode_frame(data: bytes) -> Frame:
    """Decode exactly one complete frame (start byte to end byte)."""
    if len(data) < 2 or data[0] != START or data[-1] != END:
        raise CommBoxError("a frame must start with 0xFF and end with 0xFE")
    return decode_body(data[1:-1])


@dataclass
class DecoderStats:
    frames: int = 0
    bad_check: int = 0
    bad_escape: int = 0
    short: int = 0
    overlong: int = 0
    junk_bytes: int = 0
    errors: list[str] = field(default_factory=list)

    def note(self, msg: str) -> None:
        self.errors.append(msg)
        del self.errors[:-20]


class Decoder:
    """Resynchronising stream decoder: feed any byte chunks, get every valid frame back.

    Never raises: bad frames are counted in `stats` and skipped. A start byte always begins a new
    frame (it never occurs stuffed inside one), so the decoder recovers at the next 0xFF.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._in_frame = False
        self.stats = DecoderStats()

    def feed(self, data: bytes) -> list[Frame]:
        """Every frame completed by `data`; the bytes are scanned a run at a time (from one
        start or end byte to the next), not one by one."""
        out: list[Frame] = []
        i, n = 0, len(data)
        while i < n:
            if not self._in_frame:
                j = data.find(START, i)
                if j < 0:
                    self.stats.junk_bytes += n - i
                    break
                self.stats.junk_bytes += j - i
                self._in_frame = True
                self._buf.clear()
                i = j + 1
                continue
            k = _next_mark(data, i)
            stop = n if k < 0 else k
            room = 2 * MAX_BODY + 1 - len(self._buf)  # bytes until the frame is too long
            if stop - i >= room:
                self.stats.overlong += 1
                self.stats.note("frame longer than the maximum; dropped")
                self._in_frame = False
                self._buf.clear()
                i += room
                continue
            self._buf += data[i:stop]
            if k < 0:
                break
            i = k + 1
            if data[k] == START:
                if self._buf:
                    self.stats.short += 1
                    self.stats.note("frame cut by a new start byte")
                self._buf.clear()
            else:
                self._in_frame = False
                self._end_frame(out)
        return out

    def _end_frame(self, out: list[Frame]) -> None:
        try:
            out.append(decode_body(bytes(self._buf)))
            self.stats.frames += 1
        except CommBoxError as exc:
            msg = str(exc)
            if msg.startswith("check"):
                self.stats.bad_check += 1
            elif "escape" in msg or "unescaped" in msg:
                self.stats.bad_escape += 1
            else:
                self.stats.short += 1
            self.stats.note(msg)
        self._buf.clear()


def _next_mark(data: bytes, i: int) -> int:
    """Index of the first start or end byte at or after `i`, -1 if none."""
    s, e = data.find(START, i), data.find(END, i)
    if s < 0:
        return e
    return s if e < 0 else min(s, e)
