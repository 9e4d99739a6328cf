"""``h4 bag info``: the layout of ``ros2 bag info``, with rates, read from metadata.yaml."""

from __future__ import annotations

import re

import pytest
import yaml

from h4_control.analysis.bag_command import main as bag_main
from h4_control.analysis.bag_info import format_size, format_time
from h4_control.analysis.synthetic import T0_NS, TOPICS, write_synthetic_run
from h4_control.operator.cli import main as h4_main


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    return write_synthetic_run(tmp_path_factory.mktemp('bags') / 'run', duration=2.0)


def test_info_prints_what_ros2_bag_info_prints(run, capsys):
    assert bag_main(['info', str(run.path)]) == 0
    out = capsys.readouterr().out
    labels = re.findall(r'^(\w[\w ]*):', out, flags=re.MULTILINE)
    assert labels[:11] == [
        'Files',
        'Bag size',
        'Storage id',
        'ROS Distro',
        'Duration',
        'Start',
        'End',
        'Messages',
        'Topic information',
        'Service',
        'Service information',
    ]
    assert 'Files:             run_0.mcap' in out
    assert 'Storage id:        mcap' in out
    assert 'ROS Distro:        jazzy' in out
    assert re.search(r'Duration:\s+1\.99\d+s', out)
    assert f'({T0_NS // 10**9}.000100000)' in out  # the first message's log time
    assert f'Messages:          {sum(run.counts.values())}' in out
    for topic, msgtype in TOPICS.items():
        assert f'Topic: {topic} | Type: {msgtype} | Count: {run.counts[topic]} | Rate: ' in out
    assert re.search(
        r'Topic: /h4/state \| Type: h4_interfaces/msg/ControllerState \| '
        r'Count: 2000 \| Rate: 100\d\.\d Hz \| Serialization Format: cdr',
        out,
    )
    assert re.search(r'^(Custom data:)?\s+synthetic: h4 run$', out, flags=re.MULTILINE)
    assert re.search(r'^\s+writer: h4_control', out, flags=re.MULTILINE)


def test_the_h4_command_dispatches_bag_and_its_errors(run, tmp_path, capsys):
    assert h4_main(['bag', 'info', str(run.path)]) == 0
    assert 'Topic information:' in capsys.readouterr().out
    assert h4_main(['bag', 'info', str(tmp_path / 'nope')]) == 1
    assert "bag '" in capsys.readouterr().err
    (tmp_path / 'plain').mkdir()
    assert h4_main(['bag', 'info', str(tmp_path / 'plain')]) == 1
    assert 'not a rosbag2 bag' in capsys.readouterr().err
    assert h4_main(['bag']) == 2
    assert h4_main(['bag', 'info', str(run.path / 'run_0.mcap')]) == 1
    assert 'give its directory' in capsys.readouterr().err


def test_a_listed_file_that_is_missing_is_named(run, tmp_path, capsys):
    import shutil

    bag = tmp_path / 'b'
    shutil.copytree(run.path, bag)
    (bag / 'run_0.mcap').unlink()
    assert bag_main(['info', str(bag)]) == 1
    assert 'lists run_0.mcap, which is not in' in capsys.readouterr().err


def test_metadata_states_the_distribution_and_the_writer(run):
    info = yaml.safe_load((run.path / 'metadata.yaml').read_text())
    meta = info['rosbag2_bagfile_information']
    assert meta['ros_distro'] == 'jazzy'
    assert meta['custom_data']['writer'].startswith('h4_control ')
    topic = meta['topics_with_message_count'][0]['topic_metadata']
    assert set(topic) == {
        'name',
        'type',
        'serialization_format',
        'offered_qos_profiles',
        'type_description_hash',
    }


def test_sizes_and_times():
    assert format_size(1023) == '1023 B'
    assert format_size(3 * 2**30) == '3.0 GiB'
    assert format_time(1_700_000_000_123_456_789).endswith('(1700000000.123456789)')
