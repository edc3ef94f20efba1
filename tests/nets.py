"""What the tests of the segmenter's network and of its training share: narrow layers (the
same architecture at a fraction of the cost) and one torch thread per test."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
import torch

#: Narrow layers: the same architecture at a fraction of the cost.
SMALL: dict[str, Any] = {
    "local_widths": (8, 8),
    "global_widths": (8, 16, 32),
    "head_widths": (32, 16, 8),
    "tnet_point_widths": (8, 16),
    "tnet_fc_widths": (16, 8),
}


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
