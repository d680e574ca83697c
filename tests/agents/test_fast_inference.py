import numpy as np
import pytest
import torch

from agents.fast_inference import NumpyValueNet
from agents.networks import CADRLValueNet, SymmetricValueNet


@pytest.mark.parametrize("rows", [7, 60])  # 35 rows on numpy, 300 on the torch path
@pytest.mark.parametrize(
    ("make", "dim"),
    [
        (lambda: SymmetricValueNet(3), 30),
        (lambda: SymmetricValueNet(1), 14),
        (lambda: SymmetricValueNet(5, block_units=8, hidden=(16,)), 46),
        (lambda: CADRLValueNet(), 14),
    ],
)
def test_numpy_mirror_computes_what_the_torch_network_computes(make, dim, rows):
    torch.manual_seed(0)
    net = make()
    x = np.random.default_rng(0).normal(size=(rows, 5, dim)).astype(np.float32)
    mirror = NumpyValueNet(net)
    with torch.no_grad():
        assert np.allclose(mirror(x), net(torch.from_numpy(x)).numpy(), atol=1e-5)
    # an optimiser step changes the weights in place: the mirror follows
    opt = torch.optim.SGD(net.parameters(), lr=0.5)
    net(torch.from_numpy(x)).sum().backward()
    opt.step()
    with torch.no_grad():
        assert np.allclose(mirror(x), net(torch.from_numpy(x)).numpy(), atol=1e-5)


def test_unsupported_network_is_refused():
    with pytest.raises(TypeError, match="Linear"):
        NumpyValueNet(torch.nn.Linear(3, 1))
