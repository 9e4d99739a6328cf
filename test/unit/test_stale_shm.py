"""The Fast DDS shared-memory files of dead processes: found by /proc maps, UDP ports and age."""

from __future__ import annotations

import mmap
import os
import socket
import time

from h4_bringup.stale_shm import bound_udp_ports, mapped_files, remove_stale_files, stale_files

OLD = 60.0  # s: older than MIN_AGE


def make(directory, name, age=OLD, size=4096):
    path = directory / name
    path.write_bytes(b'\0' * size)
    t = time.time() - age
    os.utime(path, (t, t))
    return path


def test_only_fastdds_files_nobody_maps_and_old_enough_are_stale(tmp_path):
    for name in (
        'fastrtps_port7001',  # a dead participant's port
        'sem.fastrtps_port7001_mutex',  # its named mutex
        'fastrtps_0123456789abcdef',  # a dead participant's segment
        'fastrtps_0123456789abcdef_el',  # and its lock file
        'fastrtps_port27163',  # a live port (mapped below)
        'sem.fastrtps_port27163_mutex',  # its named mutex, not mapped between opens
        'fastrtps_fedcba9876543210_el',  # the lock file of a live segment
        'fastrtps_fedcba9876543210',
        'lttng-ust-wait-6',  # not Fast DDS's
        'fastrtps_port7002_notes',  # not a name Fast DDS makes
    ):
        make(tmp_path, name)
    make(tmp_path, 'fastrtps_port7003', age=1.0)  # being set up right now
    mapped = {'fastrtps_port27163', 'fastrtps_fedcba9876543210'}
    stale = {p.name for p in stale_files(tmp_path, mapped=mapped, bound={27163, 7003})}
    assert stale == {
        'fastrtps_port7001',
        'sem.fastrtps_port7001_mutex',
        'fastrtps_0123456789abcdef',
        'fastrtps_0123456789abcdef_el',
    }


def test_a_file_this_process_maps_is_seen_in_its_maps_and_kept(tmp_path):
    live = make(tmp_path, 'fastrtps_port7005')
    dead = make(tmp_path, 'fastrtps_port7007')
    with live.open('r+b') as f, mmap.mmap(f.fileno(), 4096) as _m:
        assert 'fastrtps_port7005' in mapped_files(shm_dir=tmp_path)
        assert 'fastrtps_port7007' not in mapped_files(shm_dir=tmp_path)
        assert stale_files(tmp_path, bound={7005, 7007}) == [dead]
        assert remove_stale_files(tmp_path, bound={7005, 7007}) == ['fastrtps_port7007']
    assert live.exists()
    assert not dead.exists()


def test_a_port_whose_udp_port_nobody_binds_is_stale_though_mapped(tmp_path):
    """A dead participant's port stays mapped by the processes that sent to it; its UDP port
    (each participant binds the number of each of its ports) is free."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp:
        udp.bind(('127.0.0.1', 0))
        number = udp.getsockname()[1]
        assert number in bound_udp_ports()  # read from /proc/net/udp
        live = make(tmp_path, f'fastrtps_port{number}')
        dead = make(tmp_path, f'fastrtps_port{number + 1}')
        mutex = make(tmp_path, f'sem.fastrtps_port{number + 1}_mutex')
        mapped = {live.name, dead.name}  # both mapped: a sender maps the dead one
        bound = {number}
        stale = stale_files(tmp_path, mapped=mapped, bound=bound)
        assert stale == sorted([dead, mutex])
        assert stale_files(tmp_path, mapped=mapped, bound=bound, min_age=2 * OLD) == []


def test_a_bound_port_is_stale_only_when_nobody_maps_it(tmp_path):
    port = make(tmp_path, 'fastrtps_port7009')
    assert stale_files(tmp_path, mapped={port.name}, bound={7009}) == []
    assert stale_files(tmp_path, mapped=set(), bound={7009}) == [port]


def test_no_readable_udp_table_is_unknown_not_empty(tmp_path):
    assert bound_udp_ports((tmp_path / 'no_such_table',)) is None
    table = tmp_path / 'udp'
    table.write_text(
        '  sl  local_address rem_address   st\n'
        '   0: 0100007F:1B58 00000000:0000 07\n'
        '   1: 00000000:6D77 00000000:0000 07\n'
    )
    assert bound_udp_ports((table, tmp_path / 'no_such_table')) == {7000, 28023}


def test_nothing_to_remove_is_an_empty_list(tmp_path):
    assert remove_stale_files(tmp_path) == []
