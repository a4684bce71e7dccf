"""Lloyd relaxation for the offset optimizer (shared with the runtime's studies)."""
from trihex.voronoi import lloyd, voronoi_centroids

__all__ = ["lloyd", "voronoi_centroids"]
