"""sylva.assess: the per-cuboid table of `sylva assess` from scan files written here."""

import numpy as np
import pytest

import sylva


def write_scans(tmp_path):
    # Two organized scans (8 rows x 400 columns) of a rough wall 4 m ahead, from the origin and
    # from 0.5 m to the side; TUM poses 1 s apart (the scans go with them by order).
    rng = np.random.default_rng(3)
    scans = tmp_path / "scans"
    scans.mkdir()
    ys, zs = np.meshgrid(np.linspace(-2.0, 2.0, 400), np.linspace(-0.3, 1.5, 8))
    for k in range(2):
        pts = np.stack([4.0 + 0.02 * rng.standard_normal(ys.shape), ys - 0.5 * k, zs], axis=-1)
        np.save(scans / f"scan_{k:05d}.npy", pts.astype(np.float32))
    (tmp_path / "poses.tum").write_text("0 0 0 0.5 0 0 0 1\n1 0 0.5 0.5 0 0 0 1\n")
    return str(scans), str(tmp_path / "poses.tum")


def test_assess_returns_the_quality_table(tmp_path):
    scans, poses = write_scans(tmp_path)
    t = sylva.assess(scans, poses)
    assert list(t)[:11] == ["i", "j", "k", "x", "y", "z", "observed", "n_points", "predicted", "mme", "mpv"]
    n = len(t["i"])
    assert all(len(v) == n for v in t.values())
    # Every returned point lies in some cuboid: 2 scans x 3,200 points.
    assert t["n_points"].sum() == 6400
    seen = t["observed"] == 1
    assert seen.any() and np.all((t["predicted"][seen] >= 0) & (t["predicted"][seen] <= 1))
    assert np.isnan(t["predicted"][~seen]).all()
    # The wall's cuboids have dense enough points for MME.
    assert np.isfinite(t["mme"]).any()
    # A region of interest keeps the cuboids whose centre lies in it.
    r = sylva.assess(scans, poses, roi=(3.0, -1.0, 5.0, 1.0))
    assert len(r["i"]) < n and np.all((r["x"] >= 3.0) & (r["x"] < 5.0))


def test_bad_arguments_raise_value_error_with_the_cli_message(tmp_path):
    scans, poses = write_scans(tmp_path)
    with pytest.raises(ValueError, match="--z-range"):
        sylva.assess(scans, poses, z_range=(3.0, 1.0))
    with pytest.raises(ValueError, match="give --scans and --poses, or --bag"):
        sylva.assess(scans)
