"""The real KITTI pair check behind docs/stereo.md's figure (skips without the data)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from focalnav.experiments.stereo.real_pair import DEFAULT_FOLDER, main, real_pair_check


@pytest.mark.skipif(not DEFAULT_FOLDER.is_dir(), reason=f"real KITTI pair not found at {DEFAULT_FOLDER}")
def test_real_pair_check_and_figure(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fig = tmp_path / "k.png"
    r = real_pair_check(DEFAULT_FOLDER, figure=fig)
    assert fig.read_bytes()[:4] == b"\x89PNG"
    assert r.median_px <= 1.0 and r.median_plain_px > r.median_px and r.n_road_pixels > 5000
    assert r.lane_flag[1] and not r.road_flag.any()
    assert r.lane_nprod[1] >= 0.95  # the paper's score at its T misses the van
    assert np.all(r.road_r >= 0.97)
    with pytest.raises(Exception, match="exists"):
        real_pair_check(DEFAULT_FOLDER, figure=fig)
    assert main([str(DEFAULT_FOLDER)]) == 0
    assert "road-plane pixels: median" in capsys.readouterr().out
