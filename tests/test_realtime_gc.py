"""twin.realtime: the counted gc.freeze that real-time loops (recording, emulators,
playback) hold, so a full collection over a big heap cannot stamp their samples late."""

from __future__ import annotations

import gc
import io
import json
import weakref
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

from twin.cli import main
from twin.realtime import GC_FREEZE, GcFreeze, frozen_gc


def test_the_first_holder_freezes_and_the_last_unfreezes() -> None:
    assert gc.get_freeze_count() == 0 and GC_FREEZE.holders == 0
    counter = GcFreeze()
    keep: list[list[int]] = [[] for _ in range(1000)]  # tracked, alive: frozen by the acquire
    counter.acquire()
    frozen = gc.get_freeze_count()
    assert frozen >= len(keep)
    more: list[list[int]] = [[] for _ in range(1000)]  # made after the first freeze
    with frozen_gc(counter):  # a second holder freezes them too, and does not thaw
        assert counter.holders == 2 and gc.get_freeze_count() >= frozen + len(more)
    assert counter.holders == 1 and gc.get_freeze_count() >= frozen + len(more)  # not thawed
    counter.release()
    assert counter.holders == 0 and gc.get_freeze_count() == 0
    with pytest.raises(RuntimeError, match="without a matching acquire"):
        counter.release()


def test_a_full_collection_does_not_walk_the_frozen_heap() -> None:
    """The point of it, shown without a clock: garbage that was alive at the freeze (a
    reference cycle) is not even looked at by a full collection until the heap thaws."""

    class Node:
        other: object = None

    counter = GcFreeze()
    a, b = Node(), Node()
    a.other, b.other = b, a  # a cycle: only the collector can free it
    gone = weakref.ref(a)
    counter.acquire()
    del a, b
    gc.collect()
    assert gone() is not None  # frozen: not walked, so not freed
    late = Node()
    late.other = late  # made after the freeze: collected as usual
    late_gone = weakref.ref(late)
    del late
    gc.collect()
    assert late_gone() is None
    counter.release()
    gc.collect()
    assert gone() is None  # thawed: the next full collection frees it


def test_an_exception_in_the_block_still_thaws() -> None:
    with pytest.raises(ValueError), frozen_gc():
        assert GC_FREEZE.holders == 1
        raise ValueError("inside")
    assert GC_FREEZE.holders == 0 and gc.get_freeze_count() == 0


def test_twin_record_holds_the_freeze_while_it_records(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import recorder.cli

    seen: list[tuple[int, int]] = []
    loop = recorder.cli._record_loop

    def watched(*args: object, **kwargs: object) -> object:
        seen.append((GC_FREEZE.holders, gc.get_freeze_count()))  # the command's own hold
        return loop(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(recorder.cli, "_record_loop", watched)
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main(["record", "--synthetic", "pick", "--out", str(tmp_path / "t.mcap"),
                     "--duration", "0.5", "--json"])  # fmt: skip
    assert code == 0, err.getvalue()
    assert json.loads(out.getvalue())["finished"] is True
    assert len(seen) == 1 and seen[0][0] == 1 and seen[0][1] > 0  # frozen while recording
    assert GC_FREEZE.holders == 0 and gc.get_freeze_count() == 0  # and thawed after


def test_the_live_recorder_holds_the_freeze_from_start_to_stop(tmp_path: Path) -> None:
    from recorder.live import LiveRecorder
    from recorder.synthetic import synthetic_spec

    rec = LiveRecorder(tmp_path / "t.mcap", spec=synthetic_spec("pick", seed=0))
    rec.add_stream("x")
    assert GC_FREEZE.holders == 0
    rec.start()
    assert GC_FREEZE.holders == 1 and gc.get_freeze_count() > 0
    summary = rec.stop()
    assert summary.finished and GC_FREEZE.holders == 0 and gc.get_freeze_count() == 0
