"""Map pictures: one map, and the map-variable gallery."""

from __future__ import annotations

import numpy as np

from marl_evo.config import EnvConfig, paper_ranges
from marl_evo.maps import generate_map
from marl_evo.render.maps import save_gallery, save_map_png

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_save_map_png(tmp_path):
    m = generate_map(EnvConfig(room_number=3, convexity=1), 0)
    start, goal, _ = m.longest_shortest_path(0.6)
    out = save_map_png(
        m, tmp_path / "sub" / "map.png", title="three rooms", route=m.shortest_path(start, goal, 0.6)
    )
    assert out.read_bytes()[:8] == PNG_MAGIC and out.stat().st_size > 2000


def test_gallery_writes_a_png(tmp_path):
    out = save_gallery(tmp_path, ranges=paper_ranges(), seed=0, n=2)
    assert out == tmp_path / "map_gallery.png"
    data = out.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 10_000
    # width and height from the IHDR chunk: 2 columns, 4 rows
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert height > width


def test_draw_map_on_given_axes():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    from marl_evo.render.maps import draw_map

    fig, ax = plt.subplots()
    try:
        draw_map(ax, generate_map(EnvConfig(map_family="forest"), 0), path=np.array([[1.0, 1.0], [5.0, 5.0]]))
        assert ax.get_aspect() == 1.0
    finally:
        plt.close(fig)
