"""Compiled CasADi functions (assembly.compiled): same values as the virtual machine, a disk
cache keyed by the source, and nothing lost when the compiler is missing or fails."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from seatwin.assembly import compiled
from seatwin.assembly.compiled import Tiered

needs_cc = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler on this machine")


def _function(name="probe"):
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p")
    # transcendental functions and a branch: the compiled code must call the same libm
    y = ca.vertcat(ca.sin(x[0]) * p, ca.exp(-(x[1] ** 2)), ca.if_else(x[2] > 0, ca.sqrt(x[2]), 0.0))
    return ca.Function(name, [x, p], [y])


@needs_cc
def test_sync_compilation_gives_the_virtual_machines_values(tmp_path, monkeypatch):
    monkeypatch.setenv("SEATWIN_CACHE", str(tmp_path))
    monkeypatch.setenv("SEATWIN_COMPILE", "sync")
    f = _function()
    t = Tiered(f, lambda g: g.map(5, "thread", 2))
    assert t.compiled
    X = np.random.default_rng(0).normal(size=(3, 5))
    # IEEE operations in the same order (no -ffast-math): equal to the last bit
    np.testing.assert_array_equal(np.asarray(t(X, 1.5)), np.asarray(f.map(5)(X, 1.5)))
    libs = list(tmp_path.glob("probe_*.so"))
    assert len(libs) == 1
    # a second process (here: a second Tiered) loads the cached library without compiling
    stamp = libs[0].stat().st_mtime_ns
    assert Tiered(_function()).compiled
    assert libs[0].stat().st_mtime_ns == stamp and len(list(tmp_path.glob("*.so"))) == 1


@needs_cc
def test_background_compilation_swaps_in_when_ready(tmp_path, monkeypatch):
    monkeypatch.setenv("SEATWIN_CACHE", str(tmp_path))
    monkeypatch.setenv("SEATWIN_COMPILE", "background")
    t = Tiered(_function("probe_bg"))
    before = np.asarray(t(np.ones(3), 2.0))  # the virtual machine (or already compiled)
    assert t.wait(timeout=120)
    np.testing.assert_array_equal(np.asarray(t(np.ones(3), 2.0)), before)


def test_failing_compiler_leaves_the_function_in_the_virtual_machine(tmp_path, monkeypatch):
    monkeypatch.setenv("SEATWIN_CACHE", str(tmp_path))
    monkeypatch.setenv("SEATWIN_COMPILE", "sync")
    monkeypatch.setenv("CC", "false")  # exists, always exits 1
    with pytest.warns(RuntimeWarning, match="probe_bad"):
        t = Tiered(_function("probe_bad"))
    assert not t.compiled
    assert np.asarray(t(np.zeros(3), 1.0))[1, 0] == pytest.approx(1.0)  # exp(0)
    assert not list(tmp_path.glob("*.so")) and not list(tmp_path.glob("*.c"))  # nothing left


def test_off_mode_and_a_bad_mode(monkeypatch):
    monkeypatch.setenv("SEATWIN_COMPILE", "off")
    assert not Tiered(_function("probe_off")).compiled
    monkeypatch.setenv("SEATWIN_COMPILE", "fast")
    with pytest.raises(ValueError, match="SEATWIN_COMPILE"):
        Tiered(_function("probe_mode"))


def test_size_limit_keeps_large_functions_interpreted(monkeypatch):
    monkeypatch.setenv("SEATWIN_COMPILE", "sync")
    monkeypatch.setenv("SEATWIN_COMPILE_MAX_OPS", "3")  # the probe has more operations
    assert not Tiered(_function("probe_big")).compiled
    monkeypatch.setenv("SEATWIN_COMPILE_MAX_OPS", "many")
    with pytest.raises(ValueError, match="SEATWIN_COMPILE_MAX_OPS"):
        Tiered(_function("probe_limit"))


@needs_cc
def test_derived_functions_share_one_compilation(tmp_path, monkeypatch):
    monkeypatch.setenv("SEATWIN_CACHE", str(tmp_path))
    monkeypatch.setenv("SEATWIN_COMPILE", "background")
    base = Tiered(_function("probe_shared"))
    twin = base.derived(lambda g: g.map(4))  # before the compiler has finished
    assert twin.wait(timeout=120) and base.wait(timeout=120)
    X = np.ones((3, 4))
    np.testing.assert_array_equal(np.asarray(twin(X, 2.0)), np.asarray(base.base.map(4)(X, 2.0)))
    assert len(list(tmp_path.glob("probe_shared_*.so"))) == 1  # one library, one job
    late = base.derived(lambda g: g.map(2))  # after: compiled at once
    assert late.compiled


def test_buffer_evaluation_matches_the_call_and_checks_sizes(monkeypatch):
    monkeypatch.setenv("SEATWIN_COMPILE", "off")
    f = _function("probe_buffer")
    # mapped over 5 points with the parameter the same for all (reduce_in), as the periodic
    # solver maps its interval functions
    t = Tiered(f, lambda g: g.map("probe_map", "serial", 5, [1], []))
    X = np.random.default_rng(1).normal(size=(3, 5))
    expected = np.asarray(f.map(5)(X, 1.5))
    # column-major data of the 3 x 5 input is the C order of its transpose
    (got,) = t.evaluate(X.T.copy(), np.array([1.5]))
    np.testing.assert_array_equal(got.reshape(5, 3).T, expected)  # same operations: bitwise
    # the buffers are reused: a second call with other values gives their result
    (again,) = t.evaluate(2.0 * X.T, np.array([1.5]))
    np.testing.assert_array_equal(again.reshape(5, 3).T, np.asarray(f.map(5)(2.0 * X, 1.5)))
    # an argument passed again as the same array is not bound again (the buffer keeps its
    # pointer): values changed in place are what the next call sees
    A, q = 2.0 * X.T, np.array([1.5])
    t.evaluate(A, q)
    A *= -3.0
    q[0] = 0.5
    (inplace,) = t.evaluate(A, q)
    np.testing.assert_array_equal(inplace.reshape(5, 3).T, np.asarray(f.map(5)(-6.0 * X, 0.5)))
    with pytest.raises(ValueError, match="needs 15 values"):
        t.evaluate(X[:, :4].T, np.array([1.5]))
    with pytest.raises(ValueError, match="2 inputs expected"):
        t.evaluate(X.T)


@needs_cc
def test_one_compiler_per_library_when_its_owner_is_killed(tmp_path):
    """The lock that makes a compilation one-per-library is held by the detached compiler
    itself: an owner SIGKILLed mid-compile leaves the compiler running (and the lock held), and
    a second process waits for it and loads its library instead of starting a second compiler.
    The compiler is a wrapper that counts its runs and sleeps 3 s before calling cc, so the
    owner can be killed while it runs (a small function: the test takes about 5 s)."""
    import os
    import signal
    import subprocess
    import sys
    import textwrap
    import time

    count = tmp_path / "runs"
    cc = tmp_path / "slowcc"
    cc.write_text(f'#!/bin/sh\necho run >> {count}\nsleep 3\nexec {compiled.compiler()} "$@"\n')
    cc.chmod(0o755)
    cache = tmp_path / "cache"
    env = {**os.environ, "SEATWIN_CACHE": str(cache), "CC": str(cc), "SEATWIN_COMPILE": "sync"}
    script = textwrap.dedent(
        """
        import casadi as ca, numpy as np
        from seatwin.assembly.compiled import Tiered
        x = ca.SX.sym("x", 2)
        t = Tiered(ca.Function("killed_owner", [x], [ca.sin(x) * 2.0 + 1.0]))
        print(t.compiled, float(np.asarray(t(np.array([0.0, 0.0])))[0, 0]))
        """
    )
    owner = subprocess.Popen([sys.executable, "-c", script], env=env, start_new_session=True)
    deadline = time.monotonic() + 60
    while not count.exists() and time.monotonic() < deadline:  # the compiler has started
        time.sleep(0.05)
    assert count.exists(), "the owner never started its compiler"
    os.killpg(owner.pid, signal.SIGKILL)  # the owner's own session; the compiler has its own
    owner.wait()
    (lock,) = cache.glob("killed_owner_*.so.lock")
    pid = compiled.compiler_pid(cache, lock.name[: -len(".lock")])
    assert pid is not None  # the lock is still held, by the compiler (its pid in the file)
    second = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                            text=True, timeout=120)  # fmt: skip
    assert second.returncode == 0, second.stderr
    assert second.stdout.split() == ["True", "1.0"]  # compiled; sin(0) * 2 + 1
    assert count.read_text().count("run") == 1  # one compiler for the library, not two
    assert compiled.compiler_pid(cache, lock.name[: -len(".lock")]) is None  # finished
    assert len(list(cache.glob("killed_owner_*.so"))) == 1 and not list(cache.glob("*.c"))


def _chain(name: str, n: int = 200, depth: int = 60) -> ca.Function:
    """A function of about 36,000 operations: gcc needs more than 150 MB of address space."""
    x = ca.SX.sym("x", n)
    y = x
    for _ in range(depth):
        y = ca.sin(1.01 * y + ca.vertcat(y[1:], y[0]))
    return ca.Function(name, [x], [y])


@needs_cc
def test_compiler_memory_limit_leaves_the_function_interpreted_and_is_remembered(
    tmp_path, monkeypatch
):
    """SEATWIN_COMPILE_MAX_MEMORY bounds the compiler (ulimit -v): over the limit the compile
    fails, the function stays in the virtual machine with a warning naming the limit, and a
    marker keeps a later process from running the compiler again under the same limit."""
    cache = tmp_path / "cache"
    count = tmp_path / "runs"
    cc = tmp_path / "cc"
    cc.write_text(f'#!/bin/sh\necho run >> {count}\nexec {compiled.compiler()} "$@"\n')
    cc.chmod(0o755)
    monkeypatch.setenv("SEATWIN_CACHE", str(cache))
    monkeypatch.setenv("SEATWIN_COMPILE", "sync")
    monkeypatch.setenv("CC", str(cc))
    monkeypatch.setenv("SEATWIN_COMPILE_MAX_MEMORY", "60M")  # gcc needs more: it fails
    with pytest.warns(RuntimeWarning, match="ran out of memory .* 0.06 GiB"):
        t = Tiered(_chain("probe_mem"))
    assert not t.compiled
    assert len(list(cache.glob("*.oom"))) == 1 and not list(cache.glob("*.so"))
    runs = count.read_text().count("run")
    # the same limit again: refused from the marker, the compiler not started
    with pytest.warns(RuntimeWarning, match="earlier run"):
        assert not Tiered(_chain("probe_mem")).compiled
    assert count.read_text().count("run") == runs
    # no limit: compiled, same values as the virtual machine
    monkeypatch.setenv("SEATWIN_COMPILE_MAX_MEMORY", "none")
    ok = Tiered(_chain("probe_mem"))
    assert ok.compiled
    x = np.linspace(0.0, 1.0, 200)
    # the same IEEE operations in the same order (no -ffast-math): equal to rounding
    np.testing.assert_allclose(np.asarray(ok(x)), np.asarray(t(x)), rtol=1e-12, atol=1e-14)
    monkeypatch.setenv("SEATWIN_COMPILE_MAX_MEMORY", "lots")
    with pytest.raises(ValueError, match="SEATWIN_COMPILE_MAX_MEMORY"):
        Tiered(_chain("probe_mem_bad"))


def test_map_threads_setting_gives_the_same_values_and_rejects_bad_values(monkeypatch):
    """SEATWIN_MAP_THREADS sets the threads of a mapped evaluation; one thread is a serial map
    (the generated code without threads) with the same values, bit for bit (each point is
    evaluated alone, whatever thread runs it)."""
    f = _function()
    X = np.random.default_rng(1).normal(size=(3, 7))
    P = np.linspace(0.5, 2.0, 7)[None, :]
    monkeypatch.setenv("SEATWIN_MAP_THREADS", "1")
    assert compiled.map_threads() == 1
    serial = np.asarray(compiled.parallel_map(f, 7)(X, P))
    monkeypatch.setenv("SEATWIN_MAP_THREADS", "3")
    threaded = np.asarray(compiled.parallel_map(f, 7)(X, P))
    assert np.array_equal(serial, threaded)
    monkeypatch.delenv("SEATWIN_MAP_THREADS")
    assert compiled.map_threads() == 2  # the default
    for bad in ("two", "0"):
        monkeypatch.setenv("SEATWIN_MAP_THREADS", bad)
        with pytest.raises(ValueError, match="SEATWIN_MAP_THREADS"):
            compiled.map_threads()
