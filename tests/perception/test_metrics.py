"""Segmentation metrics against scikit-learn's, and their edge cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.metrics import accuracy_score, jaccard_score
from sklearn.metrics import confusion_matrix as sk_confusion_matrix

from mldenv.perception.metrics import accuracy, class_iou, confusion_matrix, mean_iou


@settings(max_examples=30)
@given(
    st.integers(2, 6).flatmap(
        lambda c: st.tuples(
            st.just(c),
            st.lists(st.tuples(st.integers(0, c - 1), st.integers(0, c - 1)), min_size=1),
        )
    )
)
def test_metrics_match_sklearn(case: tuple[int, list[tuple[int, int]]]) -> None:
    c, pairs = case
    true, pred = np.array(pairs).T
    labels = list(range(c))
    cm = confusion_matrix(pred, true, c)
    np.testing.assert_array_equal(cm, sk_confusion_matrix(true, pred, labels=labels))
    assert accuracy(cm) == pytest.approx(accuracy_score(true, pred))
    iou = class_iou(cm)
    present = np.isin(labels, np.concatenate([true, pred]))
    np.testing.assert_array_equal(np.isnan(iou), ~present)
    oracle = jaccard_score(true, pred, labels=labels, average=None, zero_division=0)
    np.testing.assert_allclose(iou[present], oracle[present])
    assert mean_iou(cm) == pytest.approx(oracle[present].mean())


def test_metrics_edge_cases_and_bad_input() -> None:
    empty = confusion_matrix(np.array([], dtype=int), np.array([], dtype=int), 3)
    assert empty.sum() == 0 and math.isnan(accuracy(empty)) and math.isnan(mean_iou(empty))
    with pytest.raises(ValueError, match="pred"):
        confusion_matrix(np.zeros(3, dtype=int), np.zeros(4, dtype=int), 3)
    with pytest.raises(ValueError, match="pred"):
        confusion_matrix(np.zeros(3), np.zeros(3, dtype=int), 3)
    with pytest.raises(ValueError, match="true"):
        confusion_matrix(np.zeros(3, dtype=int), np.array([0, 1, 3]), 3)
    with pytest.raises(ValueError, match="cm"):
        accuracy(np.zeros((2, 3), dtype=np.int64))
