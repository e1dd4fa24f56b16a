"""Connected components of the map models' graphs by union-find (thesis 3.3.1 SD map, 4.3.1 HD map layers).

One implementation for every grouping the maps need: the SD map's road components, the HD map's
routing components and the lane groups, intersection clusters and junctions of ``hd_structure``.
Union by ``union(a, b)`` (a's root under b's), path halving in ``find``.
"""

from __future__ import annotations


class UnionFind:
    """Disjoint sets over ``keys`` (hashable); every key starts alone."""

    def __init__(self, keys):
        self.p = {k: k for k in keys}

    def find(self, a):
        while self.p[a] != a:
            self.p[a] = self.p[self.p[a]]
            a = self.p[a]
        return a

    def union(self, a, b) -> None:
        self.p[self.find(a)] = self.find(b)

    def groups(self) -> list[list]:
        """Each set as a sorted list, the lists ordered by their first key."""
        g: dict = {}
        for k in self.p:
            g.setdefault(self.find(k), []).append(k)
        return sorted((sorted(v) for v in g.values()), key=lambda v: v[0])

    def components(self) -> list[set]:
        """Each set as a set, largest first (ties in the order of their first key in ``keys``)."""
        g: dict = {}
        for k in self.p:
            g.setdefault(self.find(k), set()).add(k)
        return sorted(g.values(), key=len, reverse=True)
