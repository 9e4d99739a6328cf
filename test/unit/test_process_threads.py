"""The rest of a real-time process under SCHED_FIFO (run in a child: never this process)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

from h4_control.realtime.process_threads import ProcessThread, process_threads, raise_threads

CHILD = textwrap.dedent(
    """
    import json, os, threading
    from h4_control.realtime.process_threads import process_threads, raise_threads

    release = threading.Event()
    def named(name):
        t = threading.Thread(target=release.wait, daemon=True)
        t.start()
        with open(f'/proc/self/task/{{t.native_id}}/comm', 'w') as f:
            f.write(name)
        return t
    middleware, worker = named('dds.shm.7411'), named('executor')
    rt = named('rt-loop')
    os.sched_setscheduler(rt.native_id, os.SCHED_FIFO, os.sched_param(60))
    step = raise_threads({middleware}, {process})
    policies = {{
        t.name: [t.policy, os.sched_getparam(t.tid).sched_priority] for t in process_threads()
    }}
    print(json.dumps({{'granted': step.granted, 'text': step.text, 'policies': policies}}))
    """
)


def run_child(middleware: int, process: int) -> dict:
    code = CHILD.format(middleware=middleware, process=process)
    out = subprocess.run(
        [sys.executable, '-c', code],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, 'PYTHONPATH': os.pathsep.join(sys.path)},
        timeout=60,
    )
    return json.loads(out.stdout)


def test_this_process_threads_are_listed_with_their_policy():
    threads = process_threads()
    assert all(isinstance(t, ProcessThread) for t in threads)
    me = next(t for t in threads if t.tid == os.getpid())
    assert me.policy == os.sched_getscheduler(0)
    assert not me.middleware
    assert ProcessThread(1, 'dds.ev.0', os.SCHED_OTHER).middleware


def test_the_middleware_goes_below_the_loop_and_the_rest_above_ordinary_processes():
    result = run_child(59, 1)
    policies = result['policies']
    if result['granted']:  # allowed here (root, or an rtprio limit)
        assert policies['dds.shm.7411'] == [os.SCHED_FIFO, 59]
        assert policies['executor'] == [os.SCHED_FIFO, 1]
        assert policies['rt-loop'] == [os.SCHED_FIFO, 60]  # already real-time: left alone
        assert '1 middleware threads at SCHED_FIFO 59' in result['text']
    else:  # refused: said with the reason, and nothing half done to the middleware
        assert 'SCHED_FIFO' in result['text']
        assert 'a busy machine' in result['text']


def test_priority_zero_leaves_the_threads_alone():
    result = run_child(0, 0)
    assert result['granted']
    assert result['text'] == 'the other threads under the default policy'
    assert result['policies']['dds.shm.7411'][0] == os.SCHED_OTHER
    assert result['policies']['executor'][0] == os.SCHED_OTHER


def test_only_the_middleware_when_the_process_priority_is_zero():
    result = run_child(40, 0)
    if result['granted']:
        assert result['policies']['dds.shm.7411'] == [os.SCHED_FIFO, 40]
        assert result['policies']['executor'][0] == os.SCHED_OTHER
    assert raise_threads(0, 0).granted  # nothing asked of this process: nothing changed
