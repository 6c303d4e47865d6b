"""make test runs the suite in pytest-xdist workers: tests that share generated data must
share a worker, or each worker would build the data again (tests/conftest.py)."""

from __future__ import annotations


def test_a_test_that_uses_the_genesis_data_is_pinned_to_one_worker_group(request, genesis_cache):
    marker = request.node.get_closest_marker("xdist_group")
    assert marker is not None and marker.args == ("genesis_cache",)


def test_a_test_without_shared_data_is_free_to_run_anywhere(request, tmp_path):
    assert request.node.get_closest_marker("xdist_group") is None
