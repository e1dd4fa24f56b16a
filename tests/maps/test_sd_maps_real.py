"""Every real OSM extract (sd_maps/ in the real data folder) loads through the SD reader (thesis 3.3.1)."""

import numpy as np
import pytest

from src.maps.osm_reader import read_osm
from tests.helpers.paths import need
from tests.helpers.real_maps import SD_DIR

# file: (nodes, edges, component sizes in nodes, edges of the largest component, one-way edges, epsg)
EXPECTED = {
    "West-Oakland.osm.bz2": (40, 47, [36, 2, 2], 45, 17, 32610),
    "planet_10.068_48.135_10.071_48.137.osm": (21, 20, [21], 20, 0, 32632),
    "test.osm.pbf": (325, 364, [291, 11, 11, 6, 2, 2, 2], 334, 54, 32635),
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_sd_extract_counts(name):
    path = need(SD_DIR / name)
    nodes, edges, comps, largest, oneway, epsg = EXPECTED[name]
    sd = read_osm(path)
    assert (len(sd.nodes), len(sd.edges)) == (nodes, edges)
    assert [len(c) for c in sd.components()] == comps
    assert len(read_osm(path, largest_component=True).edges) == largest
    assert sum(e.oneway for e in sd.edges) == oneway and sd.epsg == epsg
    deg = sd.degree()
    for n in sd.nodes.values():   # node kinds follow their degree
        assert n.kind == ("intersection" if deg[n.id] >= 3 else "terminal" if deg[n.id] == 1 else "joint")
    for e in sd.edges:
        np.testing.assert_allclose(e.polyline[0], sd.nodes[e.u].xy)
        np.testing.assert_allclose(e.polyline[-1], sd.nodes[e.v].xy)
        assert e.lanes_forward >= 1 and (e.lanes_backward == 0) == e.oneway
