import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from possearch.reference.geometry import naive_disk
from possearch.world.grid import Grid

G = Grid(20, 18, 1000.0)


@given(
    x=st.floats(-3000, 23000),
    y=st.floats(-3000, 21000),
    r=st.floats(700, 6000),
    h=st.sampled_from([0.0, 300.0]),
)
def test_disk_matches_whole_map_oracle(x, y, r, h):
    # oracle: every cell centre's distance computed over the whole map
    cells, ranges = G.disk(x, y, r, h)
    ref_cells, ref_ranges = naive_disk(G, x, y, r, h)
    np.testing.assert_array_equal(cells, ref_cells)
    np.testing.assert_allclose(ranges, ref_ranges, rtol=0, atol=1e-9)


def test_disks_batch_equals_single():
    xs = np.array([0.0, 5500.0, 19999.0])
    ys = np.array([0.0, 9000.0, 17999.0])
    cells, ranges, valid = G.disks(xs, ys, 3000.0)
    for i in range(3):
        c, r = G.disk(xs[i], ys[i], 3000.0)
        order = np.argsort(cells[i][valid[i]])
        np.testing.assert_array_equal(cells[i][valid[i]][order], c)
        np.testing.assert_allclose(ranges[i][valid[i]][order], r, atol=0)


def test_cell_of_edges_and_outside():
    # (0,0) is cell 0; the far corner (20000, 18000) belongs to the last cell; outside is -1
    got = G.cell_of(
        np.array([0.0, 20000.0, 1500.0, -1.0, 5.0]), np.array([0.0, 18000.0, 2500.0, 5.0, 18000.5])
    )
    assert got.tolist() == [0, 18 * 20 - 1, 2 * 20 + 1, -1, -1]


def test_cell_centre_roundtrip():
    cells = np.arange(G.n_cells)
    c = G.cell_centre(cells)
    assert G.cell_of(c[:, 0], c[:, 1]).tolist() == cells.tolist()
    np.testing.assert_array_equal(c, G.centres)


@pytest.mark.parametrize(
    "x,y,r,expected",
    [
        # at a cell centre: r = 500 holds only that cell
        (5500.0, 5500.0, 500.0, 1),
        # ... r = 1000 adds the 4 edge neighbours at exactly 1000 m (closed disk)
        (5500.0, 5500.0, 1000.0, 5),
        # ... r = 1415 adds the 4 diagonal ones at sqrt(2) km = 1414.2 m
        (5500.0, 5500.0, 1415.0, 9),
        # at a cell corner: the 4 cells around it, all at sqrt(0.5) km = 707.1 m
        (5000.0, 5000.0, 1000.0, 4),
        # in the area's corner (0, 0): only one of those 4 exists
        (0.0, 0.0, 1000.0, 1),
    ],
)
def test_disk_count_hand(x, y, r, expected):
    cells, ranges = G.disk(x, y, r)
    assert cells.size == expected
    assert np.all(ranges <= r)
