"""Stub of the C extension sim2d/_armstep.c + _chainstep.c + _followstep.c
(sim2d.arm_native, sim2d.serpentine_native, sim2d.world_native)."""

from collections.abc import Callable

CONTEXT_SIZE: int
STATE_SIZE: int
ROW: int
CHAIN_CONTEXT_SIZE: int
CHAIN_STATE_SIZE: int
FOLLOW_CONTEXT_SIZE: int

def advance(
    context: int, state: int, rows: int, n: int, targets1: int | None, targets2: int | None, /
) -> int: ...
def replay(
    step: int,
    set_velocity: int,
    set_angular_velocity: int,
    set_force: int,
    set_torque: int,
    space: int,
    h: float,
    n: int,
    kinematic: int,
    n_kinematic: int,
    velocities: int,
    dynamic: int,
    n_dynamic: int,
    forces: int,
    /,
) -> None: ...
def chain_step(
    context: int, state: int, hypot: Callable[..., float], rows: int | None, capacity: int, /
) -> tuple[float, float, float, float, bool, list[float], list[float], list[list[float]]]: ...
def follow_steps(
    context: int, tx: int, ty: int, ttheta: int, n: int, offsets: int, lasts: int, /
) -> tuple[int, int]: ...
