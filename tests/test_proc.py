"""The child-process limits of tests/_proc.py measure rsk itself, whatever the test process holds."""
from __future__ import annotations

from tests._proc import MEM_LIMIT, run_rsk, within_limits


def test_a_large_test_process_does_not_count_as_the_childs_memory():
    """Linux keeps a process's peak resident set across exec: forked straight from a pytest that had
    loaded the captioner, every child read 1.1 GB and 71 security tests failed on CI."""
    held = bytearray(MEM_LIMIT + (64 << 20))
    held[::4096] = b"\1" * len(held[::4096])  # touch every page, so it is resident
    run = run_rsk("--version")
    assert run.code == 0 and run.out.startswith("rsk "), run
    assert within_limits(run), (run.cpu, run.peak)
    assert 0 < run.peak < MEM_LIMIT // 4, run.peak
    del held


def test_the_limits_still_bind_the_child():
    starved = run_rsk("sparql", "x.trig", "ASK {}", memory=24 << 20)
    assert starved.code != 0 and "rsk: error" not in starved.err, starved
    hung = run_rsk("--version", wall=0.01)
    assert hung.code == -9 and not within_limits(hung), hung
