"""The benchmark's PyTorch Geometric peer computes the network's function on its weights."""

import torch

from benchmarks.pyg_peer import PygEncodePropagateDecode, check_equal
from intphys.dynamics.network import EncodePropagateDecode


def test_the_pyg_peer_equals_the_network():
    torch.manual_seed(0)
    net = EncodePropagateDecode(node_in=11, edge_in=8, out=3, hidden=32, steps=2)
    peer = PygEncodePropagateDecode(net)
    assert check_equal(net, peer, n_nodes=60, n_edges=500) < 1e-4
    other = EncodePropagateDecode(node_in=11, edge_in=8, out=3, hidden=32, steps=2)   # other weights
    try:
        check_equal(other, peer, n_nodes=60, n_edges=500)
    except AssertionError as e:
        assert "differs" in str(e)
    else:
        raise AssertionError("check_equal passed two different networks")
