"""Reference shortest paths with networkx, to cross-check the road graph's A* (thesis 3.3.4).

networkx is a test and benchmark dependency here: the car's planner (src.runtime.maplite.planning)
does not use it.
"""

import numpy as np

from src.runtime.maplite.planning.road_graph import RoadGraph


def networkx_astar_length(graph: RoadGraph, a: int, b: int) -> float:
    """Length of the shortest path a -> b by networkx's A* on the graph's directed, weighted
    adjacency (without the turn rule)."""
    import networkx as nx

    G = nx.DiGraph()
    for n, nbrs in graph.adj.items():
        for m, w, _, _ in nbrs:
            if not G.has_edge(n, m) or G[n][m]["weight"] > w:
                G.add_edge(n, m, weight=w)
    h = lambda u, v: float(np.linalg.norm(graph.xy[u] - graph.xy[v]))
    return float(nx.astar_path_length(G, a, b, heuristic=h, weight="weight"))
