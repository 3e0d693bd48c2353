"""recompute_batchnorm: batch-norm statistics measured again on a net's own features."""

import pytest
import torch

from vitacman.models.averaging import EMAWithBatchNormRefresh, recompute_batchnorm


class PointFeatures(torch.nn.Module):
    """A linear map of the points, batch-normed over (B, N): the flow nets' signature."""

    def __init__(self):
        super().__init__()
        self.lin = torch.nn.Linear(3, 4)
        self.bn = torch.nn.BatchNorm1d(4, momentum=0.3)

    def forward(self, points, normals, mask):
        return self.bn(self.lin(points + normals * mask[..., None]).transpose(1, 2))


def test_statistics_are_the_plain_average_over_the_batches_used():
    gen = torch.Generator().manual_seed(0)
    batches = [{"points": torch.randn(2, 50, 3, generator=gen) * (i + 1),
                "normals": torch.randn(2, 50, 3, generator=gen),
                "mask": torch.rand(2, 50, generator=gen) < 0.5} for i in range(4)]
    net = PointFeatures().eval()
    assert recompute_batchnorm(net, iter(batches), max_batches=3) == 3
    with torch.no_grad():
        feats = [net.lin(b["points"] + b["normals"] * b["mask"][..., None]).reshape(-1, 4)
                 for b in batches[:3]]
    # the cumulative average of the three batches' means and unbiased variances
    torch.testing.assert_close(net.bn.running_mean, torch.stack([f.mean(0) for f in feats]).mean(0))
    torch.testing.assert_close(net.bn.running_var,
                               torch.stack([f.var(0, unbiased=True) for f in feats]).mean(0))
    assert not net.training and net.bn.momentum == 0.3 and int(net.bn.num_batches_tracked) == 3
    assert recompute_batchnorm(torch.nn.Linear(3, 3), iter(batches), 3) == 0


def test_refresh_batches_must_be_positive():
    with pytest.raises(ValueError, match="refresh_batches must be at least 1"):
        EMAWithBatchNormRefresh(refresh_batches=0)
