"""kNN vote (method.md section 7): range-nearest majority, cutoff, empty pixels, class 0 never, chunking."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from network_fixtures import one_torch_thread  # noqa: F401 (autouse)

from sgmos_tools.models.knn import gaussian_window, knn_vote

H, W = 16, 64


def vote(rimg, pred, pr, rows, cols, **kw):
    return knn_vote(
        torch.as_tensor(rimg, dtype=torch.float32),
        torch.as_tensor(pred, dtype=torch.long),
        torch.as_tensor(pr, dtype=torch.float32),
        torch.as_tensor(rows),
        torch.as_tensor(cols),
        **kw,
    ).numpy()


def reference(rimg, pred, pr, rows, cols, k=5, size=5, sigma=1.0, cutoff=1.0, n_classes=3):
    """The slow obvious vote, point by point."""
    half = size // 2
    ax = np.arange(size) - half
    g = np.exp(-(ax[:, None] ** 2 + ax[None, :] ** 2) / (2 * sigma**2))
    w = (1 - g / g.sum()).reshape(-1).astype(np.float32)
    out = []
    for p, r, c in zip(pr, rows, cols, strict=True):
        if r < 0:
            out.append(1)
            continue
        cand = []
        for i, (dr, dc) in enumerate((a, b) for a in ax for b in ax):
            rr, cc = r + dr, (c + dc) % W
            nr = math.inf if not 0 <= rr < H or rimg[rr, cc] <= 0 else float(rimg[rr, cc])
            cls = pred[min(max(rr, 0), H - 1), cc]
            if dr == 0 and dc == 0:
                nr = float(p)
            d = np.float32(abs(np.float32(nr) - np.float32(p))) * w[i] if math.isfinite(nr) else math.inf
            cand.append((d, i, cls))
        cand.sort(key=lambda t: (t[0], t[1]))
        counts = np.zeros(n_classes)
        for d, _, cls in cand[:k]:
            if math.isfinite(d) and (cutoff <= 0 or d <= cutoff):
                counts[cls] += 1
        out.append(int(np.argmax(counts[1:]) + 1))
    return np.array(out)


def test_majority_of_range_nearest_not_of_window():
    rimg = np.full((H, W), 10.5, np.float32)
    pred = np.ones((H, W), np.int64)
    # the point's own pixel and 4 neighbours are moving and at the point's range; 20 static ones 0.5 m away
    for r, c in [(8, 30), (7, 30), (9, 31), (8, 29), (10, 32)]:
        rimg[r, c], pred[r, c] = 10.0, 2
    assert vote(rimg, pred, [10.0], [8], [30])[0] == 2
    assert vote(rimg, pred, [10.0], [8], [30], k=25)[0] == 1  # all 25 within the cutoff: static majority
    assert vote(rimg, pred, [10.5], [8], [30])[0] == 1  # a point at 10.5 m: the static ones are nearest


def test_cutoff_respected():
    rimg = np.full((H, W), 10.0, np.float32)
    pred = np.ones((H, W), np.int64)
    pred[8, 30] = 2
    # a point 5 m behind the pixel's winner: only its own pixel (counted at its own range) is near enough
    assert vote(rimg, pred, [15.0], [8], [30])[0] == 2
    assert vote(rimg, pred, [15.0], [8], [30], cutoff=0.0)[0] == 1  # cutoff off: 4 static neighbours outvote
    assert vote(rimg, pred, [15.0], [8], [30], cutoff=10.0)[0] == 1


def test_empty_pixels_never_vote_and_class_zero_never_comes_out():
    rimg = np.full((H, W), -1.0, np.float32)
    pred = np.full((H, W), 2, np.int64)
    rimg[8, 30], pred[8, 30] = 10.0, 1
    assert vote(rimg, pred, [10.0], [8], [30])[0] == 1  # the moving "predictions" on empty pixels do not count
    rimg[:] = 10.2
    pred[:] = 0
    rimg[8, 31], pred[8, 31] = 10.0, 2
    assert vote(rimg, pred, [10.0], [8], [30])[0] == 2  # a majority of 0 loses to any real class
    pred[8, 31] = 0
    assert vote(rimg, pred, [10.0], [8], [30])[0] == 1  # nothing but 0: static
    assert vote(rimg, pred, [10.0, 3.0], [-1, 8], [-1, 30]).tolist() == [1, 1]  # invalid point -> static


def test_columns_wrap_around():
    rimg = np.full((H, W), 30.0, np.float32)
    pred = np.ones((H, W), np.int64)
    for r in (7, 8, 9):
        rimg[r, W - 1], pred[r, W - 1] = 10.0, 2
    rimg[8, 0] = 10.0
    pred[8, 0] = 2
    rimg[8, W - 2], pred[8, W - 2] = 10.0, 2
    assert vote(rimg, pred, [10.0], [8], [0])[0] == 2


@pytest.mark.parametrize("seed", range(3))
def test_random_images_match_reference_and_chunking(seed):
    rng = np.random.default_rng(seed)
    rimg = rng.uniform(2, 12, (H, W)).astype(np.float32)
    rimg[rng.random((H, W)) < 0.2] = -1
    pred = rng.integers(0, 3, (H, W))
    n = 400
    rows, cols = rng.integers(0, H, n), rng.integers(0, W, n)
    rows[:5] = -1
    pr = np.where(rimg[rows, cols] > 0, rimg[rows, cols], 5.0) + rng.normal(0, 0.5, n).astype(np.float32)
    pr = pr.astype(np.float32)
    want = reference(rimg, pred, pr, rows, cols)
    np.testing.assert_array_equal(vote(rimg, pred, pr, rows, cols), want)
    np.testing.assert_array_equal(vote(rimg, pred, pr, rows, cols, chunk=7), want)
    want7 = reference(rimg, pred, pr, rows, cols, k=7, size=3, sigma=0.5, cutoff=0.3)
    np.testing.assert_array_equal(vote(rimg, pred, pr, rows, cols, k=7, size=3, sigma=0.5, cutoff=0.3), want7)
    assert set(np.unique(want)) <= {1, 2}


def test_gaussian_window_and_bad_arguments():
    g = gaussian_window(5, 1.0)
    assert g.sum().item() == pytest.approx(1.0) and g.argmax().item() == 12
    with pytest.raises(ValueError):
        vote(np.ones((H, W)), np.ones((H, W)), [1.0], [0], [0], size=4)
    with pytest.raises(ValueError):
        vote(np.ones((H, W)), np.ones((H, W)), [1.0], [0], [0], k=30)


@pytest.mark.parametrize("seed", range(3))
def test_compiled_vote_equals_the_torch_vote_and_the_reference(seed):
    from sgmos_tools.models.knn_compiled import knn_vote_compiled

    rng = np.random.default_rng(10 + seed)
    # ranges on a 0.25 m lattice: many equal distances, so the tie rules (lower window index, lower class) decide
    rimg = (rng.integers(8, 48, (H, W)) * 0.25).astype(np.float32)
    rimg[rng.random((H, W)) < 0.25] = -1
    probs = rng.integers(0, 3, (3, H, W)).astype(np.float32) / 2  # equal probabilities: argmax's first maximum
    pred = probs.argmax(axis=0)
    n = 600
    rows, cols = rng.integers(0, H, n), rng.integers(0, W, n)
    rows[:7] = -1
    cols[7:20] = [0, 1, W - 1, W - 2, 0, 1, W - 1, W - 2, 0, 1, W - 1, W - 2, 3]  # the wrap
    rows[7:11] = 0
    pr = np.where(rimg[np.maximum(rows, 0), cols] > 0, rimg[np.maximum(rows, 0), cols], 5.0).astype(np.float32)
    pr += (rng.integers(-4, 5, n) * 0.25).astype(np.float32)
    for kw in ({}, {"k": 7, "size": 3, "sigma": 0.5, "cutoff": 0.3}, {"k": 9, "cutoff": 0.0}):
        want = vote(rimg, pred, pr, rows, cols, **kw)
        got = knn_vote_compiled(rimg, probs, pr, rows, cols, **kw)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(got, reference(rimg, pred, pr, rows, cols, **kw))
        assert 0.05 < (got == 2).mean() < 0.95
    # a point whose own range is not finite takes the compiled kernel's other selection path: still the torch vote
    bad = pr.copy()
    bad[20:26] = [np.inf, np.nan, -np.inf, np.inf, np.nan, np.nan]
    for kw in ({}, {"k": 7, "size": 3, "sigma": 0.5, "cutoff": 0.3}, {"k": 9, "cutoff": 0.0}):
        np.testing.assert_array_equal(knn_vote_compiled(rimg, probs, bad, rows, cols, **kw),
                                      vote(rimg, pred, bad, rows, cols, **kw))  # fmt: skip
    with pytest.raises(ValueError, match="outside"):
        knn_vote_compiled(rimg, probs, pr, np.full(n, H), cols)


@pytest.mark.parametrize("seed", range(2))
def test_compiled_vote_in_one_class_windows_equals_the_torch_vote_and_the_reference(seed):
    """Class blocks as a network draws them: most windows hold one class (the compiled kernel's short path), the
    block edges mix classes; class-0 blocks, empty pixels and far points included."""
    from sgmos_tools.models.knn_compiled import knn_vote_compiled

    rng = np.random.default_rng(20 + seed)
    rimg = rng.uniform(2, 30, (H, W)).astype(np.float32)
    rimg[rng.random((H, W)) < 0.15] = -1
    blocks = rng.integers(0, 3, (H // 8, W // 16))
    blocks[0, 0] = 0
    pred = np.kron(blocks, np.ones((8, 16), dtype=np.int64))
    probs = np.stack([(pred == q).astype(np.float32) for q in range(3)])
    n = 800
    rows, cols = rng.integers(0, H, n), rng.integers(0, W, n)
    rows[:4] = -1
    pr = np.where(rimg[rows, cols] > 0, rimg[rows, cols], 5.0) + rng.normal(0, 2.0, n).astype(np.float32)
    pr = pr.astype(np.float32)
    pr[4:8] = 1e6  # far from every neighbour: only the centre entry is within the cutoff
    one_class = []  # windows of one class, written out here (rows off the image count as class 0)
    for r, c in zip(rows[4:], cols[4:], strict=True):
        cls = {int(pred[rr, (c + dc) % W]) if 0 <= rr < H else 0 for rr in range(r - 2, r + 3) for dc in range(-2, 3)}
        one_class.append(len(cls) == 1)
    zero_ones = [o and pred[r, c] == 0 for r, c, o in zip(rows[4:], cols[4:], one_class, strict=True)]
    assert np.mean(one_class) > 0.3 and any(zero_ones)
    for kw in ({}, {"cutoff": 0.0}, {"k": 3, "cutoff": 0.01}):
        got = knn_vote_compiled(rimg, probs, pr, rows, cols, **kw)
        np.testing.assert_array_equal(got, vote(rimg, pred, pr, rows, cols, **kw))
        np.testing.assert_array_equal(got, reference(rimg, pred, pr, rows, cols, **kw))
