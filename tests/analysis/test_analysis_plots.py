"""Every plot writes a non-empty PNG and returns its path."""

import numpy as np
import pytest

from sb3_foraging.analysis import decode_attribute, shortest_path_lengths
from sb3_foraging.analysis import plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _is_png(path):
    with open(path, "rb") as f:
        head = f.read(8)
    return head == PNG_MAGIC


@pytest.fixture
def matrices():
    rng = np.random.default_rng(0)
    return rng.uniform(size=(5, 5)), rng.uniform(size=(5, 5))


def test_matrix_plots(tmp_path, matrices):
    sr, ls = matrices
    for fn, m, name in ((plots.plot_sr_matrix, sr, "sr.png"), (plots.plot_ls_matrix, ls, "ls.png")):
        out = fn(m, tmp_path / "sub" / name)
        assert out == str(tmp_path / "sub" / name)
        assert _is_png(out)
    with pytest.raises(ValueError, match="labels"):
        plots.plot_sr_matrix(sr, tmp_path / "bad.png", labels=["a"])


def test_decoding_plot_flat_and_grouped(tmp_path):
    rng = np.random.default_rng(1)
    feats = rng.normal(size=(120, 4))
    res = decode_attribute(feats, rng.integers(0, 3, 120), n_train=80, n_test=40, seeds=(0,))
    flat = plots.plot_decoding({"score": res, "row": res.to_dict()}, tmp_path / "dec.png")
    assert _is_png(flat)
    grouped = plots.plot_decoding({"score": {"Integer Msg": res, "Embedding": res},
                                   "column": {"Integer Msg": res}}, tmp_path / "dec2.png")
    assert _is_png(grouped)
    with pytest.raises(ValueError, match="accuracy_mean"):
        plots.plot_decoding({"score": {"x": {"acc": 1.0}}}, tmp_path / "bad.png")


def test_tsne_distance_and_rendezvous_plots(tmp_path, matrices):
    rng = np.random.default_rng(2)
    out = plots.plot_tsne(rng.normal(size=(40, 2)), np.repeat([0, 1], 20), tmp_path / "tsne.png")
    assert _is_png(out)
    dist = shortest_path_lengths(5, [(k, (k + 1) % 5) for k in range(5)])
    sr, ls = matrices
    assert _is_png(plots.plot_vs_distance(ls, dist, tmp_path / "ls_dist.png", ylabel="LS"))
    assert _is_png(plots.plot_vs_distance({"Ring": sr, "FC": ls}, dist, tmp_path / "sr_dist.png",
                                          ylabel="SR"))
    cells = rng.integers(0, 5, (100, 2))
    assert _is_png(plots.plot_rendezvous(cells, tmp_path / "rdv.png", grid_size=5))
    counts = plots.rendezvous_counts(cells, 5)
    assert counts.sum() == 100
    assert _is_png(plots.plot_rendezvous(counts, tmp_path / "rdv2.png"))
    with pytest.raises(ValueError, match="grid_size"):
        plots.plot_rendezvous(cells, tmp_path / "bad.png")
