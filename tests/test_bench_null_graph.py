"""The benchmark's message floor (bench/null_graph.py) runs: its null plant and controller, and the
search's recorder in this process, complete their round trips (no timing is checked here)."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository's bench package


@pytest.mark.ros
def test_the_null_graph_completes_its_round_trips():
    from bench.null_graph import message_floor

    seconds = message_floor(trials=2, steps=50, budget=120.0)
    assert 0.0 < seconds < 120.0
