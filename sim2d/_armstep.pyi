"""Stub of the C extension sim2d/_armstep.c (see sim2d.arm_native)."""

CONTEXT_SIZE: int
STATE_SIZE: int
ROW: int

def advance(
    context: int, state: int, rows: int, n: int, targets1: int | None, targets2: int | None, /
) -> int: ...
