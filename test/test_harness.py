"""The launch-free harness: readiness, clear failures, clean stops, no orphans, isolated domains."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from rebar_planner.harness import DomainLease, Harness, HarnessError, parameter_argument, process_name, ros_arguments


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie is gone for our purposes
        return f.read().split(")")[1].split()[0] != "Z"


def test_parameter_arguments_use_rcl_yaml_syntax():
    assert parameter_argument("a", True) == "a:=true"
    assert parameter_argument("b", [1.0, 2.0]) == "b:=[1.0, 2.0]"
    assert parameter_argument("c", "case1") == "c:=case1"


def test_ros_arguments_name_the_node_then_the_file_then_what_overrides_it():
    assert ros_arguments("to_server_1", "/robotA", Path("/p/to_server.yaml"), {"solver": "ipopt"}, {"a": "b"}) == [
        "--ros-args", "-r", "__node:=to_server_1", "-r", "__ns:=/robotA", "--params-file", "/p/to_server.yaml",
        "-p", "solver:=ipopt", "-r", "a:=b"]
    assert ros_arguments("sim") == ["--ros-args", "-r", "__node:=sim"]
    assert process_name("sim", "/robotA/left") == "robotA.left.sim" and process_name("sim") == "sim"


def test_domain_leases_are_exclusive():
    first = DomainLease()
    second = DomainLease(preferred=first.domain_id)
    assert first.domain_id != second.domain_id
    first.release()
    second.release()


def test_a_node_that_dies_before_ready_raises_with_its_log(harness):
    with pytest.raises(HarnessError, match="exited with code") as info:
        harness.start_command([sys.executable, "-c", "print('boom at start'); raise SystemExit(3)"], "dies",
                              ready_service="/never", timeout_s=10.0)
    assert "boom at start" in str(info.value)


def test_readiness_timeout_raises_with_the_log(harness):
    with pytest.raises(HarnessError, match=r"not ready after 1\.0 s") as info:
        harness.start_command([sys.executable, "-c", "import time; print('waiting', flush=True); time.sleep(60)"],
                              "sleeper", ready_topic="/never", timeout_s=1.0)
    assert "waiting" in str(info.value)


def test_stop_escalates_to_sigkill_for_a_node_that_ignores_signals(tmp_path):
    ignore = ("import signal, time; [signal.signal(s, signal.SIG_IGN) for s in (2, 15)]; "
              "print('up', flush=True); time.sleep(60)")
    with Harness(log_dir=tmp_path) as h:
        node = h.start_command([sys.executable, "-c", ignore], "stubborn")
        time.sleep(0.5)
        start = time.monotonic()
        code = node.stop(sigint_timeout_s=0.5, sigterm_timeout_s=0.5)
        assert code == -signal.SIGKILL
        assert time.monotonic() - start < 5.0


def test_children_die_when_the_harness_process_is_killed(tmp_path, grid_file):
    script = textwrap.dedent(f"""
        import sys, time
        from rebar_planner.harness import Harness
        h = Harness(log_dir={str(tmp_path)!r})
        node = h.start("grid_map", parameters={{"grid_file": {str(grid_file("case1"))!r}}},
                       ready_service="/grid_map/load_grid")
        print(node.process.pid, flush=True)
        time.sleep(120)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    child_pid = int(parent.stdout.readline())
    assert pid_alive(child_pid)
    parent.kill()  # SIGKILL: no cleanup code runs in the harness process
    parent.wait()
    deadline = time.monotonic() + 10.0
    while pid_alive(child_pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not pid_alive(child_pid), "grid_map outlived its harness"


def test_children_are_stopped_when_the_test_body_fails(tmp_path, grid_file):
    with pytest.raises(RuntimeError, match="test failed"), Harness(log_dir=tmp_path) as h:
        node = h.start("grid_map", parameters={"grid_file": str(grid_file("case1"))},
                       ready_service="/grid_map/load_grid")
        pid = node.process.pid
        raise RuntimeError("test failed")
    assert not pid_alive(pid)
